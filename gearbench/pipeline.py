"""The main job and the validation of a recording against the gear models (orchestration).

``run_main_job`` (command ``gearbench run``): synthetic NI-9234 bench run -> MCAP recording ->
one pass over it (analysis, Rerun traces, report window) -> lumped and contact models on the
recording's bench model -> predicted sensor features -> score -> HTML / JSON / Parquet report
-> Rerun ``.rrd``.

``validate_recording`` (command ``gearbench validate``): the second half of it for any recording.

Both return a :class:`JobResult` whose :meth:`~JobResult.to_dict` is the command's ``--json``.
The pieces live elsewhere: the pass in :mod:`gearbench.stream_pass`, the models and their
predictions in :mod:`gearbench.prediction`, the report in :mod:`gearbench.report.assemble`, the
text summary in :mod:`gearbench.cli.summary`.
"""

from __future__ import annotations

import sys
import uuid
from collections.abc import Sequence
from contextlib import closing
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from gearbench.errors import UsageError
from gearbench.job import (
    MODELS,
    JobResult,
    Progress,
    RunConfig,
    Stages,
    load_tolerances,
    make_output_folder,
    stderr_progress,
    validation_warnings,
)
from gearbench.prediction import (
    ModelRun,
    PredictionBench,
    bench_for_recording,
    lines_table,
    lumped_params_for,
    measured_noise_floor,
    predict_contact,
    predict_lumped,
    predicted_table,
)
from processing.scoring import Tolerances, score

if TYPE_CHECKING:
    from acquisition.replay import ReplaySource
    from gearbench.stream_pass import BlockSink
    from gearbench.verdicts import ConditionOptions
    from gearbench.viz.offline import RecordingView
    from gearbench.warmup import KernelWarmup
    from models.bench import BenchParams
    from models.lumped import LumpedParams
    from processing.analysis import AnalysisResult

__all__ = [
    "MODELS",
    "JobResult",
    "ModelRun",
    "RunConfig",
    "format_summary",
    "load_tolerances",
    "make_output_folder",
    "run_main_job",
    "stderr_progress",
    "validate_recording",
    "validation_warnings",
]


def _measured_features(analysis: AnalysisResult) -> pd.DataFrame:
    feats = analysis.features.copy()
    feats["source"] = "measured"
    return feats


def _run_model(bench: PredictionBench, name: str) -> ModelRun:
    return predict_lumped(bench) if name == "lumped" else predict_contact(bench)


_STAGE_NAMES = {
    "lumped": "lumped model (harmonic balance)",
    "contact": "contact model (time integration)",
}


def _open_view(
    src: ReplaySource, expected: int | None, rrd: Path, run_id: str | None
) -> tuple[RecordingView, list[BlockSink]]:
    """A Rerun view saving to ``rrd``, fed by the pass (its traces are logged as blocks come)."""
    from gearbench.viz.blueprint import default_blueprint
    from gearbench.viz.offline import APPLICATION_ID, RecordingView
    from gearbench.viz.viewer import Sinks, open_recording

    stream, md = src.stream, src.metadata
    rid = run_id or md.run_id or str(uuid.uuid4())
    rec = open_recording(
        APPLICATION_ID, rid, Sinks(save=rrd), default_blueprint(stream.channel_names)
    )
    first = src.recording.path if hasattr(src, "recording") else src.paths[0]  # type: ignore[attr-defined]
    rec.send_recording_name(Path(first).stem)
    rec.send_recording_start_time_nanos(stream.start_time_ns)
    view = RecordingView(rec, stream, md, total_samples=expected)
    return view, [view.push]


def _validate(
    path: Path,
    *,
    models: Sequence[str],
    tolerances: Tolerances,
    out_dir: Path,
    stages: Stages,
    calibrate: bool,
    rerun: bool,
    title: str,
    bench_params: BenchParams | None,
    bench_description: str | None,
    run_id: str | None = None,
    report: bool = True,
    lumped_params: LumpedParams | None = None,
    runup: bool = False,
    scored: Sequence[str] | None = None,
    condition: ConditionOptions | None = None,
    stiffness: str = "seed",
    warmup: KernelWarmup | None = None,
) -> JobResult:
    from gearbench.analysis import recording_warnings
    from gearbench.runup import RUNUP_CHANGE, runup_requested
    from gearbench.runup_condition import with_runup_condition
    from gearbench.stream_pass import stream_recording
    from gearbench.verdicts import agreement_from_score, assess_condition

    def close_recording(rec: object) -> None:
        # imported only when there is a view: gearbench.viz imports rerun (about 60 MiB)
        from gearbench.viz.viewer import close_recording as close

        close(rec)  # type: ignore[arg-type]

    out_dir.mkdir(parents=True, exist_ok=True)
    rrd = out_dir / "views.rrd"
    views: list[RecordingView] = []

    def on_open(src: ReplaySource, expected: int | None) -> list[BlockSink]:
        if not rerun:
            return []
        view, sinks = _open_view(src, expected, rrd, run_id)
        views.append(view)
        return sinks

    try:
        with stages.stage("replay + analysis"):
            passed = stream_recording(path, on_open=on_open, read_events=rerun)
        analysis, stream, metadata = passed.analysis, passed.stream, passed.metadata
        n = passed.tap.n_samples
        bench = bench_for_recording(
            metadata,
            stream,
            bench_params,
            description=bench_description,
            # --params: the lumped model's parameters, else those of --stiffness
            lumped=lumped_params
            if lumped_params is not None
            else lumped_params_for(stiffness, metadata.gear_pair),
        )
        runs: list[ModelRun] = []
        for name in models:
            with stages.stage(_STAGE_NAMES[name]):
                if name == "contact" and warmup is not None:
                    warmup.wait()  # its kernels, compiled on the other core meanwhile
                runs.append(_run_model(bench, name))
        bench.forget_coefficients()  # the models' 10 MB grids; a calibration makes them again
        measured = _measured_features(analysis)
        with stages.stage("predicted sensor features"):
            predicted = predicted_table(runs, analysis, stream, metadata, n)
        swept = None
        if runup_requested(analysis, runup) is not None:  # validated across speed (runup.md)
            stages.total += 1
            with stages.stage("run-up: order tracks + lumped speed sweep"):
                from gearbench.runup_validation import validate_runup

                swept = validate_runup(path, analysis, bench, runup)
            if swept is not None:
                measured, predicted = swept.measured, swept.predicted
                if swept.runup.speed_change >= RUNUP_CHANGE:
                    # judged on what is valid at a varying speed (gearbench.runup_condition)
                    analysis = with_runup_condition(path, analysis, swept.runup)
        with stages.stage("condition assessment"):
            cond = assess_condition(analysis, condition)
        with stages.stage("score"):
            sc = score(measured, predicted, tolerances)
        agreement = agreement_from_score(sc, scored)
        cal_dict = None
        if calibrate and swept is not None:
            stages.skip("calibration (least squares)", "not for a run-up (constant-speed fit)")
        elif calibrate:
            with stages.stage("calibration (least squares)"):
                from gearbench.calibrate import calibrate_lumped

                cal = calibrate_lumped(
                    measured,
                    bench,
                    rescore=lambda params: score(
                        measured,
                        predicted_table(
                            [predict_lumped(bench, params)], analysis, stream, metadata, n
                        ),
                        tolerances,
                    ),
                )
                cal_dict = cal.to_dict()
        features = pd.concat([measured, predicted], ignore_index=True)
        files: dict[str, Path] = {"recording": path}
        if rerun:
            with stages.stage("Rerun views (.rrd)"):
                view = views.pop()
                try:
                    if swept is not None:
                        from gearbench.viz.runup import log_runup

                        log_runup(view.logger.rec, swept.runup, stream.start_time_ns)
                    view.finish(
                        analysis=analysis,
                        runs=runs,
                        source_events=passed.events,
                        truncated=passed.truncated,
                    )
                finally:
                    close_recording(view.logger.rec)
                files["rrd"] = rrd
    finally:
        for view in views:  # a failure before the views were finished: close the file
            close_recording(view.logger.rec)
    warnings = recording_warnings(analysis) + validation_warnings(analysis, metadata)
    if swept is not None:
        warnings = [*recording_warnings(analysis), swept.warning()]
    if bench_params is None and metadata.source != "synthetic":
        warnings.append(
            "no bench description given (--bench FILE): the default bench is assumed (10 kg "
            "housings, NI-9234 card, 3/2 um run-out); absolute amplitudes depend on it"
        )
    if not report:
        stages.skip("report (HTML + JSON + Parquet)", "not requested")
    else:
        with stages.stage("report (HTML + JSON + Parquet)"):
            from gearbench.report import write_report
            from gearbench.report.assemble import plain, report_data

            data = report_data(
                title,
                analysis=analysis,
                metadata=metadata,
                stream=stream,
                window=passed.tap.window(stream.n_channels),
                window_start=passed.tap.start,
                runs=runs,
                score=sc,
                condition=cond,
                agreement=agreement,
                features=features,
                stages=stages.done,
                calibration=cal_dict,
                warnings=tuple(analysis.warnings)
                + (
                    tuple(validation_warnings(analysis, metadata))
                    if swept is None
                    else (swept.warning(),)
                ),
                extra_meta={"recording": str(path)},
                extra_provenance={
                    "measured noise floor (m/s^2 RMS)": dict(
                        zip(stream.channel_names, measured_noise_floor(analysis), strict=True)
                    ),
                    "bench model of the predictions": {
                        "description": bench.description,
                        "parameters": plain(bench.model.params),
                    },
                },
            )
            if swept is not None:
                data = replace(
                    data,
                    figures=(*data.figures, swept.figure()),
                    sections={**data.sections, "runup": swept.to_dict()},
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
        "condition": cond.level,
        "agreement": agreement.verdict,
        "warnings": warnings,
    }
    if swept is not None:
        summary["runup"] = swept.to_dict()
    return JobResult(
        run_id=run_id or metadata.run_id or path.stem,
        recording=path,
        score=sc,
        files=files,
        stages=tuple(stages.done),
        summary=summary,
        calibration=cal_dict,
        predicted_lines=tuple(lines_table([r.prediction for r in runs], 0.5 * stream.fs_hz)),
        condition=cond,
        agreement=agreement,
    )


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
    bench: BenchParams | str | Path | None = None,
    params: LumpedParams | str | Path | None = None,
    runup: bool = False,
    scored: Sequence[str] | None = None,
    condition: ConditionOptions | None = None,
    stiffness: str = "seed",
) -> JobResult:
    """Validate a recording against the models (``gearbench validate``).

    Parameters
    ----------
    path : path
        The MCAP recording; it is read once.
    models : sequence of str
        ``lumped`` and/or ``contact``.
    tolerances : Tolerances or None
        Scoring tolerances (defaults for None).
    out_dir : path or None
        Output folder (default ``out/<recording stem>``).
    calibrate : bool
        Also fit the lumped parameters to the measured harmonics.
    rerun : bool
        Also write ``views.rrd``.
    report : bool
        False: score without writing the HTML/JSON/Parquet files.
    progress : callable or None
        Progress messages.
    bench : BenchParams, path or None
        The recording's bench description (a ``BenchParams`` or its TOML file); None: the
        default bench (what a synthetic recording was generated with).
    params : LumpedParams, path or None
        The lumped model's parameters (a ``LumpedParams`` or its TOML file, e.g. another mean
        mesh stiffness); None: the bench's (the seed's).
    runup : bool
        Validate across speed even if no run-up is detected (``docs/runup.md``).
    scored : sequence of str or None
        The models in the agreement verdict (None: every model of ``models``); the others are
        run and shown for comparison.
    condition : ConditionOptions or None
        Limits file, ISO machine group and baseline recordings of the condition assessment.
    stiffness : {"seed", "geometry"}
        Mesh stiffness of the lumped prediction (``gearbench.prediction.lumped_params_for``):
        the seed's harmonic k_m or the potential-energy TVMS of the tooth geometry.

    Returns
    -------
    JobResult

    Examples
    --------
    >>> res = validate_recording("recordings/example_healthy.mcap", report=False)  # doctest: +SKIP
    >>> res.overall  # doctest: +SKIP
    'pass'
    """
    import glob

    p = Path(path)
    if not p.is_file() and not glob.has_magic(str(p)):  # a glob: a set of split files
        raise FileNotFoundError(2, "No such file or directory", str(p))
    bad = [m for m in models if m not in MODELS]
    if bad or not models:
        raise UsageError(f"model must be one of {', '.join(MODELS)} or both, got {list(models)}")
    extra = [m for m in scored or () if m not in models]
    if extra:
        raise UsageError(f"scored model(s) {extra} are not among the models run {list(models)}")
    lumped_params_for(stiffness)  # an unknown source fails before the recording is read
    description = None
    if isinstance(bench, str | Path):
        from gearbench.prediction import load_bench_params

        description = f"bench description {bench}"
        bench = load_bench_params(bench)
    if isinstance(params, str | Path):
        from gearbench.runup_validation import load_lumped_params

        params = load_lumped_params(params)
    out = Path(out_dir) if out_dir is not None else Path("out") / p.stem
    make_output_folder(out)  # before any stage: a bad -o fails at once, not after the models
    total = 4 + int(report) + len(models) + int(calibrate) + int(rerun)
    stages = Stages(progress, total)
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
        bench_params=bench,
        bench_description=description,
        lumped_params=params,
        runup=runup,
        scored=scored,
        condition=condition,
        stiffness=stiffness,
    )


def run_main_job(config: RunConfig | None = None, *, progress: Progress | None = None) -> JobResult:
    """The main job (``gearbench run``): see the module docstring.

    Parameters
    ----------
    config : RunConfig or None
        Options (defaults: 800 rpm, 165 N m, healthy, 10 s, seed 0, both models).
    progress : callable or None
        Progress messages.

    Returns
    -------
    JobResult
    """
    from acquisition.recording import record
    from acquisition.synthetic import SyntheticConfig, SyntheticNI9234
    from gearbench.warmup import start_contact_warmup
    from models.geometry import OperatingPoint

    cfg = config or RunConfig()
    out = cfg.out_dir if cfg.out_dir is not None else Path("out") / cfg.run_id
    make_output_folder(out)
    rec_dir = cfg.out_dir if cfg.out_dir is not None else cfg.recordings_dir
    rec_dir.mkdir(parents=True, exist_ok=True)
    rec_path = rec_dir / f"{cfg.run_id}.mcap"
    total = 5 + int(cfg.report) + len(cfg.models) + int(cfg.calibrate) + int(cfg.rerun)
    stages = Stages(progress, total)
    # a fresh install: the contact kernels compile on the other core during the first stages
    with closing(start_contact_warmup(cfg.models)) as warmup:
        if warmup.proc is not None and progress:
            progress(
                "first run after install: the contact model compiles on the other core meanwhile"
            )
        syn = SyntheticConfig(
            duration_s=cfg.duration_s,
            operating_point=OperatingPoint(cfg.speed_rpm, cfg.load_torque_nm),
            fault=cfg.fault,
            seed=cfg.seed,
        )
        if cfg.runup_start_rpm is not None:  # gearbench run --runup LO
            syn = replace(syn, speed_profile="runup", runup_start_rpm=cfg.runup_start_rpm)
        with stages.stage("synthetic bench run -> MCAP recording"):
            if rec_path.exists():
                rec_path.unlink()
            source = SyntheticNI9234(syn)
            # the id run prints is the id the recording, the report and a batch dataset carry
            record(
                source,
                rec_path,
                metadata=replace(source.metadata, run_id=cfg.run_id),
                progress=bool(progress) and sys.stderr.isatty(),
            )
        # the bench the run was generated on, without its fault: the fault is what is validated
        bench = cfg.bench if cfg.bench is not None else replace(syn.bench_params, fault="healthy")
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
            bench_params=bench,
            bench_description="the synthetic run's bench, fault-free",
            runup=cfg.runup_start_rpm is not None,
            scored=cfg.scored_models,
            condition=cfg.condition,
            stiffness=cfg.stiffness,
            warmup=warmup,
        )


def format_summary(result: JobResult) -> str:
    """The final summary table (:func:`gearbench.cli.summary.format_summary`)."""
    from gearbench.cli.summary import format_summary as fmt

    return fmt(result)
