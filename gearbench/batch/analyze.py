"""``batch analyze``: analyse many recordings in parallel into one feature dataset.

The client lists the recordings, keys each by the BLAKE2b of its bytes, skips the keys already
in the dataset and submits :func:`analyze_task` (path in, rows out) for the rest; a worker opens
the recording itself (:class:`acquisition.replay.ReplaySource` for its description) and runs the
same analysis as ``gearbench analyze`` (:func:`gearbench.analysis.analyze_recording`).
"""

from __future__ import annotations

import concurrent.futures as cf
import time
from collections import Counter
from collections.abc import Generator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
from numpy.typing import NDArray

from gearbench import __version__
from gearbench.batch.dataset import (
    FEATURE_FIELDS,
    OPTIONAL_FEATURE_COLUMNS,
    bench_unit_arrays,
    bench_units,
    check_manifest,
    done_keys,
    encode_run,
    encode_run_columns,
    run_id_claims,
    unique_run_id,
)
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
        Nominal pinion speed (rpm) to search around; ``None``: each recording's metadata.
    search_speed : bool
        Ignore the recorded speed and estimate it over ``settings.rpm_range``.
    teeth_pinion, teeth_gear : int or None
        Tooth numbers; ``None``: each recording's metadata.
    settings : processing.analysis.AnalysisSettings or None
        Analysis settings; ``None``: the defaults of ``gearbench analyze``.
    validate : bool
        Also validate each run against the lumped model with
        :func:`gearbench.pipeline.validate_recording` (adds :data:`VALIDATION_FIELDS`; needs the
        default analysis options, which is what ``gearbench validate`` uses).
    reports_dir : str or None
        With ``validate``: where each run's validation report goes (``<reports_dir>/<key>/``).
        Not part of the manifest (it does not change the rows).
    """

    rpm: float | None = None
    search_speed: bool = False
    teeth_pinion: int | None = None
    teeth_gear: int | None = None
    settings: Any = None
    validate: bool = False
    reports_dir: str | None = None

    def __post_init__(self) -> None:
        if self.rpm is not None and not (np.isfinite(self.rpm) and self.rpm > 0):
            raise UsageError(f"rpm must be > 0, got {self.rpm!r}")
        if self.rpm is not None and self.search_speed:
            raise UsageError("give either rpm or search_speed, not both")
        for name in ("teeth_pinion", "teeth_gear"):
            z = getattr(self, name)
            if z is not None and (not isinstance(z, int) or isinstance(z, bool) or z < 1):
                raise UsageError(f"{name} must be a positive integer, got {z!r}")
        if self.validate:
            custom = [
                n
                for n in ("rpm", "search_speed", "teeth_pinion", "teeth_gear", "settings")
                if getattr(self, n) not in (None, False)
            ]
            if custom:
                raise UsageError(
                    "validate scores the default analysis (as gearbench validate does); "
                    f"drop {', '.join(custom)} or run without validate"
                )
            if not self.reports_dir:
                raise UsageError("validate needs reports_dir (where the run reports go)")

    def manifest(self) -> dict[str, Any]:
        """The options as plain JSON values (``settings`` as its full field table)."""
        from models.serde import to_dict
        from processing.analysis import AnalysisSettings

        out: dict[str, Any] = {
            "rpm": self.rpm,
            "search_speed": self.search_speed,
            "teeth_pinion": self.teeth_pinion,
            "teeth_gear": self.teeth_gear,
            "validate": self.validate,
        }
        out["settings"] = to_dict(self.settings or AnalysisSettings())
        return out


VALIDATION_MODEL = "lumped"
VALIDATION_FIELDS: tuple[pa.Field, ...] = (
    pa.field("validation_model", pa.string()),  # the model scored against
    pa.field("predicted_value", pa.float64()),  # its prediction of this row (null: not scored)
    pa.field("abs_error", pa.float64()),  # predicted - measured, in unit
    pa.field("allowed_error", pa.float64()),  # max(absolute, relative * |measured|)
    pa.field("verdict", pa.string()),  # pass / fail; null for rows that are not scored
    pa.field("run_verdict", pa.string()),  # the run's overall verdict (every row)
    pa.field("report_html", pa.string()),  # the run's validation report
)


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


def recorded_run_id(path: str | Path) -> str:
    """The run id in a recording's metadata.

    The file stem when unset or unreadable (the analysis then reports the damage).
    """
    return _metadata_run_id(path) or Path(path).stem


def _metadata_run_id(path: str | Path) -> str:
    """The run id the recording's metadata holds; "" when unset or unreadable."""
    from acquisition.replay import ReplaySource

    try:
        with ReplaySource(path) as src:
            return str(src.metadata.run_id or "")
    except Exception:  # a damaged file fails in its task, with the reader's message
        return ""


HASH_THREADS = 4
"""Threads the client hashes recordings with (:func:`stream_jobs`)."""


def plan_jobs(
    recordings: Sequence[Path], options: AnalyzeOptions, dataset: str | Path | None = None
) -> tuple[list[Job], list[Failure]]:
    """Hash every recording and give it a run id unique in ``dataset`` (all of them first).

    See :func:`stream_jobs` (the same jobs, made while a batch runs) and
    :func:`~gearbench.batch.dataset.unique_run_id`; a file that cannot be read becomes a
    :class:`Failure`.
    """
    jobs: list[Job] = []
    failed: list[Failure] = []
    for got in stream_jobs(recordings, options, dataset):
        if isinstance(got, Failure):
            failed.append(got)
        else:
            jobs.append(got)
    return jobs, failed


def stream_jobs(
    recordings: Sequence[Path],
    options: AnalyzeOptions,
    dataset: str | Path | None = None,
    *,
    defer_keys: bool = False,
) -> Generator[Job | Failure, None, None]:
    """The recordings' jobs in order, each as soon as its content key is known.

    The run ids come first, from each recording's metadata (~1 ms a file). A run id that no
    other content claims (not twice in the batch, not in ``dataset``) is the recording's own
    whatever its key, so those recordings are hashed in the background (:data:`HASH_THREADS`
    threads) while the jobs already made are being analysed: the workers do not wait for the
    whole batch to be hashed (10,000 hour-long recordings: ~20 min of it). The recordings whose
    id others claim are hashed first, since their ids depend on the keys
    (:func:`~gearbench.batch.dataset.unique_run_id`). The jobs are those of
    :func:`plan_jobs`, in the same order; a file that cannot be read is a :class:`Failure`.

    With ``defer_keys`` and a dataset that holds no run yet, the client hashes nothing it
    need not: a recording whose metadata names a run id nobody else in the batch claims is
    a content of its own (the id is part of the content), so nothing can be skipped for it
    and its job goes out with ``key`` None, for its task to hash on the worker
    (:func:`analyze_task`). Hashing is then spread over the workers instead of being the
    client's serial work (~10 ms a one-minute recording: what capped two workers' scaling on
    two cores, and a fleet's at ~30 workers; docs/batch.md). The rest (ids claimed twice,
    recordings without an id, any batch into a dataset with runs) is hashed here as before.
    """
    claims, used = run_id_claims(dataset) if dataset is not None else ({}, set())
    named = [_metadata_run_id(p) for p in recordings]
    bases = [n or Path(p).stem for n, p in zip(named, recordings, strict=True)]
    count = Counter(bases)
    shared = [i for i, b in enumerate(bases) if count[b] > 1 or b in claims or b in used]
    deferred: set[int] = set()
    if defer_keys and (dataset is None or not done_keys(dataset)):
        deferred = {i for i, n in enumerate(named) if n and count[n] == 1} - set(shared)
    pool = cf.ThreadPoolExecutor(max_workers=HASH_THREADS)
    try:
        # hashing reads every byte: BLAKE2b and file reads release the GIL, so a few threads
        # overlap the reads of files not in the page cache (network storage) with the digests
        keys: dict[int, str | OSError] = dict(
            zip(shared, pool.map(_hash_or_error, [recordings[i] for i in shared]), strict=True)
        )
        for i, k in keys.items():
            if not isinstance(k, OSError):
                claims.setdefault(bases[i], set()).add(k)
        rest = [i for i in range(len(recordings)) if i not in keys and i not in deferred]
        later = pool.map(_hash_or_error, [recordings[i] for i in rest])  # all submitted now
        for i, p in enumerate(recordings):
            if i in deferred:  # its own run id: hashed by its task
                yield Job(item=str(p), key=None, args=(str(p), None, options, bases[i], bases[i]))
                continue
            key = keys[i] if i in keys else next(later)
            if isinstance(key, OSError):
                yield Failure(str(p), describe_error(key))
                continue
            base = bases[i]
            run_id = unique_run_id(base, key, claims, used)
            yield Job(item=str(p), key=key, args=(str(p), key, options, run_id, base))
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _hash_or_error(path: Path) -> str | OSError:
    """The content key of a recording, or the OSError that reading it gave."""
    try:
        return content_hash(path)
    except OSError as exc:
        return exc


def analyze_task(
    path: str,
    key: str | None,
    options: AnalyzeOptions,
    run_id: str | None = None,
    recorded_id: str | None = None,
) -> RunRows:
    """Analyse one recording (on a worker): its feature rows with run metadata columns.

    Parameters
    ----------
    path : str
        The recording.
    key : str or None
        Its content key; None: hashed here first (:func:`stream_jobs` with ``defer_keys``),
        and returned as the result's ``key``.
    options : AnalyzeOptions
        Analysis options of the batch.
    run_id, recorded_id : str, optional
        The dataset's unique run id and the recording's own (default: the recording's).

    Returns
    -------
    RunRows
        One row per (channel, feature) in bench units; undetected lines have a null value;
        encoded as the run's Parquet file (``parquet``; ``rows`` is None).
    """
    from acquisition.replay import ReplaySource
    from gearbench.analysis import analyze_source

    if key is None:  # the batch's client left the hashing to the worker (a fresh dataset)
        key = content_hash(path)
    # one open for the run's description and the analysis (gearbench.analysis.analyze_recording
    # is this same call on its own ReplaySource)
    with ReplaySource(path) as src:
        stream, meta = src.stream, src.metadata
        result = analyze_source(
            src,
            teeth_pinion=options.teeth_pinion,
            teeth_gear=options.teeth_gear,
            rpm=options.rpm,
            settings=options.settings,
            search_speed=options.search_speed,
        )
    features = _feature_columns(result)
    sources = sorted({str(v) for v in features["source"]})
    if sources != [MEASURED_SOURCE]:
        raise UsageError(f"analysis returned rows of source(s) {sources}, expected 'measured'")
    n = len(features["source"])
    op, pair = meta.operating_point, meta.gear_pair
    recorded = recorded_id or meta.run_id or Path(path).stem
    run = {
        "run_id": run_id or recorded,
        "recorded_run_id": recorded,
        "content_hash": key,
        "source_path": str(Path(path).resolve()),
        "start_time": pd.Timestamp(stream.start_time_ns, unit="ns", tz="UTC"),
        "speed_rpm": float(op.speed_rpm),
        "load_torque_nm": float(op.load_torque_nm),
        "measured_speed_rpm": float(result.speed_rpm),
        "teeth_pinion": int(options.teeth_pinion or pair.teeth_pinion),
        "teeth_gear": int(options.teeth_gear or pair.teeth_gear),
        "seed": meta.seed,
        "duration_s": float(result.duration_s),
        "fs_hz": float(stream.fs_hz),
        "recorded_with": meta.software_version,
        "analysed_with": __version__,
    }
    # every column as one NumPy array, the frame made once (pandas column by column, then
    # masks and unit renames on the frame, cost ~8 ms a run: more than writing it)
    cols: dict[str, Any] = {k: [v] * n for k, v in run.items()}  # dtypes inferred as before
    for f in FEATURE_FIELDS:
        if f.name not in OPTIONAL_FEATURE_COLUMNS:
            cols[f.name] = features[f.name]
    _detections(cols, result)
    if options.validate:
        rows = _validation_columns(pd.DataFrame(cols), path, key, options)
        rows = bench_units(rows, ("value", *_VALIDATION_VALUE_COLUMNS))
        data, n = encode_run(rows, extra=extra_schema(options)), len(rows)
    else:
        _bench_units(cols)
        data = encode_run_columns(cols, extra=extra_schema(options))
    return RunRows(
        source=MEASURED_SOURCE,
        fault=meta.fault,
        rows=None,
        warnings=tuple(result.warnings),
        parquet=data,
        n_rows=n,
        key=key,
    )


def _feature_columns(result: Any) -> dict[str, NDArray[Any]]:
    """The result's feature table as NumPy columns, made from its rows without the frame.

    ``result.features``' values and dtypes: object for the text columns (None where pandas
    has NA), float64 with NaN, int64 (``tests/test_batch_encode.py`` holds them equal).
    """
    from processing.analysis.features import feature_rows
    from processing.features import FEATURE_SCHEMA

    rows = feature_rows(result)
    out: dict[str, NDArray[Any]] = {}
    for name, dtype, _ in FEATURE_SCHEMA:
        vals = [getattr(r, name) for r in rows]
        if dtype == "string":
            col = np.empty(len(vals), dtype=object)
            col[:] = [v if v is None or isinstance(v, str) else str(v) for v in vals]
        else:
            col = np.asarray(vals, dtype=dtype)
        out[name] = col
    return out


def _bench_units(cols: dict[str, Any]) -> None:
    """:func:`~gearbench.batch.dataset.bench_units` on the column arrays, in place."""
    converted = bench_unit_arrays(cols["unit"], cols["feature"])
    if converted is not None:
        factors, cols["unit"], cols["feature"] = converted
        cols["value"] = cols["value"] * factors  # x * 1.0 is x (NaN stays NaN)


_VALIDATION_VALUE_COLUMNS = ("predicted_value", "abs_error", "allowed_error")


def _detections(cols: dict[str, Any], result: Any) -> None:
    """``detected`` for the line rows (null value when not detected), the ISO zone letter.

    Works on the column arrays in place: ``detected`` and ``text`` are added, ``value`` is
    float64 with NaN for lines not detected and for the zone rows (the zone is the letter in
    ``text``, no 1..4 code), whose ``unit`` becomes ``ISO zone``.
    """
    detected: dict[tuple[str, str], bool] = {}
    zones: dict[str, str] = {}
    for c in result.channels:
        for h in c.harmonics:
            detected[(c.name, f"harmonic_{h.order}_amplitude")] = bool(h.significant)
        for sb in c.sidebands:
            ok = bool(sb.significant) and bool(getattr(sb, "resolved", True))
            detected[(c.name, f"sideband_{sb.label}_amplitude")] = ok
        zones[c.name] = c.iso_zone or ""
    chans = [str(c) for c in cols["channel"]]
    feats = [str(f) for f in cols["feature"]]
    flag = [detected.get(k) for k in zip(chans, feats, strict=True)]
    detected_col = np.empty(len(flag), dtype=object)
    detected_col[:] = flag
    lost = np.array([f is False for f in flag], dtype=bool)  # None (not a line) stays
    zone_row = np.array([f == "iso_zone" for f in feats], dtype=bool)
    value = np.asarray(cols["value"], dtype=np.float64).copy()
    value[lost | zone_row] = np.nan
    text = np.empty(len(feats), dtype=object)
    text[:] = [zones.get(ch) or None if z else None for ch, z in zip(chans, zone_row, strict=True)]
    unit = np.asarray(cols["unit"], dtype=object).copy()
    unit[zone_row] = "ISO zone"
    cols.update(value=value, unit=unit, detected=detected_col, text=text)


def _validation_columns(
    rows: pd.DataFrame, path: str, key: str, options: AnalyzeOptions
) -> pd.DataFrame:
    """Join the lumped-model score of the recording onto its measured rows."""
    from gearbench.pipeline import validate_recording

    assert options.reports_dir is not None  # checked by AnalyzeOptions
    job = validate_recording(
        path, models=(VALIDATION_MODEL,), out_dir=Path(options.reports_dir) / key
    )
    sc = job.score.to_frame()
    sc = sc[sc["model"] == VALIDATION_MODEL].loc[
        :, ["channel", "feature", "predicted", "abs_error", "allowed", "verdict"]
    ]
    sc = sc.rename(columns={"predicted": "predicted_value", "allowed": "allowed_error"})
    out = rows.merge(sc, on=["channel", "feature"], how="left", validate="one_to_one")
    out["validation_model"] = VALIDATION_MODEL
    out["run_verdict"] = job.overall
    out["report_html"] = str(Path(job.files["html"]).resolve())
    return out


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
    if options.reports_dir is not None:  # workers may run elsewhere: give them an absolute path
        options = replace(options, reports_dir=str(Path(options.reports_dir).resolve()))
    recordings = collect_recordings(paths)
    manifest = options.manifest()
    check_manifest(dataset, "analyze", manifest, create=False)  # written with the first run
    jobs: Sequence[Job | Failure] | Generator[Job | Failure, None, None]
    if executor is None or executor.kind == "local":
        # in-process the tasks run on this thread: hashing threads beside it only contend for
        # the GIL and the cores (measured: 0.8x the throughput of hashing everything first)
        planned, failures = plan_jobs(recordings, options, dataset)
        jobs = [*failures, *planned]
    else:  # on a cluster the workers hash what the client need not (a fresh dataset)
        jobs = stream_jobs(recordings, options, dataset, defer_keys=True)
    try:
        return run_batch(
            "analyze",
            jobs,
            analyze_task,
            dataset,
            executor=executor,
            extra_schema=extra_schema(options),
            progress=progress,
            started=t0,
            manifest=manifest,
            expected=len(recordings),
        )
    finally:
        if isinstance(jobs, Generator):
            jobs.close()  # a batch that stopped early: the hashing threads stop too
