"""The array source meets the shared source contract; pacing holds real time."""

from __future__ import annotations

import time

import numpy as np
import pytest

from acquisition import ChannelInfo, ConfigurationError, StreamDescription
from acquisition.array_source import ArraySource
from tests.source_contract import check_source_contract

STREAM = StreamDescription(
    fs_hz=8192.0, channels=(ChannelInfo("a"), ChannelInfo("b")), start_time_ns=1_000
)


def test_array_source_contract(rng: np.random.Generator) -> None:
    data = rng.standard_normal((2, 5000))
    out = check_source_contract(
        lambda block_size: ArraySource(data, STREAM, block_size=block_size), expect_samples=5000
    )
    assert np.array_equal(out, data.astype(np.float32))


def test_array_source_rejects_bad_input() -> None:
    with pytest.raises(ConfigurationError, match=r"shape \(2, n_samples\)"):
        ArraySource(np.zeros((3, 10)), STREAM)
    with pytest.raises(ConfigurationError, match="NaN"):
        ArraySource(np.full((2, 10), np.nan), STREAM)


def test_realtime_pacing_takes_the_signal_duration() -> None:
    data = np.zeros((2, 2048))  # 0.25 s at 8192 Hz
    t0 = time.monotonic()
    with ArraySource(data, STREAM, block_size=256, realtime=True) as src:
        n = sum(b.n_samples for b in src.blocks())
    elapsed = time.monotonic() - t0
    assert n == 2048
    assert elapsed >= 0.25 - 0.01  # never faster than real time


def test_leaving_the_source_lets_errors_through() -> None:
    # SourceBase.__exit__ returns None: an error inside ``with`` is never swallowed
    src = ArraySource(np.zeros((2, 10)), STREAM)
    with pytest.raises(KeyError, match="inside"), src as entered:
        assert entered is src
        raise KeyError("inside")
