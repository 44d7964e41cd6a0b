"""The HTML report: self-contained, every plot decodes, Chromium renders plots and table."""

from __future__ import annotations

import base64
import io
import re
from pathlib import Path

import numpy as np
import pytest

from gearbench.pipeline import JobResult, RunConfig, run_main_job
from gearbench.report import ReportData, SpectrumView, render_html
from gearbench.report.browser import CHROMIUM, check_in_chromium


@pytest.fixture(scope="module")
def job(tmp_path_factory: pytest.TempPathFactory) -> JobResult:
    out = tmp_path_factory.mktemp("report")
    return run_main_job(RunConfig(models=("lumped",), out_dir=out, rerun=False))


def _png_shape(data: bytes) -> tuple[int, ...]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return tuple(plt.imread(io.BytesIO(data), format="png").shape)


def test_report_is_self_contained_and_every_image_decodes(job: JobResult) -> None:
    text = job.files["html"].read_text(encoding="utf-8")
    # nothing to fetch: no scripts, no external links or sources
    assert "<script" not in text
    assert not re.search(r'(src|href)="(?!data:)', text)
    srcs = re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    assert len(srcs) == len(re.findall(r"<img ", text)) == 3  # traces, spectra, errors
    for s in srcs:
        h, w, _ = _png_shape(base64.b64decode(s, validate=True))
        assert h > 200 and w > 600  # a real figure, not a 1-pixel placeholder


def test_report_table_matches_the_score(job: JobResult) -> None:
    text = job.files["html"].read_text(encoding="utf-8")
    table = text[text.index('<table class="scores">') :]
    table = table[: table.index("</table>")]
    rows = re.findall(r"<tr><td>([^<]+)</td><td>([^<]+)</td>", table)
    assert [(n, m) for n, m in rows] == [(m.name, m.model) for m in job.score.metrics]
    assert table.count('class="pass">pass<') == len(job.score.metrics) - len(job.score.failed())
    assert f"overall: {job.score.overall}" in text


@pytest.mark.skipif(
    not Path(CHROMIUM).exists(),
    reason=f"{CHROMIUM} is absent (Debian package 'chromium'); the browser check needs it",
)
def test_report_renders_in_headless_chromium(job: JobResult, tmp_path: Path) -> None:
    png = tmp_path / "report.png"
    chk = check_in_chromium(job.files["html"], png)
    assert chk.errors == []
    assert chk.n_scripts == 0
    assert len(chk.images) == 3 and chk.broken_images == []
    assert all(i["width"] > 600 for i in chk.images)
    for heading in (
        "Run",
        "Time traces",
        "Averaged spectra",
        "Model vs measurement",
        "Condition metrics",
        "Provenance",
    ):
        assert heading in chk.headings
    # the comparison table: a header row plus one row per metric score
    assert len(job.score.metrics) + 1 in chk.table_rows
    assert "overall: pass" in chk.text
    h, w, _ = _png_shape(png.read_bytes())
    assert w >= 1000 and h > 2000  # the whole page, not just the first screen
    import matplotlib.pyplot as plt

    pixels = plt.imread(png)
    assert float(np.std(pixels)) > 0.05  # not a blank page


def test_report_without_a_score_still_renders() -> None:
    f = np.linspace(0.0, 4096.0, 1025)
    a = np.full_like(f, 1e-3)
    a[183] = 2.0
    text = render_html(
        ReportData(
            "no models",
            {"speed (rpm)": 800.0},
            spectra=(SpectrumView("pinion_x", f, a, (("h1", 732.0, 2.0),)),),
        )
    )
    assert "Model vs measurement" not in text and "overall:" not in text
    assert text.count("<img ") == 1 and "speed (rpm)" in text


def test_condition_metrics_name_their_units(job: JobResult) -> None:
    import pandas as pd

    text = job.files["html"].read_text(encoding="utf-8")
    table = text[text.index("<h2>Condition metrics</h2>") :]
    table = table[: table.index("</table>")]
    assert "<th>metric</th><th>unit</th>" in table
    rows = dict(re.findall(r"<tr><td>([^<]+)</td><td>([^<]*)</td>", table))
    # the units are those of the measured feature table written beside the report
    feats = pd.read_parquet(job.files["features_parquet"])
    measured = feats[feats["source"] == "measured"].drop_duplicates("feature")
    units = dict(zip(measured["feature"], measured["unit"], strict=True))
    in_table = [n for n in rows if n in units]
    assert len(in_table) > 20  # the table is made of feature-table metrics
    assert all(rows[n] == units[n] for n in in_table)
    assert rows["velocity_rms"] == "m/s" and rows["accel_kurtosis"] == "1"
