"""Issue 18: a batch task encodes its run's rows without pandas, to the same Parquet bytes.

``gearbench.batch.analyze._feature_columns`` (the feature table as NumPy columns, from the
rows) must equal ``result.features`` column by column, and
``gearbench.batch.dataset.encode_run_columns`` must write the bytes ``encode_run`` writes for
the frame of the same columns: datasets made before and after stay one dataset.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import gearbench.batch.analyze as batch_analyze
from gearbench.analysis import analyze_recording
from gearbench.batch.analyze import AnalyzeOptions, _feature_columns, analyze_task, extra_schema
from gearbench.batch.dataset import encode_run, encode_run_columns
from gearbench.errors import UsageError

RECORDINGS = sorted((Path(__file__).resolve().parents[1] / "recordings").glob("*.mcap"))


@pytest.mark.parametrize("path", RECORDINGS, ids=lambda p: p.stem)
def test_feature_columns_equal_the_feature_table(path: Path) -> None:
    result = analyze_recording(path)
    table = result.features
    cols = _feature_columns(result)
    assert list(cols) == list(table.columns)
    for name in table.columns:
        ref = table[name]
        got = cols[name]
        if ref.dtype == "string":
            assert got.dtype == object
            assert [None if v is pd.NA else v for v in ref.to_numpy(dtype=object)] == list(got)
        else:
            assert got.dtype == ref.dtype, name
            np.testing.assert_array_equal(got, ref.to_numpy())  # NaN == NaN here


@pytest.mark.parametrize("path", RECORDINGS, ids=lambda p: p.stem)
def test_a_task_writes_the_bytes_of_the_frame(path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}

    def spy(cols: dict[str, Any], **kw: Any) -> bytes:
        seen.update(cols=dict(cols), kw=kw)
        return encode_run_columns(cols, **kw)

    monkeypatch.setattr(batch_analyze, "encode_run_columns", spy)
    opts = AnalyzeOptions()
    out = analyze_task(str(path), "0123456789abcdef0123456789abcdef", opts)
    frame = pd.DataFrame(seen["cols"])
    assert out.parquet == encode_run(frame, extra=extra_schema(opts))
    assert out.n_rows == len(frame) > 100


def test_columns_with_nulls_encode_as_the_frame() -> None:
    """NaN floats, None seeds and flags, a timestamp column, an unset recorded id."""
    n = 5
    cols: dict[str, Any] = {
        "run_id": ["r"] * n,
        "content_hash": ["ab" * 16] * n,
        "source_path": ["/x.mcap"] * n,
        "start_time": [pd.Timestamp(1_796_000_000_123_456_789, unit="ns", tz="UTC")] * n,
        "speed_rpm": [800.0] * n,
        "load_torque_nm": [165.0] * n,
        "measured_speed_rpm": [math.nan] * n,
        "teeth_pinion": [55] * n,
        "teeth_gear": [75] * n,
        "seed": [None] * n,
        "duration_s": [6.0] * n,
        "fs_hz": [8192.0] * n,
        "recorded_with": ["0.1"] * n,
        "analysed_with": ["0.2"] * n,
        "channel": np.array(["*", "a", "a", "b", "b"], dtype=object),
        "feature": np.array(["speed", "x", "y", "x", "iso_zone"], dtype=object),
        "value": np.array([800.0, math.nan, 1e-300, -0.0, math.nan]),
        "unit": np.array(["rpm", "m/s^2", "1", "1", "ISO zone"], dtype=object),
        "method": np.array(["m", "", "é ü", "m", None], dtype=object),
        "window": np.array(["hann"] * n, dtype=object),
        "averages": np.array([3, 0, 0, 2**40, 1], dtype=np.int64),
        "band_lo_hz": np.array([math.nan, 1.0, 2.0, 3.0, math.nan]),
        "band_hi_hz": np.array([math.nan, 10.0, 20.0, 30.0, math.nan]),
        "detected": np.array([None, True, False, None, None], dtype=object),
    }
    assert encode_run_columns(cols) == encode_run(pd.DataFrame(cols))
    del cols["channel"]
    with pytest.raises(UsageError, match="lack column"):
        encode_run_columns(cols)
