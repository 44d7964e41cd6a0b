"""``batch analyze``: analyse many recordings in parallel into one feature dataset.

The client lists the recordings, keys each by the BLAKE2b of its bytes, skips the keys already
in the dataset and submits :func:`analyze_task` (path in, rows out) for the rest; a worker opens
the recording itself with :class:`acquisition.replay.ReplaySource` and runs the same analysis as
``gearbench analyze`` (:func:`gearbench.analysis.analyze_source`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from gearbench import __version__
from gearbench.batch.dataset import FEATURE_FIELDS, check_manifest
from gearbench.batch.executors import ExecutorSpec
from gearbench.batch.hashing import content_hash
from gearbench.batch.runner import BatchSummary, Failure, Job, RunRows, describe_error, run_batch
from gearbench.errors import UsageError

RECORDING_SUFFIX = ".mcap"
MEASURED_SOURCE = "measured"


@dataclass(frozen=True, slots=True)
class AnalyzeOptions:
    """Options of every analysis in a batch (recorded in the dataset manifest).

    Parameters
    ----------
    rpm : float or None
        Nominal pinion speed (rpm) to search around; ``None``: the recording's metadata.
    teeth_pinion, teeth_gear : int or None
        Tooth numbers; ``None``: the recording's metadata.
    validate : bool
        Also score each run against the model (adds the validation columns).
    """

    rpm: float | None = None
    teeth_pinion: int | None = None
    teeth_gear: int | None = None
    validate: bool = False

    def __post_init__(self) -> None:
        if self.rpm is not None and not (np.isfinite(self.rpm) and self.rpm > 0):
            raise UsageError(f"rpm must be > 0, got {self.rpm!r}")
        for name in ("teeth_pinion", "teeth_gear"):
            z = getattr(self, name)
            if z is not None and (not isinstance(z, int) or isinstance(z, bool) or z < 1):
                raise UsageError(f"{name} must be a positive integer, got {z!r}")

    def manifest(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if v is not None}


VALIDATION_FIELDS: tuple[pa.Field, ...] = ()


def extra_schema(options: AnalyzeOptions) -> pa.Schema:
    """Columns beyond the fixed ones that rows of this batch carry."""
    return pa.schema(list(VALIDATION_FIELDS) if options.validate else [])


def collect_recordings(paths: Sequence[str | Path]) -> list[Path]:
    """Expand files and directories (searched recursively for ``*.mcap``) into a sorted list.

    Files named explicitly are kept whatever their suffix (a damaged or mis-named file then
    fails in the batch, reported). A path that does not exist, or a directory without
    recordings, raises: that is a mistake on the command line, not a failing recording.
    """
    if not paths:
        raise UsageError("no recordings given: pass .mcap files and/or directories")
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(q for q in p.rglob(f"*{RECORDING_SUFFIX}") if q.is_file())
            if not found:
                raise UsageError(f"directory {p} holds no {RECORDING_SUFFIX} recordings")
            out += found
        elif p.exists():
            out.append(p)
        else:
            raise FileNotFoundError(2, "No such file or directory", str(p))
    unique = list(dict.fromkeys(q.resolve() for q in out))
    return unique


def plan_jobs(
    recordings: Sequence[Path], options: AnalyzeOptions
) -> tuple[list[Job], list[Failure]]:
    """Hash every recording; a file that cannot be read becomes a :class:`Failure`."""
    jobs, failed = [], []
    for p in recordings:
        try:
            key = content_hash(p)
        except OSError as exc:
            failed.append(Failure(str(p), describe_error(exc)))
            continue
        jobs.append(Job(item=str(p), key=key, args=(str(p), key, options)))
    return jobs, failed


def analyze_task(path: str, key: str, options: AnalyzeOptions) -> RunRows:
    """Analyse one recording (on a worker): its feature rows with run metadata columns."""
    from acquisition.replay import ReplaySource

    from gearbench.analysis import analyze_source

    with ReplaySource(path) as src:
        stream, meta = src.stream, src.metadata
        result = analyze_source(
            src,
            teeth_pinion=options.teeth_pinion,
            teeth_gear=options.teeth_gear,
            rpm=options.rpm,
        )
    features = result.features
    sources = sorted(set(features["source"].astype(str)))
    if sources != [MEASURED_SOURCE]:
        raise UsageError(f"analysis returned rows of source(s) {sources}, expected 'measured'")
    n = len(features)
    op, pair = meta.operating_point, meta.gear_pair
    run = {
        "run_id": meta.run_id or Path(path).stem,
        "content_hash": key,
        "source_path": str(Path(path).resolve()),
        "start_time": pd.Timestamp(stream.start_time_ns, unit="ns", tz="UTC"),
        "speed_rpm": float(op.speed_rpm),
        "load_torque_nm": float(op.load_torque_nm),
        "measured_speed_rpm": float(result.speed_rpm),
        "teeth_pinion": int(options.teeth_pinion or pair.teeth_pinion),
        "teeth_gear": int(options.teeth_gear or pair.teeth_gear),
        "seed": meta.seed,
        "duration_s": float(getattr(result, "duration_s", np.nan)),
        "fs_hz": float(stream.fs_hz),
        "recorded_with": meta.software_version,
        "analysed_with": __version__,
    }
    rows = pd.DataFrame({k: [v] * n for k, v in run.items()})
    for f in FEATURE_FIELDS:
        rows[f.name] = features[f.name].to_numpy()
    return RunRows(
        source=MEASURED_SOURCE,
        fault=meta.fault,
        rows=rows,
        warnings=tuple(result.warnings),
    )


def analyze_batch(
    paths: Sequence[str | Path],
    dataset: str | Path,
    *,
    options: AnalyzeOptions | None = None,
    executor: ExecutorSpec | None = None,
    progress: bool = False,
) -> BatchSummary:
    """Analyse the recordings in ``paths`` (files or directories) into ``dataset``.

    Recordings whose content is already in the dataset are skipped; one that fails is
    reported in the summary and the rest go on. See ``docs/batch.md``.
    """
    t0 = time.perf_counter()
    options = options or AnalyzeOptions()
    recordings = collect_recordings(paths)
    check_manifest(dataset, "analyze", options.manifest())
    jobs, failed = plan_jobs(recordings, options)
    return run_batch(
        "analyze",
        jobs,
        analyze_task,
        dataset,
        executor=executor,
        extra_schema=extra_schema(options),
        pre_failed=failed,
        progress=progress,
        started=t0,
    )
