"""Offline view: a recording (or any source) with its analysis and model overlays.

One pass over the blocks does everything: the traces are logged, the display spectrum and
spectrogram accumulate, and, when asked, the analysis (``processing.analysis.analyze``) consumes
the same blocks, so memory stays bounded however long the recording is.
"""

from __future__ import annotations

import queue
import threading
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from acquisition.source import Source
from gearbench.viz.blueprint import default_blueprint
from gearbench.viz.logger import BenchLogger, ViewSettings
from gearbench.viz.viewer import Sinks, WebViewer, close_recording, open_recording
from models.response import Response
from processing.errors import ProcessingError

APPLICATION_ID = "gearbench"


@dataclass(frozen=True)
class ViewSummary:
    """What was logged (the ``gearbench view --json`` output).

    Attributes
    ----------
    recording : str
        The recording path (or ``"<source>"``).
    rrd : str or None
        The saved ``.rrd`` path.
    recording_id : str
        Rerun recording id.
    channels : tuple of str
    fs_hz : float
    samples : int
        Samples per channel logged.
    duration_s : float
    decimation : int
        Samples per min/max bin (1 = full rate).
    trace_points : int
        Points per channel of each trace.
    analysis : bool
        Whether an analysis result was logged.
    models : tuple of str
        Model overlays logged.
    elapsed_s : float
        Wall time of the logging (s).
    web_url, grpc_url : str or None
        Where the served viewer is.
    truncated : bool
        The recording had no footer (a killed recorder); what could be read was shown.
    warnings : tuple of str
        The analysis' warnings.
    """

    recording: str
    rrd: str | None
    recording_id: str
    channels: tuple[str, ...]
    fs_hz: float
    samples: int
    duration_s: float
    decimation: int
    trace_points: int
    analysis: bool
    models: tuple[str, ...]
    elapsed_s: float
    web_url: str | None = None
    grpc_url: str | None = None
    truncated: bool = False
    warnings: tuple[str, ...] = field(default_factory=tuple)


def _log_and_analyze(src: Source, logger: BenchLogger, settings: Any | None) -> Any:
    """Log the blocks here while ``processing.analysis.analyze`` consumes the same blocks in a
    worker thread (NumPy, SciPy and Rerun release the GIL, so the two overlap). The queue
    between them is bounded: memory stays bounded, and logging waits when analysis lags."""
    from processing.analysis import analyze

    stream, md = src.stream, src.metadata
    q: queue.Queue[NDArray[np.float32] | None] = queue.Queue(maxsize=64)
    out: dict[str, Any] = {}

    def feed() -> Iterator[NDArray[np.float32]]:
        while (item := q.get()) is not None:
            yield item
        out["fed"] = True

    def work() -> None:
        try:
            out["result"] = analyze(
                feed(),
                fs_hz=stream.fs_hz,
                channel_names=stream.channel_names,
                teeth_pinion=md.gear_pair.teeth_pinion,
                teeth_gear=md.gear_pair.teeth_gear,
                nominal_rpm=md.operating_point.speed_rpm,
                settings=settings,
            )
        except BaseException as exc:  # re-raised in the caller's thread
            out["error"] = exc
            # drain, so the producer never blocks on a dead worker
            while "fed" not in out and q.get() is not None:
                pass

    worker = threading.Thread(target=work, name="gearbench-view-analysis", daemon=True)
    worker.start()
    try:
        for block in src.blocks():
            logger.push(block)
            q.put(block.data)
    finally:
        q.put(None)
        worker.join()
    if "error" in out:
        raise out["error"]
    return out["result"]


def log_source(
    source: Source,
    rec: rr.RecordingStream,
    *,
    total_samples: int | None = None,
    analysis: Any | None = None,
    compute_analysis: bool = False,
    analysis_settings: Any | None = None,
    models: Sequence[Response | None] = (),
    model_lines: Mapping[str, Mapping[str, tuple[Any, ...]]] | None = None,
    events: Sequence[Any] = (),
    settings: ViewSettings | None = None,
) -> tuple[BenchLogger, Any | None]:
    """Log every block of ``source`` and what belongs with it to ``rec``.

    Parameters
    ----------
    source : Source
        Opened or not; it is entered here.
    rec : rerun.RecordingStream
        The recording to log to.
    total_samples : int or None
        Samples per channel, when known (decides envelope decimation).
    analysis : AnalysisResult or None
        A precomputed analysis to show (spectra, detections, metrics).
    compute_analysis : bool
        Run ``processing.analysis.analyze`` on the same pass when ``analysis`` is None.
    analysis_settings : AnalysisSettings or None
        Passed to ``analyze``.
    models : sequence of Response
        Model responses to overlay (``/model/<model>/...``); ``None`` entries are skipped.
    model_lines : mapping or None
        ``{model: {channel: (freqs_hz, amplitudes[, labels])}}`` predicted at the sensors;
        models without a response get their lines only.
    events : sequence
        Extra events (objects or dicts with ``time_ns``, ``kind``, ``message``).
    settings : ViewSettings or None

    Returns
    -------
    (BenchLogger, AnalysisResult or None)
    """
    with source as src:
        stream, md = src.stream, src.metadata
        logger = BenchLogger(rec, stream, md, total_samples=total_samples, settings=settings)
        logger.log_setup()
        result = analysis
        if result is None and compute_analysis:
            try:
                result = _log_and_analyze(src, logger, analysis_settings)
            except ProcessingError as exc:
                # The views are still worth showing; the failure is reported, not hidden.
                logger.analysis_error = str(exc)
                logger.event(stream.start_time_ns, "ERROR", f"analysis not possible: {exc}")
        else:
            for block in src.blocks():
                logger.push(block)
        logger.log_events(getattr(src, "events", ()) or ())
        if getattr(src, "truncated", False):
            logger.event(
                stream.start_time_ns,
                "WARN",
                f"recording is truncated (no footer): showing the {logger.samples_logged} "
                "samples per channel that could be read",
            )
    logger.log_events(events)
    logger.finish(display_spectrum=result is None)
    if result is not None:
        logger.log_analysis(result)
    else:
        logger.log_nominal_markers()
    named = set()
    for resp in models:
        if resp is None:
            continue
        named.add(resp.model)
        lines = (model_lines or {}).get(resp.model)
        logger.log_model(resp, predicted_lines=lines)
    for model, lines in (model_lines or {}).items():
        if model not in named:  # a prediction without a time response: its lines only
            logger.log_model(None, name=model, predicted_lines=lines)
    logger.flush_events()
    return logger, result


def log_recording(
    path: str | Path,
    *,
    save: Path | None = None,
    analysis: Any | None = None,
    compute_analysis: bool = False,
    models: Sequence[Response | None] = (),
    model_lines: Mapping[str, Mapping[str, tuple[Any, ...]]] | None = None,
    connect: str | None = None,
    viewer: WebViewer | None = None,
    spawn: bool = False,
    settings: ViewSettings | None = None,
    recording_id: str | None = None,
) -> ViewSummary:
    """Open an MCAP recording in Rerun with its analysis and model overlays.

    Parameters
    ----------
    path : path
        The recording (``acquisition.replay.ReplaySource`` reads it, streaming).
    save : Path or None
        Write an ``.rrd`` file.
    analysis : AnalysisResult or None
        Precomputed analysis; with ``compute_analysis`` it is computed on the same pass.
    models : sequence of Response
        Model overlays.
    model_lines : mapping or None
        Predicted sensor lines per model and channel (see :func:`log_source`).
    connect : str or None
        Stream to a running viewer (``rerun+http://HOST:PORT/proxy``).
    viewer : WebViewer or None
        A started web viewer (served on 127.0.0.1) to stream to.
    spawn : bool
        Start the native viewer (needs a display).
    settings : ViewSettings or None
    recording_id : str or None
        Rerun recording id; default: the run id of the recording, else a new UUID.
    """
    from acquisition.replay import ReplaySource, inspect

    t0 = time.perf_counter()
    p = Path(path)
    info = inspect(p)
    total = _total_samples(info)
    source = ReplaySource(p)
    md = source.metadata
    rid = recording_id or md.run_id or str(uuid.uuid4())
    sinks = Sinks(save=save, connect=connect, serve=viewer is not None, spawn=spawn)
    rec = open_recording(
        APPLICATION_ID,
        rid,
        sinks,
        default_blueprint(source.stream.channel_names),
        viewer=viewer,
    )
    try:
        rec.send_recording_name(p.stem)
        rec.send_recording_start_time_nanos(source.stream.start_time_ns)
        logger, result = log_source(
            source,
            rec,
            total_samples=total,
            analysis=analysis,
            compute_analysis=compute_analysis,
            models=models,
            model_lines=model_lines,
            settings=settings,
        )
    finally:
        close_recording(rec)
    return ViewSummary(
        recording=str(p),
        rrd=None if save is None else str(save),
        recording_id=rid,
        channels=logger.stream.channel_names,
        fs_hz=logger.stream.fs_hz,
        samples=logger.samples_logged,
        duration_s=logger.samples_logged / logger.stream.fs_hz,
        decimation=logger.factor,
        trace_points=logger.points_logged,
        analysis=result is not None,
        models=tuple(
            dict.fromkeys([*(r.model for r in models if r is not None), *(model_lines or {})])
        ),
        elapsed_s=time.perf_counter() - t0,
        web_url=None if viewer is None else viewer.web_url,
        grpc_url=None if viewer is None else viewer.grpc_url,
        truncated=bool(getattr(source, "truncated", False)),
        warnings=tuple(getattr(result, "warnings", ()) or ())
        + ((f"analysis not possible: {logger.analysis_error}",) if logger.analysis_error else ()),
    )


def _total_samples(info: Any) -> int | None:
    """Samples per channel from a ``RecordingInfo`` (duck-typed)."""
    for name in ("n_samples", "samples", "total_samples", "samples_per_channel"):
        v = getattr(info, name, None)
        if isinstance(v, int | np.integer):
            return int(v)
    dur = getattr(info, "duration_s", None)
    fs = getattr(info, "fs_hz", None) or getattr(getattr(info, "stream", None), "fs_hz", None)
    if dur is not None and fs:
        return round(float(dur) * float(fs))
    return None
