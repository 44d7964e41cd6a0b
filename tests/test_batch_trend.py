"""The fleet trend view: rows selected and numbered from a dataset, the HTML page, the CLI."""

from __future__ import annotations

import base64
import io
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gearbench.batch.dataset import check_manifest, write_run
from gearbench.batch.trend import trend_table, write_trend_html
from gearbench.cli import main
from gearbench.errors import UsageError
from tests.test_batch_framework import _rows


@pytest.fixture
def fleet(tmp_path: Path) -> Path:
    """Five runs, written out of time order, two faults; value = 10 * minute + channel no."""
    root = tmp_path / "fleet"
    check_manifest(root, "analyze", {})  # what batch analyze writes first
    for minute, fault in [(3, "healthy"), (1, "healthy"), (4, "wear"), (0, "healthy"), (2, "wear")]:
        key = f"{minute:02x}" * 16
        rows = pd.concat(
            [_rows(f"run{minute}", key, {"velocity_rms": 10.0 * minute + c}) for c in (0, 1)],
            ignore_index=True,
        )
        rows["channel"] = ["pinion_x", "gear_x"]
        rows["value"] = [10.0 * minute, 10.0 * minute + 1]
        write_run(root, rows, key=key, source="measured", fault=fault)
    return root


def test_runs_are_numbered_in_time_order(fleet: Path) -> None:
    t = trend_table(fleet, features=["velocity_rms"], channels=["pinion_x"])
    # _rows puts run k at 06:00 + k minutes (its key prefix read as hex): time order is
    # run0..run4 although they were written 3, 1, 4, 0, 2
    assert list(t["run_id"]) == [f"run{k}" for k in range(5)]
    assert list(t["run_number"]) == [1, 2, 3, 4, 5]
    np.testing.assert_array_equal(t["value"], [0.0, 10.0, 20.0, 30.0, 40.0])  # exact
    assert list(t["fault"]) == ["healthy", "healthy", "wear", "healthy", "wear"]
    both = trend_table(fleet, features=["velocity_rms"])
    assert len(both) == 10 and set(both["channel"]) == {"pinion_x", "gear_x"}


def test_unknown_names_list_what_is_available(fleet: Path) -> None:
    with pytest.raises(
        UsageError, match=re.escape("feature(s) fm4 not in the dataset; available: velocity_rms")
    ):
        trend_table(fleet, features=["fm4"])
    with pytest.raises(UsageError, match=re.escape("channel(s) ring_x not in the dataset")):
        trend_table(fleet, channels=["ring_x"])


def test_html_page_embeds_a_decodable_png(fleet: Path, tmp_path: Path) -> None:
    import matplotlib.image as mpimg

    t = trend_table(fleet)  # default features: the preferred ones present (velocity_rms)
    assert set(t["feature"]) == {"velocity_rms"}
    out = write_trend_html(t, tmp_path / "trend.html", by="run", title="bench 3")
    page = out.read_text(encoding="utf-8")
    m = re.search(r'src="data:image/png;base64,([^"]+)"', page)
    assert m is not None
    img = mpimg.imread(io.BytesIO(base64.b64decode(m.group(1))), format="png")
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400
    assert "<h1>bench 3</h1>" in page and page.count("<tr>") == 1 + 5  # header + one per run
    assert "http" not in page.replace('lang="en"', "")  # self-contained: nothing to fetch


def test_cli_trend_json(fleet: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(["batch", "trend", str(fleet), "--by", "time", "--channel", "gear_x", "--json"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["n_runs"] == 5 and out["features"] == ["velocity_rms"]
    assert out["html"] == str(fleet / "_trend.html") and Path(out["html"]).is_file()
    assert [r["value"] for r in out["rows"]] == [1.0, 11.0, 21.0, 31.0, 41.0]
    # the page inside the dataset does not disturb readers (the leading _ hides it)
    assert len(pd.read_parquet(fleet)) == 10
    assert main(["batch", "trend", str(fleet.parent / "nothing")]) == 2
    assert "No such dataset directory" in capsys.readouterr().err


def test_rerun_trend_holds_one_scalar_per_run(fleet: Path, tmp_path: Path) -> None:
    pytest.importorskip("datafusion")  # RrdReader needs rerun-sdk[catalog]
    import pyarrow as pa
    from rerun.chunk import RrdReader

    from gearbench.batch.trend import write_trend_rrd

    t = trend_table(fleet, features=["velocity_rms"])
    rrd = write_trend_rrd(t, tmp_path / "fleet.rrd")
    got: dict[str, pa.Table] = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        if not chunk.is_static and str(chunk.entity_path).startswith("/fleet/velocity_rms/"):
            got[str(chunk.entity_path)] = pa.Table.from_batches([chunk.to_record_batch()])
    assert sorted(got) == ["/fleet/velocity_rms/gear_x", "/fleet/velocity_rms/pinion_x"]
    tbl = got["/fleet/velocity_rms/gear_x"]
    assert tbl["run_number"].to_pylist() == [1, 2, 3, 4, 5]
    values = [v[0] for v in tbl["Scalars:scalars"].to_pylist()]
    assert values == [1.0, 11.0, 21.0, 31.0, 41.0]  # exact: written as float64
    starts = pd.to_datetime(tbl["start_time"].to_pylist(), utc=True)
    assert list(starts) == list(t[t["channel"] == "gear_x"]["start_time"])


def test_cli_trend_of_a_directory_that_is_not_a_dataset(
    fleet: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Parquet run files (valid, but of another table) without _batch.json
    other = tmp_path / "other"
    part = other / "source=x" / "fault=y"
    part.mkdir(parents=True)
    pd.DataFrame({"a": [1]}).to_parquet(part / "part-deadbeef.parquet")
    assert main(["batch", "trend", str(other)]) == 2
    err = capsys.readouterr().err
    assert f"{other} is not a gearbench batch dataset (no _batch.json)" in err
    assert "internal error" not in err and len(err.strip().splitlines()) == 1
    # a run file that is not Parquet at all
    (part / "part-deadbeef.parquet").write_bytes(b"junk\n")
    assert main(["batch", "trend", str(other)]) == 2
    err = capsys.readouterr().err
    assert f"{other} is not a gearbench batch dataset (no _batch.json)" in err
    assert "internal error" not in err and len(err.strip().splitlines()) == 1
    # the same junk inside a real dataset: still one line, without the (no _batch.json) part
    bad = fleet / "source=measured" / "fault=healthy" / "part-deadbeef.parquet"
    bad.write_bytes(b"junk\n")
    with pytest.raises(UsageError, match=re.escape(f"{fleet} is not a gearbench batch dataset:")):
        trend_table(fleet)
