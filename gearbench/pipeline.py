"""The main job and the validation of a recording against the gear models.

``run_main_job`` (command ``gearbench run``): synthetic NI-9234 bench run -> MCAP recording ->
replay + analysis -> lumped and contact models -> predicted sensor features -> score -> HTML /
JSON / Parquet report -> Rerun ``.rrd``.

``validate_recording`` (command ``gearbench validate``): the second half of it for any recording.

Both return a :class:`JobResult` whose :meth:`~JobResult.to_dict` is the command's ``--json``.
Heavy libraries (numba models, mcap, rerun, matplotlib) are imported inside the functions.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gearbench import __version__
from gearbench.config import read_toml_table
from gearbench.errors import UsageError
from processing.errors import ProcessingError
from processing.scoring import Score, Tolerances, score

MODELS: tuple[str, ...] = ("lumped", "contact")

# stage name -> modules it needs (owned by other areas; checked before the job starts)
STAGE_MODULES: dict[str, tuple[str, ...]] = {
    "synthetic bench run": ("acquisition.synthetic",),
    "MCAP recording": ("acquisition.recording",),
    "replay + analysis": ("acquisition.replay", "gearbench.analysis", "processing.analysis"),
    "lumped model": ("models.lumped",),
    "contact model": ("models.contact",),
    "Rerun views": ("gearbench.viz",),
}

Progress = Callable[[str], None]


class StagesNotBuilt(UsageError):
    """Some stage of the job is not implemented yet (the job says which, and does not run)."""


def load_tolerances(path: str | Path | None) -> Tolerances:
    """Tolerances from a TOML file (see ``docs/validation.md``), or the defaults for ``None``.

    Unknown metric names, unknown keys and negative values are errors (one line, exit 2).
    """
    if path is None:
        return Tolerances()
    data = read_toml_table(path)
    try:
        return Tolerances.from_mapping(data, where=str(path))
    except ProcessingError as exc:
        raise UsageError(str(exc)) from None


def missing_stages(models: Sequence[str] = MODELS, *, rerun: bool = True) -> list[str]:
    """Stages whose modules are not there yet (the job says so instead of pretending)."""
    out = []
    for stage, mods in STAGE_MODULES.items():
        if stage == "lumped model" and "lumped" not in models:
            continue
        if stage == "contact model" and "contact" not in models:
            continue
        if stage == "Rerun views" and not rerun:
            continue
        if any(importlib.util.find_spec(m) is None for m in mods):
            out.append(stage)
    return out


@dataclass(frozen=True)
class RunConfig:
    """Options of the main job (defaults: the seed's operating point, 10 s, healthy)."""

    speed_rpm: float = 800.0
    load_torque_nm: float = 165.0
    fault: str = "healthy"
    duration_s: float = 10.0
    seed: int = 0
    models: tuple[str, ...] = MODELS
    out_dir: Path | None = None  # default: out/<run_id>; the recording goes to recordings/
    recordings_dir: Path = Path("recordings")
    tolerances: Tolerances = field(default_factory=Tolerances)
    rerun: bool = True
    calibrate: bool = False
    report: bool = True  # False: score only (no HTML/JSON/Parquet), for sweeps and tests

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and 1.0 <= self.duration_s <= 600.0):
            raise UsageError(f"duration must be between 1 and 600 s, got {self.duration_s!r}")
        bad = [m for m in self.models if m not in MODELS]
        if bad or not self.models:
            raise UsageError(f"model must be one of {', '.join(MODELS)} or both, got {bad}")

    @property
    def run_id(self) -> str:
        return (
            f"run_{self.speed_rpm:g}rpm_{self.load_torque_nm:g}Nm_{self.fault}_"
            f"{self.duration_s:g}s_seed{self.seed}"
        )


@dataclass(frozen=True)
class JobResult:
    """What the job (or a validation) produced."""

    run_id: str
    recording: Path
    score: Score
    files: dict[str, Path]
    stages: tuple[tuple[str, str, float], ...]
    summary: dict[str, Any]
    calibration: dict[str, Any] | None = None

    @property
    def overall(self) -> str:
        return self.score.overall

    def to_dict(self) -> dict[str, Any]:
        """JSON of ``gearbench run --json`` / ``gearbench validate --json``."""
        d = self.score.to_dict()
        return {
            "run_id": self.run_id,
            "overall": d["overall"],
            "models": d["models"],
            "metrics": d["metrics"],
            "closer": d["closer"],
            "unscored": d["unscored"],
            "n_metrics": d["n_metrics"],
            "n_failed": d["n_failed"],
            "failed": d["failed"],
            "recording": str(self.recording),
            "files": {k: str(v) for k, v in self.files.items()},
            "stages": [{"stage": s, "status": st, "seconds": t} for s, st, t in self.stages],
            "summary": self.summary,
            "calibration": self.calibration,
        }


class _Stages:
    """Times the stages and reports them to a progress callback."""

    def __init__(self, progress: Progress | None, total: int) -> None:
        self.progress = progress
        self.total = total
        self.done: list[tuple[str, str, float]] = []

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        i = len(self.done) + 1
        if self.progress:
            self.progress(f"[{i}/{self.total}] {name} ...")
        t0 = time.perf_counter()
        try:
            yield
        except BaseException:
            self.done.append((name, "failed", time.perf_counter() - t0))
            raise
        dt = time.perf_counter() - t0
        self.done.append((name, "ok", dt))
        if self.progress:
            self.progress(f"[{i}/{self.total}] {name}: done in {dt:.1f} s")

    def skip(self, name: str, why: str) -> None:
        self.done.append((name, f"skipped: {why}", 0.0))


def stderr_progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --- models ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ModelRun:
    """One model's results for the recording's conditions."""

    name: str
    prediction: Any  # gearbench.predict.SensorPrediction
    response: Any  # models.response.Response (for views and summaries)
    summary: dict[str, float]
    params: Any
    seconds: float


def _bench_config(metadata: Any, fs_hz: float, duration_s: float, channels: Any) -> Any:
    """The synthetic configuration that describes the recording's bench, fault-free."""
    from acquisition.synthetic import SyntheticConfig

    return SyntheticConfig(
        duration_s=duration_s,
        fs_hz=fs_hz,
        operating_point=metadata.operating_point,
        gear_pair=metadata.gear_pair,
        fault="healthy",
        seed=metadata.seed or 0,
        channels=tuple(channels),
    )


@dataclass(frozen=True, eq=False)
class Bench:
    """The recording's bench: configuration and the lines it adds to any model."""

    config: Any
    reference: Any
    lines: tuple[tuple[Any, ...], ...]


def make_bench(metadata: Any, stream: Any, n_samples: int) -> Bench:
    from gearbench.predict import synthetic_bench

    cfg = _bench_config(metadata, stream.fs_hz, n_samples / stream.fs_hz, stream.channels)
    _, ref, lines = synthetic_bench(cfg)
    return Bench(cfg, ref, lines)


def run_lumped(bench: Bench, lumped: Any = None) -> ModelRun:
    """Lumped model (harmonic balance) at the bench's operating point -> sensor prediction."""
    from acquisition.transfer import support_coefficients
    from gearbench.predict import lumped_prediction, model_summary
    from models.lumped import steady_state

    t0 = time.perf_counter()
    cfg = bench.config
    params = lumped if lumped is not None else cfg.lumped_params
    pair, op = cfg.gear_pair, cfg.operating_point
    ss = steady_state(pair, op, params, n_harmonics=cfg.model_harmonics)
    pred = lumped_prediction(
        ss,
        cfg.channels,
        support_coefficients(pair, params),
        cfg.transfer,
        bench=bench.lines,
        info={"solver": "harmonic balance", "n_harmonics": ss.harmonics.shape[1] - 1},
    )
    resp = ss.to_response(n_periods=20, points_per_period=64)
    return ModelRun(
        "lumped", pred, resp, model_summary(steady=ss), params, time.perf_counter() - t0
    )


def run_contact(bench: Bench, duration_s: float = 0.3) -> ModelRun:
    """Contact model (time integration) at the bench's operating point -> sensor prediction.

    The response is sampled at 32 points per mesh period so a whole number of periods fits the
    FFT. The bearing force that the housing transfer turns into acceleration uses the supports
    of the contact model when it has them, else those of the lumped bench.
    """
    from acquisition.transfer import support_coefficients
    from gearbench.predict import contact_prediction, model_summary
    from models.contact import ContactParams, simulate_contact

    t0 = time.perf_counter()
    cfg = bench.config
    pair, op = cfg.gear_pair, cfg.operating_point
    params = ContactParams()
    f_m = pair.mesh_frequency_hz(op.speed_rpm)
    resp = simulate_contact(pair, op, params, duration_s=duration_s, out_step_s=1.0 / (32 * f_m))
    support_fields = (
        "k_px_n_per_m",
        "k_py_n_per_m",
        "k_gx_n_per_m",
        "k_gy_n_per_m",
        "support_damping_ratio",
    )
    own = {k: getattr(params, k) for k in support_fields if getattr(params, k, None) is not None}
    sup_src = replace(cfg.lumped_params, **own)
    pred = contact_prediction(
        resp,
        cfg.channels,
        support_coefficients(pair, sup_src),
        cfg.transfer,
        n_periods=40,
        n_harmonics=int(bench.reference.shape[1] - 1),
        bench=bench.lines,
        info={"solver": "contact time integration", "duration_s": duration_s},
    )
    return ModelRun(
        "contact", pred, resp, model_summary(response=resp), params, time.perf_counter() - t0
    )


# --- the shared validation part -------------------------------------------------------------


def _analysis_features(analysis: Any) -> pd.DataFrame:
    feats = analysis.features.copy()
    feats["source"] = "measured"
    return feats


def measured_noise_floor(analysis: Any) -> list[float]:
    """Per channel: the white-noise RMS (m/s^2) of the measurement's averaged spectrum."""
    from gearbench.predict import noise_floor_rms

    s = analysis.settings
    nperseg = round(s.segment_s * analysis.fs_hz)
    return [
        noise_floor_rms(
            ca.spectrum_amplitude,
            ca.spectrum_freqs_hz,
            fs_hz=analysis.fs_hz,
            nperseg=nperseg,
            window=s.window,
            averages=analysis.averages,
        )
        for ca in analysis.channels
    ]


def _predicted_table(
    runs: Sequence[ModelRun], analysis: Any, metadata: Any, stream: Any, n_samples: int
) -> pd.DataFrame:
    from gearbench.predict import force_features, predicted_features
    from processing.analysis import analyze

    pair = metadata.gear_pair
    names = list(stream.channel_names)

    def analyze_signal(sig: np.ndarray) -> pd.DataFrame:
        res = analyze(
            [sig],
            fs_hz=stream.fs_hz,
            channel_names=names,
            teeth_pinion=pair.teeth_pinion,
            teeth_gear=pair.teeth_gear,
            nominal_rpm=metadata.operating_point.speed_rpm,
            settings=analysis.settings,
        )
        return pd.DataFrame(res.features)

    noise = measured_noise_floor(analysis)
    tables = []
    for r in runs:
        tables.append(
            predicted_features(
                r.prediction,
                analyze_signal,
                fs_hz=stream.fs_hz,
                n_samples=n_samples,
                noise_rms_m_s2=noise,
            )
        )
        tables.append(force_features(r.summary, r.name))
    return pd.concat(tables, ignore_index=True)


def _report_data(
    title: str,
    analysis: Any,
    metadata: Any,
    stream: Any,
    samples: np.ndarray,
    runs: Sequence[ModelRun],
    sc: Score,
    features: pd.DataFrame,
    stages: Sequence[tuple[str, str, float]],
    calibration: dict[str, Any] | None,
    extra_meta: dict[str, Any],
    extra_provenance: dict[str, Any] | None = None,
) -> Any:
    from gearbench.predict import mesh_phase_alignment
    from gearbench.report import ChannelTrace, ReportData, SpectrumView
    from models.serde import to_dict

    fs = stream.fs_hz
    # a 40 ms window in the middle of the record (past the AC-coupling transient)
    n_win = round(0.04 * fs)
    start = max(0, samples.shape[1] // 2 - n_win // 2)
    seg = samples[:, start : start + n_win].astype(float)
    t = (start + np.arange(seg.shape[1])) / fs
    traces = []
    shifts = {}
    for r in runs:
        shifts[r.name] = mesh_phase_alignment(seg[0], fs, r.prediction, 0) - (
            2 * np.pi * r.prediction.mesh_frequency_hz * t[0]
        )
    model_sig = {
        r.name: r.prediction.signal(
            fs, seg.shape[1], phase_shift_rad=shifts[r.name], first_sample=start
        )
        for r in runs
    }
    for i, ch in enumerate(stream.channel_names):
        traces.append(
            ChannelTrace(
                ch, t, seg[i], {name: s[i, : seg.shape[1]] for name, s in model_sig.items()}
            )
        )
    spectra = []
    for ca in analysis.channels:
        harm = tuple(
            (f"h{h.order}", float(h.frequency_hz), float(h.amplitude)) for h in ca.harmonics
        )
        sbs = tuple(
            (
                f"h{s.harmonic}{int(s.offset_order):+d}{str(s.shaft)[0]}",
                float(s.frequency_hz),
                float(s.amplitude),
            )
            for s in ca.sidebands
        )
        model_lines = {
            r.name: tuple(
                (lab, f, a) for lab, f, a in r.prediction.lines().get(ca.name, []) if f < fs / 2
            )
            for r in runs
        }
        spectra.append(
            SpectrumView(
                ca.name,
                np.asarray(ca.spectrum_freqs_hz, dtype=float),
                np.asarray(ca.spectrum_amplitude, dtype=float),
                harm,
                sbs,
                model_lines,
            )
        )
    cm = {ca.name: {k: float(v) for k, v in dict(ca.metrics).items()} for ca in analysis.channels}
    for ca in analysis.channels:
        cm[ca.name]["velocity RMS (mm/s)"] = float(ca.velocity_rms_mm_s)
        cm[ca.name]["displacement p-p (um)"] = float(ca.displacement_pp_um)
    op = metadata.operating_point
    pair = metadata.gear_pair
    meta = {
        "run id": metadata.run_id,
        "source": metadata.source,
        "fault": metadata.fault,
        "seed": metadata.seed,
        "speed (rpm)": op.speed_rpm,
        "load torque (N m)": op.load_torque_nm,
        "measured speed (rpm)": float(analysis.speed_rpm),
        "teeth pinion / gear": f"{pair.teeth_pinion} / {pair.teeth_gear}",
        "mesh frequency (Hz)": pair.mesh_frequency_hz(op.speed_rpm),
        "sample rate (Hz)": fs,
        "channels": ", ".join(stream.channel_names),
        "device": f"{stream.device.model} {stream.device.serial}",
        "recorded with": metadata.software_version,
        **extra_meta,
    }
    provenance = {
        "gearbench version": __version__,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "processing settings": _plain(analysis.settings),
        "gear pair": to_dict(pair),
        "operating point": to_dict(op),
        "models": {r.name: _plain(r.params) for r in runs},
        "model info": {r.name: r.prediction.info for r in runs},
        "tolerances": sc.tolerances.to_dict(),
        **(extra_provenance or {}),
    }
    return ReportData(
        title=f"gearbench validation: {title}",
        metadata=meta,
        traces=tuple(traces),
        spectra=tuple(spectra),
        score=sc,
        condition_metrics=cm,
        model_summary={r.name: r.summary for r in runs},
        calibration=calibration,
        provenance=provenance,
        features=features,
        warnings=tuple(analysis.warnings) + tuple(validation_warnings(analysis, metadata)),
        stages=tuple(stages),
    )


def validation_warnings(analysis: Any, metadata: Any) -> list[str]:
    """What makes a steady-state comparison doubtful for this recording."""
    out = []
    track = np.asarray(getattr(analysis, "speed_track_rpm", np.zeros(0)), dtype=float)
    track = track[np.isfinite(track)]
    if track.size > 1:
        mid = float(np.median(track))
        spread = float(track.max() - track.min())
        if mid > 0 and spread > 0.02 * mid:
            out.append(
                f"speed varies by {spread:.0f} rpm ({100 * spread / mid:.0f} %) over the record: "
                "the models are steady-state predictions at "
                f"{metadata.operating_point.speed_rpm:g} rpm; a run-up is not validated by them"
            )
    nominal = float(metadata.operating_point.speed_rpm)
    if nominal > 0 and abs(float(analysis.speed_rpm) - nominal) > 0.01 * nominal:
        out.append(
            f"measured speed {float(analysis.speed_rpm):.1f} rpm differs from the recording's "
            f"operating point {nominal:g} rpm by more than 1 %; the models use the latter"
        )
    return out


def _plain(obj: Any) -> Any:
    import dataclasses

    from gearbench.cli.output import jsonable

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        try:
            from models.serde import to_dict

            return to_dict(obj)
        except TypeError:
            pass
    return jsonable(obj)


def _read_samples(path: Path) -> tuple[Any, Any, np.ndarray]:
    from acquisition.replay import ReplaySource

    with ReplaySource(path) as src:
        stream, metadata = src.stream, src.metadata
        blocks = [b.data for b in src.blocks()]
    samples = np.concatenate(blocks, axis=1) if blocks else np.zeros((stream.n_channels, 0))
    return stream, metadata, samples


def _validate(
    path: Path,
    *,
    models: Sequence[str],
    tolerances: Tolerances,
    out_dir: Path,
    stages: _Stages,
    calibrate: bool,
    rerun: bool,
    title: str,
    run_id: str | None = None,
    report: bool = True,
) -> JobResult:
    from gearbench.analysis import analyze_recording, recording_warnings
    from gearbench.report import write_report

    with stages.stage("replay + analysis"):
        analysis = analyze_recording(path)
        stream, metadata, samples = _read_samples(path)
    n = samples.shape[1]
    runs: list[ModelRun] = []
    if "lumped" in models:
        with stages.stage("lumped model (harmonic balance)"):
            bench = make_bench(metadata, stream, n)
            runs.append(run_lumped(bench))
    else:
        bench = make_bench(metadata, stream, n)
    if "contact" in models:
        with stages.stage("contact model (time integration)"):
            runs.append(run_contact(bench))
    measured = _analysis_features(analysis)
    with stages.stage("predicted sensor features"):
        predicted = _predicted_table(runs, analysis, metadata, stream, n)
    with stages.stage("score"):
        sc = score(measured, predicted, tolerances)
    cal_dict = None
    if calibrate:
        with stages.stage("calibration (least squares)"):
            from gearbench.calibrate import calibrate_lumped

            cal = calibrate_lumped(
                measured,
                bench,
                rescore=lambda params: score(
                    measured,
                    _predicted_table(
                        [run_lumped(bench, params)],
                        analysis,
                        metadata,
                        stream,
                        n,
                    ),
                    tolerances,
                ),
            )
            cal_dict = cal.to_dict()
    features = pd.concat([measured, predicted], ignore_index=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {"recording": path}
    rrd = out_dir / "views.rrd"
    if rerun:
        with stages.stage("Rerun views (.rrd)"):
            from gearbench.viz import log_recording

            model_lines = {
                r.name: {
                    ch: (
                        np.array([f for _, f, _ in ls]),
                        np.array([a for _, _, a in ls]),
                    )
                    for ch, ls in r.prediction.lines().items()
                }
                for r in runs
            }
            log_recording(
                path,
                save=rrd,
                analysis=analysis,
                models=[r.response for r in runs],
                model_lines=model_lines,
            )
            files["rrd"] = rrd
    if not report:
        stages.skip("report (HTML + JSON + Parquet)", "not requested")
    else:
        with stages.stage("report (HTML + JSON + Parquet)"):
            data = _report_data(
                title,
                analysis,
                metadata,
                stream,
                samples,
                runs,
                sc,
                features,
                stages.done,
                cal_dict,
                {"recording": str(path)},
                {
                    "measured noise floor (m/s^2 RMS)": dict(
                        zip(stream.channel_names, measured_noise_floor(analysis), strict=True)
                    ),
                    "bench (synthetic configuration of the predictions)": _plain(bench.config),
                },
            )
            rf = write_report(data, out_dir)
            files["html"] = rf.html
            files["json"] = rf.json
            if rf.scores_parquet:
                files["scores_parquet"] = rf.scores_parquet
            if rf.features_parquet:
                files["features_parquet"] = rf.features_parquet
    summary = {
        "speed_rpm": float(metadata.operating_point.speed_rpm),
        "load_torque_nm": float(metadata.operating_point.load_torque_nm),
        "fault": metadata.fault,
        "measured_speed_rpm": float(analysis.speed_rpm),
        "channels": {
            ca.name: {
                "mesh_frequency_hz": float(ca.mesh_frequency_hz),
                "velocity_rms_mm_s": float(ca.velocity_rms_mm_s),
                "displacement_pp_um": float(ca.displacement_pp_um),
            }
            for ca in analysis.channels
        },
        "models": {r.name: r.summary for r in runs},
        "warnings": recording_warnings(analysis) + validation_warnings(analysis, metadata),
    }
    return JobResult(
        run_id=run_id or metadata.run_id or path.stem,
        recording=path,
        score=sc,
        files=files,
        stages=tuple(stages.done),
        summary=summary,
        calibration=cal_dict,
    )


def make_output_folder(out: Path) -> None:
    """Create the output folder ``out`` (and its parents) before any stage runs.

    Raises
    ------
    UsageError
        ``out`` exists and is not a folder.
    OSError
        It cannot be created (read-only or missing parent, a file in its path, permissions).
    """
    if out.exists() and not out.is_dir():
        raise UsageError(f"the output folder (-o) must be a folder, got the existing file {out}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise OSError(exc.errno, f"cannot create the output folder ({why})", str(out)) from None


def validate_recording(
    path: str | Path,
    *,
    models: Sequence[str] = ("lumped",),
    tolerances: Tolerances | None = None,
    out_dir: str | Path | None = None,
    calibrate: bool = False,
    rerun: bool = False,
    report: bool = True,
    progress: Progress | None = None,
) -> JobResult:
    """Validate a recording against the models (``gearbench validate``).

    Output goes to ``out_dir`` (default ``out/<recording stem>``); ``report=False`` scores
    without writing the HTML/JSON/Parquet files.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(2, "No such file or directory", str(p))
    bad = [m for m in models if m not in MODELS]
    if bad or not models:
        raise UsageError(f"model must be one of {', '.join(MODELS)} or both, got {list(models)}")
    missing = missing_stages(models, rerun=rerun)
    missing = [m for m in missing if m not in ("synthetic bench run", "MCAP recording")]
    if missing:
        raise StagesNotBuilt(f"stages not built yet: {', '.join(missing)}")
    out = Path(out_dir) if out_dir is not None else Path("out") / p.stem
    make_output_folder(out)  # before any stage: a bad -o fails at once, not after the models
    total = 3 + int(report) + len(models) + int(calibrate) + int(rerun)
    stages = _Stages(progress, total)
    return _validate(
        p,
        models=tuple(models),
        tolerances=tolerances or Tolerances(),
        out_dir=out,
        stages=stages,
        calibrate=calibrate,
        rerun=rerun,
        title=p.name,
        report=report,
    )


def run_main_job(config: RunConfig | None = None, *, progress: Progress | None = None) -> JobResult:
    """The main job (``gearbench run``): see the module docstring."""
    cfg = config or RunConfig()
    missing = missing_stages(cfg.models, rerun=cfg.rerun)
    if missing:
        raise StagesNotBuilt(f"stages not built yet: {', '.join(missing)}")
    from acquisition.recording import record
    from acquisition.synthetic import SyntheticConfig, SyntheticNI9234
    from models.geometry import OperatingPoint

    out = cfg.out_dir if cfg.out_dir is not None else Path("out") / cfg.run_id
    make_output_folder(out)
    rec_dir = cfg.out_dir if cfg.out_dir is not None else cfg.recordings_dir
    rec_dir.mkdir(parents=True, exist_ok=True)
    rec_path = rec_dir / f"{cfg.run_id}.mcap"
    total = 4 + int(cfg.report) + len(cfg.models) + int(cfg.calibrate) + int(cfg.rerun)
    stages = _Stages(progress, total)
    syn = SyntheticConfig(
        duration_s=cfg.duration_s,
        operating_point=OperatingPoint(cfg.speed_rpm, cfg.load_torque_nm),
        fault=cfg.fault,
        seed=cfg.seed,
    )
    with stages.stage("synthetic bench run -> MCAP recording"):
        if rec_path.exists():
            rec_path.unlink()
        record(SyntheticNI9234(syn), rec_path, progress=bool(progress) and sys.stderr.isatty())
    return _validate(
        rec_path,
        models=cfg.models,
        tolerances=cfg.tolerances,
        out_dir=out,
        stages=stages,
        calibrate=cfg.calibrate,
        rerun=cfg.rerun,
        title=cfg.run_id,
        run_id=cfg.run_id,
        report=cfg.report,
    )


# --- human summary ----------------------------------------------------------------------------


# SI inside, bench units on screen: displacement in um, velocity in mm/s.
_DISPLAY_UNITS: dict[str, tuple[str, float]] = {"m": ("um", 1e6), "m/s": ("mm/s", 1e3)}


def format_summary(result: JobResult) -> str:
    """The final summary table of ``gearbench run`` / ``validate`` (plain text)."""
    sc = result.score
    models = sorted(sc.models)
    lines = [
        f"{result.run_id}: overall {sc.overall.upper()} "
        f"({', '.join(f'{m}: {sc.models[m]}' for m in models)}; "
        f"{len(sc.failed())} of {len(sc.metrics)} metric scores fail)",
        "",
    ]
    by_name: dict[str, dict[str, Any]] = {}
    for m in sc.metrics:
        by_name.setdefault(m.name, {"m": m})[m.model] = m
    head = f"{'metric':<34s} {'unit':<6s} {'measured':>10s}" + "".join(
        f" {name:>20s}" for name in models
    )
    lines.append(head)
    lines.append("-" * len(head))
    sb: dict[str, list[int]] = {name: [0, 0] for name in models}
    for name, group in by_name.items():
        first = group["m"]
        if first.kind == "sideband_amplitude":
            for model in models:
                if model in group:
                    sb[model][0] += 1
                    sb[model][1] += group[model].verdict == "fail"
            continue
        unit, scale = _DISPLAY_UNITS.get(first.unit, (first.unit, 1.0))
        cells = []
        for model in models:
            ms = group.get(model)
            if ms is None:
                cells.append(f" {'-':>20s}")
                continue
            rel = f"{100 * ms.relative_error:+.0f}%" if math.isfinite(ms.relative_error) else "n/a"
            mark = "ok" if ms.verdict == "pass" else "FAIL"
            cell = f"{ms.predicted * scale:.4g} {rel} {mark}"
            cells.append(f" {cell:>20s}")
        lines.append(f"{name:<34s} {unit:<6s} {first.measured * scale:>10.4g}" + "".join(cells))
    if any(v[0] for v in sb.values()):
        lines.append(
            "sidebands: "
            + "; ".join(f"{m}: {v[0]} scored, {v[1]} fail" for m, v in sb.items() if v[0])
        )
    fails = sc.failed()
    if fails:
        lines.append("")
        lines.append(
            "failing: "
            + ", ".join(f"{m.name} [{m.model}]" for m in fails[:12])
            + (f" ... and {len(fails) - 12} more" if len(fails) > 12 else "")
        )
    cal = result.calibration
    if cal:
        lines.append("")
        lines.append(
            f"calibration ({cal['n_features']} harmonic amplitudes, cost "
            f"{cal['cost_before']:.3g} -> {cal['cost_after']:.3g}):"
        )
        for p in cal["parameters"]:
            lines.append(
                f"  {p['name']:<34s} {p['initial']:.4g} -> {p['fitted']:.4g} "
                f"+- {p['std']:.2g} {p['unit']}"
            )
        before, after = cal.get("score_before") or {}, cal.get("score_after") or {}
        if before and after:
            lines.append(
                f"  score with the fitted parameters: {after['overall']} "
                f"({after['n_failed']} failing; before: {before['overall']}, "
                f"{before['n_failed']} failing)"
            )
    for w in result.summary.get("warnings", []):
        lines.append(f"warning: {w}")
    lines.append("")
    stage_time = sum(t for _, _, t in result.stages)
    lines.append(f"stages: {len(result.stages)} in {stage_time:.1f} s")
    for k, v in result.files.items():
        lines.append(f"  {k:<17s} {v}")
    return "\n".join(lines)
