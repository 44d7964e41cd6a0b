"""What a job is: its options, its result, its stages and the checks before it runs.

:class:`RunConfig` (options of ``gearbench run``), :class:`JobResult` (what ``run`` and
``validate`` produced; :meth:`JobResult.to_dict` is their ``--json``), :class:`Stages` (timed
stages reported to a progress callback), :func:`load_tolerances`, :func:`make_output_folder`
and :func:`validation_warnings`. The orchestration is :mod:`gearbench.pipeline`.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gearbench.config import read_toml_table
from gearbench.errors import UsageError
from processing.errors import ProcessingError
from processing.scoring import Score, Tolerances

if TYPE_CHECKING:
    from acquisition.contracts import RunMetadata
    from gearbench.verdicts import Agreement, ConditionOptions
    from models.bench import BenchParams
    from processing.analysis import AnalysisResult
    from processing.assessment import ConditionAssessment

#: The models a job can score.
MODELS: tuple[str, ...] = ("lumped", "contact")

Progress = Callable[[str], None]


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


@dataclass(frozen=True)
class RunConfig:
    """Options of the main job (defaults: the seed's operating point, 10 s, healthy)."""

    speed_rpm: float = 800.0
    load_torque_nm: float = 165.0
    fault: str = "healthy"
    duration_s: float = 10.0
    seed: int = 0
    models: tuple[str, ...] = MODELS
    # the models in the agreement verdict (None: every model run); the others are comparison
    scored_models: tuple[str, ...] | None = None
    condition: ConditionOptions | None = None  # limits, machine group, baseline recordings
    out_dir: Path | None = None  # default: out/<run_id>; the recording goes to recordings/
    recordings_dir: Path = Path("recordings")
    tolerances: Tolerances = field(default_factory=Tolerances)
    rerun: bool = True
    calibrate: bool = False
    report: bool = True  # False: score only (no HTML/JSON/Parquet), for sweeps and tests
    bench: BenchParams | None = None  # the synthetic bench's, fault-free, when None
    runup_start_rpm: float | None = None  # a run-up from this speed to speed_rpm (docs/runup.md)
    stiffness: str = "seed"  # mesh stiffness of the lumped prediction: "seed" or "geometry"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and 1.0 <= self.duration_s <= 600.0):
            raise UsageError(f"duration must be between 1 and 600 s, got {self.duration_s!r}")
        bad = [m for m in self.models if m not in MODELS]
        if bad or not self.models:
            raise UsageError(f"model must be one of {', '.join(MODELS)} or both, got {bad}")
        lo = self.runup_start_rpm
        if lo is not None and not (math.isfinite(lo) and 0 < lo < self.speed_rpm):
            raise UsageError(
                f"--runup must be between 0 and --rpm ({self.speed_rpm:g}) rpm, got {lo!r}"
            )
        extra = [m for m in self.scored_models or () if m not in self.models]
        if extra:
            raise UsageError(f"scored model(s) {extra} are not among the models run")
        if self.stiffness not in ("seed", "geometry"):
            raise UsageError(f"stiffness must be seed or geometry, got {self.stiffness!r}")

    @property
    def run_id(self) -> str:
        """``run_<rpm>rpm_<torque>Nm_<fault>_<duration>s_seed<seed>``."""
        return (
            f"run_{self.speed_rpm:g}rpm_{self.load_torque_nm:g}Nm_{self.fault}_"
            f"{self.duration_s:g}s_seed{self.seed}"
            + ("" if self.runup_start_rpm is None else f"_runup{self.runup_start_rpm:g}")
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
    predicted_lines: tuple[dict[str, Any], ...] = ()
    condition: ConditionAssessment | None = None
    agreement: Agreement | None = None

    @property
    def overall(self) -> str:
        """The model-agreement verdict, ``pass`` or ``fail``, of the scored models."""
        return self.agreement.verdict if self.agreement is not None else self.score.overall

    def to_dict(self) -> dict[str, Any]:
        """JSON of ``gearbench run --json`` / ``gearbench validate --json``."""
        d = self.score.to_dict()
        return {
            "run_id": self.run_id,
            "overall": self.overall,
            "condition": self.condition.to_dict() if self.condition is not None else None,
            "agreement": self.agreement.to_dict() if self.agreement is not None else None,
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
            "predicted_lines": list(self.predicted_lines),
        }


def release_freed_memory() -> bool:
    """Give the heap memory freed so far back to the system (glibc's ``malloc_trim``).

    A stage's large temporaries are freed when it ends, but glibc keeps much of that memory
    in its heap (its mmap threshold grows with the arrays freed), so the next stage would
    start from the previous one's peak. Trimming between stages lowers a long ``validate``'s
    peak RSS by 10-20 MB (docs/endurance.md) for well under a millisecond. Arrow's memory pool,
    if pyarrow is loaded, gives back its unused memory too. False (the C heap untouched) on a
    C library without ``malloc_trim`` (macOS, musl, Windows).
    """
    global _TRIM
    if _TRIM is None:
        try:
            import ctypes

            _TRIM = ctypes.CDLL(None).malloc_trim
        except (AttributeError, OSError, TypeError):
            _TRIM = False
    arrow = sys.modules.get("pyarrow")  # never imported for this
    if arrow is not None:
        # Arrow's own allocator (mimalloc) keeps what a Parquet write freed: ~11 of the ~15 MB
        # the first write of a process adds
        arrow.default_memory_pool().release_unused()
    if _TRIM is False:
        return False
    _TRIM(0)
    return True


_TRIM: Any = None  # glibc's malloc_trim, found on first use (False: not available)


class Stages:
    """Times the stages and reports them to a progress callback (and trims the heap after each)."""

    def __init__(self, progress: Progress | None, total: int) -> None:
        self.progress = progress
        self.total = total
        self.done: list[tuple[str, str, float]] = []

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the ``with`` block as stage ``name`` and report its start and duration (s).

        A stage that raises is recorded as ``failed`` and the exception propagates.
        """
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
        release_freed_memory()
        if self.progress:
            self.progress(f"[{i}/{self.total}] {name}: done in {dt:.1f} s")

    def skip(self, name: str, why: str) -> None:
        """Record stage ``name`` as skipped, saying ``why``."""
        self.done.append((name, f"skipped: {why}", 0.0))


def stderr_progress(msg: str) -> None:
    """Progress callback that prints to stderr."""
    print(msg, file=sys.stderr, flush=True)


def validation_warnings(analysis: AnalysisResult, metadata: RunMetadata) -> list[str]:
    """What makes a steady-state comparison doubtful for this recording."""
    out = []
    track = np.asarray(analysis.speed_track_rpm, dtype=float)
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
