"""Render a :class:`ReportData` as one self-contained HTML file, with JSON and Parquet beside it.

Plots are matplotlib figures (Agg backend) embedded as base64 PNG ``data:`` URIs; the page has
no scripts and loads nothing from the network, so it opens anywhere and can be mailed as is.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gearbench.report.content import ChannelTrace, ReportData, SpectrumView
from gearbench.report.sections import (
    BENCH_UNITS,
    error_chart,
    first_screen,
    provenance_table,
    score_table,
)
from gearbench_core.jsonable import jsonable
from gearbench_core.lines import LineId

MODEL_STYLE: dict[str, tuple[str, str]] = {  # model -> (colour, marker)
    "lumped": ("tab:orange", "v"),
    "contact": ("tab:green", "^"),
}

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0.8em auto;
       max-width: 1200px; color: #222; padding: 0 1em; font-size: 14px; }
h1 { font-size: 1.35em; margin: 0 0 0.1em; } h2 { border-bottom: 1px solid #ccc;
       padding-bottom: 0.1em; margin: 1.1em 0 0.4em; font-size: 1.2em; }
h3 { margin: 0.2em 0 0.3em; font-size: 1.05em; }
table { border-collapse: collapse; margin: 0.4em 0; font-size: 0.88em; }
th, td { border: 1px solid #ddd; padding: 2px 6px; text-align: left; vertical-align: top; }
tr.group th { background: #e8eef6; }
.op { margin: 0.1em 0 0.5em; color: #333; }
.cards { display: flex; gap: 0.8em; align-items: stretch; }
.card { flex: 1; border: 1px solid #ccc; border-radius: 6px; padding: 0.4em 0.7em;
        border-left-width: 6px; }
.card.v-ok, .card.v-pass { border-left-color: #2e8b46; }
.card.v-watch { border-left-color: #d69e00; }
.card.v-alarm, .card.v-fail { border-left-color: #b00020; }
.card p { margin: 0.2em 0; }
.badge { font-weight: 700; padding: 0 0.35em; border-radius: 3px; font-size: 0.9em; }
.badge.ok, .badge.pass { background: #e3f4e6; color: #176f2c; }
.badge.watch { background: #fff2cc; color: #7a5a00; }
.badge.alarm, .badge.fail { background: #fbe4e7; color: #b00020; }
table.key td, table.key th { padding: 2px 7px; }
table.prov td { font-family: ui-monospace, monospace; font-size: 0.85em; word-break: break-all; }
details summary { cursor: pointer; color: #345; }
ul.warn { color: #7a5a00; font-size: 0.88em; }
table.errors td { padding: 1px 6px; }
td.ebc { width: 420px; padding: 2px 4px; }
.eb { position: relative; height: 7px; margin: 1px 0;
      background: linear-gradient(#999, #999) 50% 0 / 1px 100% no-repeat; }
.eb .bar { position: absolute; top: 0; height: 7px; }
.eb .tick { position: absolute; top: -1px; height: 9px; width: 1px; background: #000; }
.swatch { display: inline-block; width: 10px; height: 10px; margin: 0 3px 0 8px; }
@media print { .eb .bar, .swatch { -webkit-print-color-adjust: exact; print-color-adjust: exact; } }
@media print {
  body { max-width: none; margin: 0; font-size: 11px; }
  section.first { break-after: page; }
  h2, h3 { break-after: avoid; }
  img, table.key, .card, tr { break-inside: avoid; }
  img { max-width: 100%; border: none; }
  details summary { color: #222; }
}
td.num { text-align: right; font-variant-numeric: tabular-nums; }
th { background: #f3f3f3; }
.pass { color: #176f2c; font-weight: 600; } .fail { color: #b00020; font-weight: 600; }
.verdict { font-size: 1.3em; padding: 0.3em 0.8em; border-radius: 4px; display: inline-block; }
.verdict.pass { background: #e3f4e6; } .verdict.fail { background: #fbe4e7; }
img { max-width: 100%; height: auto; border: 1px solid #eee; }
.small { color: #666; font-size: 0.85em; }
pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
"""


@dataclass(frozen=True)
class ReportFiles:
    """Paths of the files a report consists of."""

    html: Path
    json: Path
    scores_parquet: Path | None
    features_parquet: Path | None


def _png(fig: Any) -> str:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    buf = io.BytesIO()
    FigureCanvasAgg(fig)
    fig.savefig(buf, format="png", dpi=72)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(b64: str, alt: str) -> str:
    return f'<img src="data:image/png;base64,{b64}" alt="{html.escape(alt)}">'


def plot_traces(traces: Sequence[ChannelTrace]) -> str:
    """Time traces per channel (measured and model), as base64 PNG."""
    from matplotlib.figure import Figure

    n = len(traces)
    fig = Figure(figsize=(11, 1.9 * n + 0.6), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)
    for ax, tr in zip(axes[:, 0], traces, strict=True):
        t_ms = np.asarray(tr.t_s) * 1e3
        ax.plot(t_ms, tr.accel_m_s2, color="tab:blue", lw=0.8, label="measured")
        for model, y in tr.model_m_s2.items():
            colour = MODEL_STYLE.get(model, ("tab:gray", "o"))[0]
            ax.plot(t_ms, y, color=colour, lw=0.9, ls="--", label=f"{model} model")
        ax.set_ylabel(f"{tr.channel}\nm/s²")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1, 0].set_xlabel("time (ms)")
    fig.suptitle("Acceleration at the sensors", fontsize=11)
    return _png(fig)


def _peak_decimate(
    f: np.ndarray, a: np.ndarray, max_points: int = 3000
) -> tuple[np.ndarray, np.ndarray]:
    """Keep the largest value of every group of bins (peaks survive; ~1 point per pixel)."""
    k = int(np.ceil(f.size / max_points))
    if k <= 1:
        return f, a
    n = (f.size // k) * k
    idx = np.argmax(a[:n].reshape(-1, k), axis=1) + np.arange(0, n, k)
    return f[idx], a[idx]


ZOOM_ORDERS = 5.0  # half-width of the zoom panel around h1, in pinion shaft orders


def pinion_rate_from_sidebands(sp: SpectrumView) -> float | None:
    """Return the pinion shaft rate (Hz) of ``sp``.

    The analysis' own when given, else the median of |f_sideband - f_harmonic| / |order| over
    the detected pinion sidebands (None if none).
    """
    if sp.pinion_rate_hz is not None:
        return sp.pinion_rate_hz
    harm = {h.line: h.f_hz for h in sp.harmonics}
    rates = [
        abs(s.f_hz - harm[s.line.carrier]) / abs(s.line.order)
        for s in sp.sidebands
        if s.line.shaft == "pinion" and s.line.carrier in harm
    ]
    return float(np.median(rates)) if rates else None


def zoom_window(sp: SpectrumView, orders: float = ZOOM_ORDERS) -> tuple[float, float] | None:
    """Frequency range (Hz) of the zoom panel: h1 +- ``orders`` pinion orders (+ half an order).

    None when h1 or the pinion sidebands (which give the shaft rate) were not detected.
    """
    h1 = next((h.f_hz for h in sp.harmonics if h.line == LineId(1)), None)
    has_pinion = any(s.line.shaft == "pinion" for s in sp.sidebands)
    rate = pinion_rate_from_sidebands(sp) if has_pinion else None
    if h1 is None or rate is None or not rate > 0:
        return None
    half = (orders + 0.5) * rate
    return h1 - half, h1 + half


def _draw_spectrum(
    ax: Any, sp: SpectrumView, f: np.ndarray, a: np.ndarray, floor: float, labels: bool
) -> None:
    """Measured spectrum (f, a), detected harmonics and sidebands, and model lines on ``ax``."""
    pos = a > 0
    ax.semilogy(f[pos], a[pos], color="tab:blue", lw=0.7, label="measured (averaged)")
    lo, hi = (float(f[0]), float(f[-1])) if f.size else (0.0, 0.0)
    for i, (lid, fh, amp) in enumerate(h for h in sp.harmonics if lo <= h.f_hz <= hi):
        ax.axvline(fh, color="tab:red", lw=0.6, alpha=0.5)
        ax.annotate(
            lid.label,
            (fh, max(amp, floor)),
            textcoords="offset points",
            xytext=(3, 4),
            fontsize=7,
            color="tab:red",
        )
        ax.plot(
            [fh],
            [max(amp, floor)],
            "o",
            ms=4,
            color="tab:red",
            mfc="none",
            label="mesh harmonics" if i == 0 else None,
        )
    sbs = [s for s in sp.sidebands if lo <= s[1] <= hi]
    if sbs:
        sa = [max(s[2], floor) for s in sbs]
        ax.plot(
            [s[1] for s in sbs], sa, "s", ms=3, color="tab:purple", mfc="none", label="sidebands"
        )
        if labels:
            for (lid, fs_, amp), y in zip(sbs, sa, strict=True):
                if amp <= 3 * floor:
                    continue  # not above the noise: marked, not labelled (labels would pile up)
                # pinion labels above the marker, gear labels below it: the +-1p and +-1g
                # lines are a few Hz apart and their labels would overlap side by side
                gear = lid.shaft == "gear"
                ax.annotate(
                    f"{lid.order:+d}{str(lid.shaft)[0]}",  # the offset: "+1p", "-2g"
                    (fs_, y),
                    textcoords="offset points",
                    xytext=(0, -11 if gear else 5),
                    fontsize=7,
                    color="tab:brown" if gear else "tab:purple",
                    ha="center",
                )
    for model, lines in sp.model_lines.items():
        colour, marker = MODEL_STYLE.get(model, ("tab:gray", "o"))
        # lines far below the measured noise floor cannot be seen in a measurement either
        shown = [ln for ln in lines if ln[2] > floor / 3 and lo <= ln[1] <= hi]
        if shown:
            ax.plot(
                [ln[1] for ln in shown],
                [ln[2] for ln in shown],
                marker,
                ms=4,
                color=colour,
                ls="none",
                label=f"{model} model",
            )
    ax.grid(alpha=0.3)
    ax.set_ylim(bottom=max(floor / 10, 1e-6), top=float(a.max()) * 30 if a.size else None)


def spectra_figure(spectra: Sequence[SpectrumView]) -> Any:
    """The spectra figure: per channel the full spectrum and, right of it, a zoom on h1.

    The zoom spans h1 +- :data:`ZOOM_ORDERS` pinion shaft orders at full resolution, where the
    shaft-rate sidebands are visible (over 0-4096 Hz in ~1000 px one pixel is ~16 bins);
    without detected pinion sidebands the panel says so.
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import LogLocator, NullLocator

    n = len(spectra)
    height_in = 2.2 * n + 0.9
    # fixed margins (constrained layout measures every tick label: seconds per figure)
    fig = Figure(figsize=(13, height_in))
    axes = fig.subplots(
        n,
        2,
        squeeze=False,
        width_ratios=(2.2, 1.0),
        gridspec_kw={
            "left": 0.075,
            "right": 0.99,
            "bottom": 0.55 / height_in,
            "top": 1 - 0.6 / height_in,
            "hspace": 0.45,
            "wspace": 0.12,
        },
    )
    for row, sp in enumerate(spectra):
        ax, zax = axes[row, 0], axes[row, 1]
        if row:
            ax.sharex(axes[0, 0])
        full_f, full_a = np.asarray(sp.freqs_hz, dtype=float), np.asarray(sp.amplitude_m_s2)
        f, a = _peak_decimate(full_f, full_a, max_points=1500)  # ~1 point per pixel
        pos = a > 0
        floor = float(np.median(a[pos])) if pos.any() else 1e-6
        _draw_spectrum(ax, sp, f, a, floor, labels=False)
        ax.set_ylabel(f"{sp.channel}\nm/s² (peak)")
        window = zoom_window(sp)
        if window is None:
            zax.text(0.5, 0.5, "no pinion sidebands detected", ha="center", va="center")
            zax.set_axis_off()
            continue
        sel = (full_f >= window[0]) & (full_f <= window[1])
        _draw_spectrum(zax, sp, full_f[sel], full_a[sel], floor, labels=True)
        zax.set_xlim(*window)
        zax.set_title(f"{sp.channel}: h1 ± {ZOOM_ORDERS:g} pinion orders", fontsize=8)
    for ax in axes.flat:  # decades only: log axes otherwise label minor ticks too
        ax.yaxis.set_major_locator(LogLocator(base=10, numticks=5))
        ax.yaxis.set_minor_locator(NullLocator())
        ax.tick_params(labelsize=8)
    axes[0, 0].legend(loc="upper right", fontsize=8, ncol=5, framealpha=0.9)
    axes[-1, 0].set_xlabel("frequency (Hz)")
    axes[-1, 1].set_xlabel("frequency (Hz)")
    fig.suptitle("Averaged amplitude spectra (mesh harmonics and sidebands marked)", fontsize=11)
    return fig


def plot_spectra(spectra: Sequence[SpectrumView]) -> str:
    """Averaged spectra with harmonics, sidebands and model lines, as base64 PNG."""
    return _png(spectra_figure(spectra))


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return "—"
        if v == 0:
            return "0"
        a = abs(v)
        return f"{v:.4g}" if 1e-3 <= a < 1e5 else f"{v:.3e}"
    return html.escape(str(v))


def _kv_table(d: dict[str, Any]) -> str:
    rows = "".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{_fmt(v)}</td></tr>" for k, v in d.items()
    )
    return f"<table>{rows}</table>"


def _feature_units(data: ReportData) -> dict[str, str]:
    """Feature name -> unit, from the measured feature table (empty without one)."""
    f = data.features
    if f is None or not {"feature", "unit"} <= set(f.columns):
        return {}
    if "source" in f.columns:
        f = f[f["source"] == "measured"]
    return {str(k): str(v) for k, v in zip(f["feature"], f["unit"], strict=True)}


def _metrics_table(cm: dict[str, dict[str, float]], units: dict[str, str]) -> str:
    """Every condition metric per channel, in bench units (µm, mm/s, m/s²) as the CLI."""
    names = sorted({k for d in cm.values() for k in d})
    chans = list(cm)
    head = (
        "<tr><th>metric</th><th>unit</th>"
        + "".join(f"<th>{html.escape(c)}</th>" for c in chans)
        + "</tr>"
    )
    rows = []
    for n in names:
        unit, k = BENCH_UNITS.get(units.get(n, ""), (units.get(n, ""), 1.0))
        rows.append(
            f"<tr><td>{html.escape(n)}</td><td>{html.escape(unit)}</td>"
            + "".join(f'<td class="num">{_fmt(cm[c].get(n, math.nan) * k)}</td>' for c in chans)
            + "</tr>"
        )
    return f"<table>{head}{''.join(rows)}</table>"


def _model_summary_table(ms: dict[str, dict[str, float]]) -> str:
    models = list(ms)
    names = sorted({k for d in ms.values() for k in d})
    head = "<tr><th>quantity</th>" + "".join(f"<th>{html.escape(m)}</th>" for m in models)
    rows = "".join(
        f"<tr><td>{html.escape(n)}</td>"
        + "".join(f'<td class="num">{_fmt(ms[m].get(n, math.nan))}</td>' for m in models)
        + "</tr>"
        for n in names
    )
    return f"<table>{head}</tr>{rows}</table>"


def _models_in_order(data: ReportData) -> list[str]:
    if data.agreement is not None:
        return [m.model for m in data.agreement.models]
    return sorted(data.score.models) if data.score is not None else []


def render_html(data: ReportData) -> str:
    """The report as one HTML string (no scripts, no external resources).

    The first screen (1280x800) holds the operating point, the condition and model-agreement
    verdicts and the key table; then the spectra, the scores (sidebands folded), the error
    chart, the model results, the condition metrics (folded), warnings and provenance.
    """
    parts: list[str] = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(data.title)}</title><style>{_CSS}</style></head><body>",
        first_screen(data),
    ]
    if data.warnings:
        items = "".join(f"<li>{html.escape(w)}</li>" for w in data.warnings)
        parts.append(f'<ul class="warn">{items}</ul>')
    if data.spectra:
        parts.append(
            "<h2>Averaged spectra</h2>"
            + _img(plot_spectra(data.spectra), "averaged spectra with mesh harmonics")
            + '<p class="small">Log amplitude (m/s² peak). Red circles: detected mesh '
            "harmonics; purple squares: shaft-rate sidebands (labels: order and shaft, p "
            "pinion, g gear); triangles: lines the models predict at the sensors.</p>"
        )
    if data.score is not None:
        models = _models_in_order(data)
        parts.append("<h2>Model vs measurement</h2>" + score_table(data, models))
        parts.append(error_chart(data, models))
        if data.score.unscored:
            parts.append(
                '<p class="small">Measured but not predicted (not scored): '
                + html.escape(", ".join(data.score.unscored))
                + "</p>"
            )
    for heading, png, caption in data.figures:
        parts.append(
            f"<h2>{html.escape(heading)}</h2>"
            + _img(png, heading)
            + f'<p class="small">{html.escape(caption)}</p>'
        )
    if data.model_summary:
        parts.append(
            "<h2>Model results (seed Tables 3-5)</h2>" + _model_summary_table(data.model_summary)
        )
    if data.calibration:
        parts.append("<h2>Calibration</h2>" + _calibration_html(data.calibration))
    if data.condition_metrics:
        parts.append(
            "<h2>Condition metrics</h2><details><summary>every indicator per channel "
            f"({len({k for d in data.condition_metrics.values() for k in d})} rows)</summary>"
            + _metrics_table(data.condition_metrics, _feature_units(data))
            + '<p class="small">Bench units (µm, mm/s, m/s²) as the CLI prints them; 1: '
            "dimensionless.</p></details>"
        )
    meta = {k: v for k, v in data.metadata.items()}
    parts.append(
        "<h2>Provenance</h2>"
        + provenance_table({**meta, **data.provenance}, data.stages)
        + '<p class="small">Values shortened; report.json holds them in full.</p>'
    )
    parts.append("</body></html>")
    return "\n".join(parts)


def _calibration_html(cal: dict[str, Any]) -> str:
    rows = "".join(
        f'<tr><td>{html.escape(p["name"])}</td><td class="num">{_fmt(p["initial"])}</td>'
        f'<td class="num">{_fmt(p["fitted"])}</td><td class="num">{_fmt(p["std"])}</td>'
        f"<td>{html.escape(p.get('unit', ''))}</td></tr>"
        for p in cal.get("parameters", [])
    )
    table = (
        "<table><tr><th>parameter</th><th>initial</th><th>fitted</th><th>±1σ</th>"
        f"<th>unit</th></tr>{rows}</table>"
    )
    before, after = cal.get("score_before", {}), cal.get("score_after", {})
    summary = {
        "features fitted": cal.get("n_features", ""),
        "cost before": cal.get("cost_before", math.nan),
        "cost after": cal.get("cost_after", math.nan),
        "verdict before": f"{before.get('overall', '')} ({before.get('n_failed', '')} failing)",
        "verdict after": f"{after.get('overall', '')} ({after.get('n_failed', '')} failing)",
    }
    return table + _kv_table(summary)


def results_dict(data: ReportData) -> dict[str, Any]:
    """The report's results as a JSON-ready dict (what ``report.json`` holds)."""
    return jsonable(
        {
            "title": data.title,
            "metadata": data.metadata,
            # the model-agreement verdict of the scored models (the comparison ones aside)
            "overall": (
                data.agreement.verdict
                if data.agreement is not None
                else data.score.overall
                if data.score
                else None
            ),
            "condition": data.condition.to_dict() if data.condition is not None else None,
            "agreement": data.agreement.to_dict() if data.agreement is not None else None,
            "key_table": data.key_table,
            "score": data.score.to_dict() if data.score else None,
            "condition_metrics": data.condition_metrics,
            "model_summary": data.model_summary,
            "calibration": data.calibration,
            "warnings": list(data.warnings),
            "stages": [{"stage": s, "status": st, "seconds": t} for s, st, t in data.stages],
            "provenance": data.provenance,
            "predicted_lines": list(data.predicted_lines),
            **data.sections,
        }
    )


def write_report(data: ReportData, out_dir: str | Path, *, stem: str = "report") -> ReportFiles:
    """Write the report files into ``out_dir`` (created).

    ``<stem>.html``, ``<stem>.json``, ``<stem>_scores.parquet`` and ``<stem>_features.parquet``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    html_path = out / f"{stem}.html"
    html_path.write_text(render_html(data), encoding="utf-8")
    # the figures' canvases are freed: give them back before the Parquet writer loads (a long
    # validate's peak RSS is here, docs/endurance.md)
    from gearbench.job import release_freed_memory

    release_freed_memory()
    json_path = out / f"{stem}.json"
    json_path.write_text(
        json.dumps(results_dict(data), indent=2, allow_nan=False) + "\n", encoding="utf-8"
    )
    scores_path = None
    if data.score is not None:
        scores_path = out / f"{stem}_scores.parquet"
        data.score.to_frame().to_parquet(scores_path, index=False)
    feat_path = None
    if data.features is not None:
        feat_path = out / f"{stem}_features.parquet"
        data.features.to_parquet(feat_path, index=False)
    return ReportFiles(html_path, json_path, scores_path, feat_path)
