"""Where batch tasks run: in this process, on a local Dask cluster, or on a Dask scheduler.

All three are driven through the same ``concurrent.futures`` interface: :func:`open_pool`
yields a :class:`Pool` whose ``executor`` is a :class:`concurrent.futures.Executor`
(an in-process one, or the ``ClientExecutor`` of a ``distributed.Client``), and
:func:`run_unordered` submits tasks through it with a bounded number in flight and yields them
as they complete. Tasks are module-level functions of small, picklable arguments (file paths,
parameter dicts), never sample arrays: a Dask worker opens the recording itself.

Security: a Dask scheduler runs the pickled functions it is sent, as the user who started its
workers. The ``LocalCluster`` of ``batch --executor dask`` therefore listens on 127.0.0.1 only
(scheduler, nannies and workers; no dashboard), lives only for the batch, and speaks mutual
TLS with temporary certificates (:func:`local_security`, needs ``cryptography``: the ``tls``
extra) so that another local user cannot submit work to it either. Without ``cryptography``
it falls back to TCP on the loopback interface. An existing scheduler is used as given; for
one on a network, ``docs/batch.md`` shows the TLS set-up.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib.util
import logging
import os
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

from gearbench.errors import UsageError

ExecutorKind = Literal["local", "dask"]
EXECUTORS: tuple[str, ...] = ("local", "dask")
CONNECT_TIMEOUT_S = 10.0  # to reach an existing scheduler
WORKER_WAIT_S = 30.0  # for an existing scheduler to have at least one worker

# Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536; setting that turns off
# glibc's dynamic mmap threshold, so every array above 128 KiB is mmap'ed and unmapped again
# and its pages fault in anew: a one-minute recording's analysis took 1.3x the CPU and 2x the
# wall time of the same analysis in-process. Arrays below 64 MiB from the heap restore it.
WORKER_PRE_SPAWN_ENV: dict[str, int] = {
    "MALLOC_MMAP_THRESHOLD_": 64 * 2**20,
    # one core per worker: the analysis integrates inline (its default), never on two helper
    # threads that would overlap the other workers (processing.analysis.stream)
    "GEARBENCH_INTEGRATION_THREADS": 0,
}

# A worker samples its task thread's stack every 10 ms for the dashboard's profile, which a
# batch's LocalCluster never shows (no dashboard): ~5-15 % of a busy worker's CPU (measured
# on a 1 s task, issue 18). The nanny hands this configuration to the worker it starts.
WORKER_CONFIG: dict[str, object] = {
    "distributed.worker.profile.enabled": False,
    # Every server (the scheduler and the nannies in the client's process, each worker) wakes
    # its event loop every 20 ms only to time it (a warning past distributed.admin.tick.limit,
    # 3 s): 2-3 ms of the client's CPU per one-minute recording in a warm 1-worker batch,
    # about a third of its event loop's. Once a second still catches a 3 s stall.
    "distributed.admin.tick.interval": "1s",
    # Each server samples its own memory (psutil) every 100 ms for spilling, pausing and the
    # nanny's kill at 95 % of the limit, and its system monitor (CPU, memory, network, disk)
    # every 500 ms for the dashboard and the heartbeats. A batch task holds one recording's
    # analysis (~0.1 GB) and spills nothing, so once a second and every 2 s serve: an idle
    # 2-worker cluster took 30 ms/s of the client's CPU (scheduler and nannies) and 12 ms/s
    # of each worker's, and takes 11 and 4 (issue 18; idle CPU over 10 s, psutil).
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
}


def local_cluster_config() -> dict[str, object]:
    """The Dask configuration a batch's ``LocalCluster`` is made with (see above)."""
    env = {f"distributed.nanny.pre-spawn-environ.{k}": v for k, v in WORKER_PRE_SPAWN_ENV.items()}
    return {**env, **WORKER_CONFIG}


LOOPBACK = "127.0.0.1"
"""The only interface the ``LocalCluster`` of a batch listens on."""

J = TypeVar("J")


def tls_available() -> bool:
    """True when ``distributed.security.Security.temporary()`` can work (``cryptography``)."""
    return importlib.util.find_spec("cryptography") is not None


def local_security() -> tuple[Any, str]:
    """Security and protocol for a ``LocalCluster``: temporary mutual TLS when possible.

    Returns
    -------
    security : distributed.security.Security or None
        ``Security.temporary()`` (a self-signed CA and certificates held in memory, required
        on every connection), or ``None`` when ``cryptography`` is not installed.
    protocol : str
        ``"tls://"`` with the certificates, else ``"tcp://"``.
    """
    if not tls_available():
        return None, "tcp://"
    from distributed.security import Security

    return Security.temporary(), "tls://"


def is_loopback_address(address: str) -> bool:
    """True when a Dask address (``tcp://host:port``) names this machine's loopback interface.

    Parameters
    ----------
    address : str
        A scheduler address.

    Returns
    -------
    bool
        ``127.x.x.x``, ``::1`` or ``localhost``.
    """
    import ipaddress
    from urllib.parse import urlsplit

    host = urlsplit(address).hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class InProcessExecutor(cf.Executor):
    """A ``concurrent.futures`` executor that runs each task in the caller, at submit time.

    The returned future is already done; a task's exception is stored in it (as a pool would)
    and re-raised by ``result()``. ``KeyboardInterrupt`` is not caught.

    Each task runs with BLAS/OpenMP limited to ``blas_threads`` threads (threadpoolctl), the
    setting Dask's nanny gives its workers (``OMP_NUM_THREADS=1`` ...): a multi-threaded BLAS
    sums in another order, so without it in-process results would differ from the cluster's
    in the last bits (seen: 3e-11 relative in the TSA indicators).
    """

    def __init__(self, blas_threads: int | None = 1) -> None:
        self._blas_threads = blas_threads

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        """Run ``fn(*args, **kwargs)`` now and return its (already done) future."""
        fut: cf.Future[Any] = cf.Future()
        fut.set_running_or_notify_cancel()
        try:
            with _blas_threads(self._blas_threads):
                result = fn(*args, **kwargs)
        except Exception as exc:
            fut.set_exception(exc)
        else:
            fut.set_result(result)
        return fut


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _blas_threads(n: int | None) -> Iterator[None]:
    """Limit loaded BLAS/OpenMP pools to ``n`` threads, and libraries loaded meanwhile too.

    threadpoolctl changes the libraries already loaded; one that a task loads for the first
    time (scipy's own OpenBLAS on the first ``import scipy.linalg``) reads the environment
    variables instead, so they are set for the duration as well.
    """
    if n is None:
        yield
        return
    from threadpoolctl import threadpool_limits

    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: str(n) for k in _THREAD_VARS})
    try:
        with threadpool_limits(limits=n):
            yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@dataclass(frozen=True, slots=True)
class ExecutorSpec:
    """Which executor to open.

    Parameters
    ----------
    kind : {"local", "dask"}
        ``local``: in this process, one task at a time. ``dask``: a ``distributed`` cluster,
        either a ``LocalCluster`` started here or the scheduler at ``scheduler``.
    workers : int or None
        Worker processes of the ``LocalCluster`` (default: the machine's cores). Only with
        ``kind="dask"`` and no ``scheduler``.
    scheduler : str or None
        Address of a running Dask scheduler (``tcp://host:8786``). Only with ``kind="dask"``.
    threads_per_worker : int
        Threads per ``LocalCluster`` worker (1: the analysis is numpy-bound and not
        thread-parallel, processes scale better).
    """

    kind: ExecutorKind = "local"
    workers: int | None = None
    scheduler: str | None = None
    threads_per_worker: int = 1

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise UsageError(f"executor must be one of {', '.join(EXECUTORS)}, got {self.kind!r}")
        if self.workers is not None and (
            isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1
        ):
            raise UsageError(f"workers must be a positive integer, got {self.workers!r}")
        if self.threads_per_worker < 1:
            raise UsageError(f"threads_per_worker must be >= 1, got {self.threads_per_worker!r}")
        if self.kind == "local" and (self.workers is not None or self.scheduler is not None):
            raise UsageError(
                "workers and scheduler need executor 'dask' (the local executor runs in this "
                f"process), got workers={self.workers!r}, scheduler={self.scheduler!r}"
            )
        if self.scheduler is not None:
            if not self.scheduler or "://" not in self.scheduler:
                raise UsageError(
                    f"scheduler must be an address like tcp://host:8786, got {self.scheduler!r}"
                )
            if self.workers is not None:
                raise UsageError(
                    "workers cannot be set for an existing scheduler (its workers are started "
                    f"there), got workers={self.workers!r} with scheduler {self.scheduler!r}"
                )


@dataclass(frozen=True, slots=True)
class Pool:
    """An open executor.

    Attributes
    ----------
    executor : concurrent.futures.Executor
        Submit tasks here.
    description : str
        ``local``, ``dask LocalCluster (2 workers)`` or ``dask tcp://host:8786 (n workers)``.
    n_workers : int
        Worker processes (1 for local).
    window : int
        How many tasks :func:`run_unordered` keeps in flight.
    scheduler_address : str or None
        The Dask scheduler's address (``tls://127.0.0.1:PORT`` for a LocalCluster with TLS);
        ``None`` for local.
    """

    executor: cf.Executor
    description: str
    n_workers: int
    window: int
    scheduler_address: str | None = None


@contextmanager
def open_pool(spec: ExecutorSpec | None = None) -> Iterator[Pool]:
    """Open the executor ``spec`` describes; closes the cluster or connection on exit."""
    spec = spec or ExecutorSpec()
    if spec.kind == "local":
        with InProcessExecutor() as ex:
            yield Pool(ex, "local", 1, 1)
        return

    import dask
    from distributed import Client, LocalCluster

    if spec.scheduler is None:
        n = spec.workers or os.cpu_count() or 1
        # The nanny reads this when it is made and sets it before each worker process starts
        # (also on a restart): see WORKER_PRE_SPAWN_ENV.
        security, protocol = local_security()
        with dask.config.set(local_cluster_config()):
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=spec.threads_per_worker,
                processes=True,
                host=LOOPBACK,  # scheduler, nannies and workers: loopback only
                protocol=protocol,
                security=security,
                dashboard_address=None,
                silence_logs=logging.CRITICAL,  # shutdown races log heartbeat errors
            )
        with cluster, Client(cluster, security=security) as client:
            yield _pool(client, f"dask LocalCluster ({_workers(n)})")
        return

    try:
        client = Client(spec.scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise UsageError(
            f"cannot reach the Dask scheduler at {spec.scheduler} within {CONNECT_TIMEOUT_S:g} s "
            f"({type(exc).__name__}: {exc})"
        ) from None
    with client:
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except (OSError, TimeoutError):
            raise UsageError(
                f"the Dask scheduler at {spec.scheduler} has no workers "
                f"(waited {WORKER_WAIT_S:g} s); start some with 'dask worker {spec.scheduler}'"
            ) from None
        n = len(client.scheduler_info()["workers"])
        yield _pool(client, f"dask {spec.scheduler} ({_workers(n)})")


def _workers(n: int) -> str:
    return f"{n} worker" if n == 1 else f"{n} workers"


def _pool(client: Any, description: str) -> Pool:
    workers = client.scheduler_info()["workers"]
    threads = sum(int(w.get("nthreads", 1)) for w in workers.values())
    # Keep every worker thread busy with one queued task behind it; bounded so results stream
    # back (and get written) while the batch runs instead of piling up on the workers.
    window = max(2, 2 * threads)
    return Pool(
        client.get_executor(pure=False),
        description,
        len(workers),
        window,
        scheduler_address=str(client.scheduler.address),
    )


def run_unordered(
    pool: Pool, fn: Callable[..., Any], jobs: Iterable[J], args: Callable[[J], tuple[Any, ...]]
) -> Iterator[tuple[J, cf.Future[Any]]]:
    """Run ``fn(*args(job))`` for every job through ``pool``; yield ``(job, future)`` when done.

    At most ``pool.window`` tasks are in flight. The yielded future is finished: call
    ``result()`` to get the value or the task's exception. Completion order is arbitrary;
    jobs that finish together are yielded in submission order.
    """
    it = iter(jobs)
    pending: dict[cf.Future[Any], tuple[int, J]] = {}
    counter = 0

    def fill() -> None:
        nonlocal counter
        while len(pending) < pool.window:
            job = next(it, _END)
            if job is _END:
                return
            pending[pool.executor.submit(fn, *args(job))] = (counter, job)
            counter += 1

    fill()
    while pending:
        done, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
        for fut in sorted(done, key=lambda f: pending[f][0]):
            _, job = pending.pop(fut)
            yield job, fut
        fill()


_END: Any = object()
