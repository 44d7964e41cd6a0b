"""The batch driver shared by ``batch analyze`` and ``batch sweep``.

A batch is a list of :class:`Job` (an item name, its content key and the small arguments of a
module-level task function). :func:`run_batch` drops the jobs whose key is already in the
dataset, runs the rest through an executor (:mod:`gearbench.batch.executors`), writes each
finished run into the dataset as it arrives, and records a failing job instead of stopping.
"""

from __future__ import annotations

import itertools
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa

from gearbench.batch.dataset import check_manifest, done_keys, write_run, write_run_file
from gearbench.batch.executors import ExecutorSpec, Pool, open_pool, run_unordered


@dataclass(frozen=True, slots=True)
class Job:
    """One unit of batch work.

    Attributes
    ----------
    item : str
        What the user knows it by (the recording path, ``grid.toml#17``).
    key : str or None
        Content key; a job whose key is in the dataset is skipped. None: the task computes
        it (on the worker, :attr:`RunRows.key`), and a run whose key turns out to be done
        already in this batch is counted as skipped when its result comes.
    args : tuple
        Arguments of the task function (paths and small parameter values only).
    """

    item: str
    key: str | None
    args: tuple[Any, ...]


@dataclass(frozen=True, slots=True)
class RunRows:
    """What a task returns: one run's dataset rows and the partition they go to.

    ``rows`` is the frame; or, when the task encoded the run's file itself
    (:func:`~gearbench.batch.dataset.encode_run`, a tenth of the bytes to send and no
    encoding on the client), ``rows`` is None and ``parquet`` holds the file's bytes and
    ``n_rows`` its row count.
    """

    source: str
    fault: str
    rows: pd.DataFrame | None
    warnings: tuple[str, ...] = ()
    parquet: bytes | None = None
    n_rows: int = 0
    key: str | None = None  # the content key the task computed (a job without one)

    @property
    def row_count(self) -> int:
        """Rows of the run."""
        return len(self.rows) if self.rows is not None else self.n_rows


@dataclass(frozen=True, slots=True)
class Failure:
    """A job that did not produce rows: the item and ``"ErrorType: one-line message"``."""

    item: str
    error: str


@dataclass(frozen=True, slots=True)
class BatchSummary:
    """The outcome of a batch (the JSON of ``gearbench batch ... --json``).

    Attributes
    ----------
    kind : str
        ``analyze`` or ``sweep``.
    dataset : str
        Output dataset directory.
    executor : str
        Where the work ran (``local``, ``dask LocalCluster (2 workers)``, ...).
    n_workers : int
        Worker processes used (0 when nothing needed running).
    total : int
        Items given (after removing exact repeats of the same item).
    done, skipped : tuple of str
        Items analysed now; items already in the dataset (or duplicates of another item's
        content) and therefore not run.
    failed : tuple of Failure
        Items that raised; they are not in the dataset and are retried by the next run.
    rows_written : int
        Dataset rows written by this batch.
    elapsed_s : float
        Wall time of the batch (s), hashing and cluster start-up included.
    warnings : tuple of str
        ``"<item>: <warning>"`` for every warning a task reported.
    """

    kind: str
    dataset: str
    executor: str
    n_workers: int
    total: int
    done: tuple[str, ...]
    skipped: tuple[str, ...]
    failed: tuple[Failure, ...]
    rows_written: int
    elapsed_s: float
    warnings: tuple[str, ...] = field(default=())

    @property
    def throughput_per_s(self) -> float:
        """Items run per second of wall time (done + failed) / elapsed."""
        n = len(self.done) + len(self.failed)
        return n / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The summary as JSON-ready fields (times in s, rates in tasks/s)."""
        return {
            "kind": self.kind,
            "dataset": self.dataset,
            "executor": self.executor,
            "n_workers": self.n_workers,
            "total": self.total,
            "n_done": len(self.done),
            "n_skipped": len(self.skipped),
            "n_failed": len(self.failed),
            "done": list(self.done),
            "skipped": list(self.skipped),
            "failed": [{"item": f.item, "error": f.error} for f in self.failed],
            "rows_written": self.rows_written,
            "elapsed_s": self.elapsed_s,
            "throughput_per_s": self.throughput_per_s,
            "warnings": list(self.warnings),
        }

    def text(self) -> str:
        """A short human summary."""
        lines = [
            f"{self.kind}: {len(self.done)} done, {len(self.skipped)} skipped, "
            f"{len(self.failed)} failed of {self.total} in {self.elapsed_s:.1f} s "
            f"on {self.executor} -> {self.dataset} ({self.rows_written} rows written)"
        ]
        lines += [f"  failed {f.item}: {f.error}" for f in self.failed]
        if self.warnings:
            lines.append(f"  {len(self.warnings)} warning(s) from the runs (--json lists them)")
        return "\n".join(lines)


@dataclass(frozen=True, slots=True)
class TaskFailed:
    """An item of a chunk whose task raised: ``"ErrorType: one-line message"``."""

    error: str


def run_chunk(
    task: Callable[..., RunRows], arg_lists: Sequence[tuple[Any, ...]]
) -> list[RunRows | TaskFailed]:
    """Run ``task(*args)`` for each of ``arg_lists`` (one executor task for several items).

    An item that raises becomes a :class:`TaskFailed` and the rest go on, so a bad recording
    fails alone; only a chunk that dies as a whole (its worker crashed) is retried item by
    item by :func:`run_batch`.
    """
    out: list[RunRows | TaskFailed] = []
    for args in arg_lists:
        try:
            out.append(task(*args))
        except Exception as exc:
            out.append(TaskFailed(describe_error(exc)))
    return out


MAX_CHUNK = 8
"""Most items one executor task runs (:func:`chunk_size`)."""
CHUNKS_PER_THREAD = 2
"""Chunks each worker thread gets at least; the guided chunks (:func:`_chunks`) shrink by it.

With 4 (until session 7 of issue 18) a two-worker batch of 40 one-minute recordings ran 18
tasks; with 2 it runs 11 and takes 6 % less CPU per recording, 7 % more recordings/s (the
medians of 12 interleaved rounds on one cluster); with 1 (8 tasks) its last chunks are too
large to balance and it runs 7 % slower than with 2.
"""


def chunk_size(n_items: int, pool: Pool) -> int:
    """Items per executor task: 1 in-process, else up to :data:`MAX_CHUNK` on Dask.

    Each Dask task costs ~13 ms of scheduler, client and worker CPU (a one-minute
    recording's analysis ~110 ms), so a batch of many recordings sends a few per task: at
    least :data:`CHUNKS_PER_THREAD` chunks per worker thread (tail balance, progress),
    at most :data:`MAX_CHUNK` items each.
    """
    if pool.scheduler_address is None:
        return 1
    return max(1, min(MAX_CHUNK, n_items // (CHUNKS_PER_THREAD * _worker_threads(pool))))


def _worker_threads(pool: Pool) -> int:
    """The pool's worker threads: its window holds two tasks per thread (``open_pool``)."""
    return max(1, pool.window // 2)


def _chunks(
    jobs: Iterator[Job], size: int, *, left: int | None = None, threads: int = 1
) -> Iterator[tuple[Job, ...]]:
    """``jobs`` in consecutive tuples of at most ``size``, read lazily.

    With several worker threads and ``left`` (the items to come) known, the chunks shrink as
    the work runs out (guided self-scheduling: ``ceil(left / (CHUNKS_PER_THREAD threads))``,
    the last ones single items), so the workers finish together: with fixed chunks of 5 a
    two-worker batch of 40 one-minute recordings left one worker idle for up to half a second
    of its ~2.3 s, while the other ran its last chunk. Guided, the same batch runs chunks of
    8, 8, 6, 5, 4, 3, 2 and four single items. One worker takes fixed chunks.
    """
    while True:
        n = size
        if left is not None and threads > 1:
            n = max(1, min(size, -(-left // (CHUNKS_PER_THREAD * threads))))
        chunk = tuple(itertools.islice(jobs, n))
        if not chunk:
            return
        if left is not None:
            left -= len(chunk)
        yield chunk


def describe_error(exc: BaseException) -> str:
    """``"ErrorType: message"`` on one line."""
    msg = " ".join(str(exc).split()) or "(no message)"
    return f"{type(exc).__name__}: {msg}"


def run_batch(
    kind: str,
    jobs: Iterable[Job | Failure],
    task: Callable[..., RunRows],
    dataset: str | Path,
    *,
    executor: ExecutorSpec | None = None,
    extra_schema: pa.Schema | None = None,
    pre_failed: Sequence[Failure] = (),
    progress: bool = False,
    started: float | None = None,
    manifest: Mapping[str, Any] | None = None,
    expected: int | None = None,
) -> BatchSummary:
    """Run ``task(*job.args)`` for every job not yet in ``dataset``; write rows as they come.

    Parameters
    ----------
    kind : str
        ``analyze`` or ``sweep`` (for the summary).
    jobs : iterable of Job or Failure
        The work; jobs with a key already in the dataset, or repeating an earlier job's key,
        are skipped. It is consumed as the executor takes work, so a lazy source (recordings
        hashed while the first ones are analysed) keeps the workers busy from the start; a
        Failure in it is an item that could not become a job (reported as failed).
    task : callable
        A module-level function (Dask workers import it by name) returning :class:`RunRows`.
    dataset : path
        Output directory (its manifest must already be checked by the caller).
    executor : ExecutorSpec, optional
        Where to run (default: in this process).
    extra_schema : pyarrow.Schema, optional
        Columns the rows carry beyond the fixed ones (sweep parameters, validation).
    pre_failed : sequence of Failure
        Items that failed before they became jobs (e.g. unreadable files); reported as failed.
    progress : bool
        Show a tqdm progress bar on stderr.
    started : float, optional
        ``time.perf_counter()`` at the start of the batch (default: now).
    manifest : mapping, optional
        The dataset's options (:func:`~gearbench.batch.dataset.check_manifest`): its
        ``_batch.json`` is written just before the first run is, so a batch that writes no
        run (unreachable scheduler, every item failing) leaves no dataset behind.
    expected : int, optional
        How many items a lazy ``jobs`` holds, for the chunk size and the progress bar while
        it is still being read (a sequence is counted exactly before anything runs).
    """
    t0 = time.perf_counter() if started is None else started
    have = done_keys(dataset)
    skipped: list[str] = []
    seen: set[str] = set()
    done: list[str] = []
    failed: list[Failure] = list(pre_failed)
    warnings: list[str] = []
    rows = 0
    total = len(pre_failed)
    description, n_workers = "none (nothing to run)", 0
    on_skip: Callable[[], None] = lambda: None  # noqa: E731 - the bar's, once it is open
    # (items skipped or failing before it opens are not in its total)

    def intake() -> Iterator[Job]:
        """The jobs to run, in order: failures and jobs already done are taken out here."""
        nonlocal total
        for job in jobs:
            total += 1
            if isinstance(job, Failure):
                failed.append(job)
                on_skip()
            elif job.key is not None and (job.key in have or job.key in seen):
                skipped.append(job.item)
                on_skip()
            else:
                if job.key is not None:
                    seen.add(job.key)
                yield job

    todo: Iterator[Job] = intake()
    if isinstance(jobs, Sequence):  # all known: count exactly what will run, as before
        runnable = list(todo)
        todo, first, left = iter(runnable[1:]), (runnable[0] if runnable else None), len(runnable)
    else:
        first = next(todo, None)  # the pool (a cluster's start-up) only when there is work
        # items still to come, the first job included (what the bar and the chunk size count)
        left = max((expected or 0) - (total - len(pre_failed)) + 1, 1)

    def record(job: Job, out: RunRows | TaskFailed) -> None:
        nonlocal rows
        if isinstance(out, TaskFailed):
            failed.append(Failure(job.item, out.error))
            return
        key = job.key if job.key is not None else out.key
        if key is None:
            failed.append(Failure(job.item, "RuntimeError: the task returned no content key"))
            return
        if job.key is None:  # keyed by its task: a content seen before is a skip, found now
            if key in have or key in seen:
                skipped.append(job.item)
                return
            seen.add(key)
        if manifest is not None and not done:
            check_manifest(dataset, kind, manifest)
        if out.parquet is not None:
            write_run_file(dataset, out.parquet, key=key, source=out.source, fault=out.fault)
        elif out.rows is not None:
            write_run(
                dataset, out.rows, key=key, source=out.source, fault=out.fault,
                extra=extra_schema,
            )  # fmt: skip
        rows += out.row_count
        done.append(job.item)
        warnings.extend(f"{job.item}: {w}" for w in out.warnings)

    if first is not None:
        from tqdm import tqdm

        with (
            open_pool(executor) as pool,
            tqdm(
                total=left,
                desc=kind,
                unit="run",
                file=sys.stderr,
                disable=not progress,
                dynamic_ncols=True,
            ) as bar,
        ):
            description, n_workers = pool.description, pool.n_workers
            on_skip = lambda: bar.update(1)  # noqa: E731
            size = chunk_size(left, pool)
            chunks = _chunks(
                itertools.chain([first], todo), size, left=left, threads=_worker_threads(pool)
            )
            retry: list[Job] = []
            for chunk, fut in run_unordered(
                pool, run_chunk, chunks, lambda c: (task, [j.args for j in c])
            ):
                try:
                    outs: list[RunRows | TaskFailed] = fut.result()
                except Exception as exc:
                    if len(chunk) > 1:  # the chunk as a whole (its worker died): one by one
                        retry.extend(chunk)
                        continue
                    outs = [TaskFailed(describe_error(exc))]
                for job, out in zip(chunk, outs, strict=True):
                    record(job, out)
                bar.set_postfix(done=len(done), failed=len(failed), refresh=False)
                bar.update(len(chunk))
            for single, fut in run_unordered(
                pool, run_chunk, [(j,) for j in retry], lambda c: (task, [c[0].args])
            ):
                try:
                    out = fut.result()[0]
                except Exception as exc:
                    out = TaskFailed(describe_error(exc))
                record(single[0], out)
                bar.set_postfix(done=len(done), failed=len(failed), refresh=False)
                bar.update(1)
    return BatchSummary(
        kind=kind,
        dataset=str(dataset),
        executor=description,
        n_workers=n_workers,
        total=total,
        done=tuple(done),
        skipped=tuple(skipped),
        failed=tuple(failed),
        rows_written=rows,
        elapsed_s=time.perf_counter() - t0,
        warnings=tuple(warnings),
    )
