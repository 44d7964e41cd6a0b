"""Batch analysis: where the time per recording goes, throughput per worker, scaling, fleet cost.

``python benchmarks/bench_batch.py [--quick] [--n N]``

Recordings: ``N`` (default 40, ``--quick``: 16) one-minute synthetic NI-9234 runs (4 channels,
8192 Hz, faults and operating points varied, one hour apart) and one ten-minute run, generated
once into a cache folder under /tmp (``GEARBENCH_BENCH_CACHE`` overrides it).

Printed, each with its target and ratio (the warm-cluster rounds of item 2 run first, before
the other phases load both cores: this machine slows by ~1.4x under a minute of such load):

1. the CPU per one-minute recording of each stage of a batch (median over 8, one BLAS thread
   as on a Dask worker): content hash, reading the run id, the analysis itself
   (``gearbench.analysis.analyze_recording``, the baseline: what ``gearbench analyze`` costs),
   making the dataset rows, writing the Parquet file;
2. ``analyze_batch`` wall-time throughput, each into a fresh dataset: in-process (first 24),
   a Dask ``LocalCluster`` (TLS, 127.0.0.1) with 1 worker and with 2 workers, all ``N``;
   targets (issue 18): >= 8 recordings/s per worker, 2 workers >= 1.7x one worker; the
   datasets are byte-identical across executors; printed: the in-process batch over the bare
   analysis loop (its expected value is the analysis' share of the stages' CPU, ~0.8: the
   batch's own hashing, run id and rows);
   and the targets themselves on *warm* clusters (a ``LocalCluster`` of 1 and one of 2 workers
   started once, warmed with a small batch, then ``analyze_batch`` over all ``N`` timed on each
   in turn, ten rounds, the order alternating (1, 2 | 2, 1 | ...), medians; the scaling is the
   median of each round's 2-worker rate over its 1-worker rate; CPU of every process by
   psutil): the per-worker
   throughput
   once a cluster is up, since a cluster's start-up (processes, imports) is a cost per batch,
   not per recording;
3. the speed of each core: the analysis of one recording pinned to each core in turn
   (``os.sched_setaffinity``, a child process, median of 5), before and after the warm rounds.
   The two vCPUs of this machine do not run at the same speed: for minutes at a time one
   analyses in ~90 ms and the other in ~130 ms (the host's other load; no steal time is
   accounted), and two workers are only as fast per worker as the two cores together;
4. the fleet cost on paper: analysis CPU = a + b * minutes (from the 1- and 10-minute runs),
   hashing at the measured MB/s, for 10,000 hour-long recordings on N workers.

The machine has 2 cores shared with other sessions: the load average is printed before and
after each batch; wall-time figures under load are pessimistic, CPU figures are not.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report

DURATION_S = 60.0
LONG_S = 600.0
N_FULL, N_QUICK = 40, 16
N_IN_PROCESS = 24
N_STAGES = 8
CACHE = Path(os.environ.get("GEARBENCH_BENCH_CACHE", "/tmp/gearbench-bench-batch"))
T0_NS = 1_796_000_000 * 10**9  # 2026-11-30 00:53 UTC: fixed, so the cache is reproducible
TARGET_PER_WORKER = 8.0  # one-minute recordings per second per worker (issue 18)
TARGET_SCALING = 1.7  # 2 workers over 1
FLEET_N, FLEET_MIN = 10_000, 60.0  # 10,000 hour-long recordings
WARM_ROUNDS = 10  # warm-cluster rounds, 1 and 2 workers taking turns; the targets use medians
REST_S = 30.0  # idle before the timed phases when the recordings were just generated


def _config(i: int, duration_s: float = DURATION_S) -> object:
    from acquisition.synthetic import FAULTS, SyntheticConfig
    from models.geometry import OperatingPoint

    return SyntheticConfig(
        duration_s=duration_s,
        operating_point=OperatingPoint(speed_rpm=700.0 + 10.0 * (i % 21), load_torque_nm=165.0),
        fault=FAULTS[i % len(FAULTS)],
        seed=i,
        start_time_ns=T0_NS + i * 3600 * 10**9,
    )


def _make(i: int, path: str, duration_s: float = DURATION_S) -> str:
    from acquisition.recording import record
    from acquisition.synthetic import SyntheticNI9234

    tmp = Path(path).with_suffix(".tmp")
    src = SyntheticNI9234(_config(i, duration_s), block_size=4096)  # type: ignore[arg-type]
    record(src, tmp, overwrite=True)
    os.replace(tmp, path)
    return path


def recordings(n: int) -> tuple[list[Path], Path, bool]:
    """The first ``n`` cached one-minute recordings and the ten-minute one (made if missing),
    and whether any had to be made."""
    folder = CACHE / f"v1-{int(DURATION_S)}s"
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"run_{i:03d}.mcap" for i in range(n)]
    long = CACHE / f"long-{int(LONG_S)}s.mcap"
    missing = [(i, p) for i, p in enumerate(paths) if not p.exists()]
    made = bool(missing) or not long.exists()
    if made:
        t0 = time.perf_counter()
        print(f"generating {len(missing)} one-minute recordings into {folder} ...", flush=True)
        with cf.ProcessPoolExecutor(2) as ex:
            jobs = [ex.submit(_make, i, str(p)) for i, p in missing]
            if not long.exists():
                jobs.append(ex.submit(_make, 999, str(long), LONG_S))
            for j in jobs:
                j.result()
        print(f"  done in {time.perf_counter() - t0:.0f} s", flush=True)
    return paths, long, made


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*.parquet"))}


def _cpu(fn: object, *args: object) -> tuple[float, object]:
    t = time.process_time()
    out = fn(*args)  # type: ignore[operator]
    return time.process_time() - t, out


def _welch_baseline(path: Path) -> object:
    """The plainest analysis of a recording: replay it and one ``scipy.signal.welch`` per
    channel (4 s flat-top segments, half overlap, as the analysis' spectra): the baseline."""
    import numpy as np
    import scipy.signal

    from acquisition.replay import ReplaySource

    with ReplaySource(path) as src:
        fs = src.stream.fs_hz
        x = np.concatenate([b.data for b in src.blocks()], axis=1)
    return scipy.signal.welch(x, fs, window="flattop", nperseg=round(4 * fs), axis=-1)


def stages(paths: list[Path], long: Path) -> dict[str, float]:
    """Median CPU seconds per recording of each batch stage, and the cost-model inputs."""
    from threadpoolctl import threadpool_limits

    from gearbench.analysis import analyze_recording
    from gearbench.batch.analyze import AnalyzeOptions, analyze_task, recorded_run_id
    from gearbench.batch.dataset import write_run_file
    from gearbench.batch.hashing import content_hash

    opts = AnalyzeOptions()
    t: dict[str, list[float]] = {
        k: [] for k in ("hash", "run_id", "analysis", "task", "write", "welch")
    }
    work = Path(tempfile.mkdtemp(prefix="bench-stages-"))
    try:
        with threadpool_limits(1):
            analyze_task(str(paths[0]), content_hash(paths[0]), opts)  # warm-up (imports)
            for p in paths[:N_STAGES]:
                dt, key = _cpu(content_hash, p)
                t["hash"].append(dt)
                t["welch"].append(_cpu(_welch_baseline, p)[0])
                t["run_id"].append(_cpu(recorded_run_id, p)[0])
                t["analysis"].append(_cpu(analyze_recording, p)[0])
                dt, rr = _cpu(analyze_task, str(p), key, opts)
                t["task"].append(dt)
                t["write"].append(
                    _cpu(
                        lambda r=rr, k=key: write_run_file(
                            work, r.parquet, key=k, source=r.source, fault=r.fault
                        )
                    )[0]
                )
            long_cpu = _cpu(analyze_recording, long)[0]
            long_hash_s = _cpu(content_hash, long)[0]
    finally:
        shutil.rmtree(work, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in t.items()}
    med["rows"] = max(0.0, med["task"] - med["analysis"])  # task = analysis + run id + rows
    med["long_analysis"] = long_cpu
    med["long_hash_mb_s"] = long.stat().st_size / 2**20 / long_hash_s
    med["long_mb"] = long.stat().st_size / 2**20
    return med


def _cpu_tree() -> float:
    """CPU seconds of this process and of its finished children (cluster workers included:
    each nanny waits for its worker, and the cluster's nannies are waited for on close)."""
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _tree_cpu(proc: Any) -> float:
    """CPU seconds (user + system) of ``proc`` and of its live descendants (psutil)."""
    import psutil

    total = 0.0
    for p in [proc, *proc.children(recursive=True)]:
        try:
            t = p.cpu_times()
        except psutil.NoSuchProcess:  # pragma: no cover - a process that just ended
            continue
        total += t.user + t.system
    return total


def steady_state(
    paths: list[Path], workers: tuple[int, ...] = (1, 2), rounds: int = WARM_ROUNDS
) -> dict[int, list[tuple[float, float, float]]]:
    """Throughput of warm clusters: per worker count, ``rounds`` of ``(recordings/s wall, CPU s
    per recording, load)``.

    One ``LocalCluster`` per worker count (plain TCP on 127.0.0.1, the batch's worker
    settings) is started once and warmed with a small batch (every worker imports the analysis
    and fills its caches: once per worker, not per recording); then ``analyze_batch`` over
    ``paths`` into a fresh dataset is timed, the clusters taking turns ``rounds`` times, so
    that a minute in which the shared machine is slow falls on both. CPU: every process of
    the clusters and the client (psutil), so client hashing and Parquet writing are included
    (and the idle cluster's few heartbeats).
    """
    import contextlib
    import logging

    import dask
    import psutil
    from distributed import LocalCluster

    from gearbench.batch import ExecutorSpec, analyze_batch
    from gearbench.batch.executors import local_cluster_config

    env = local_cluster_config()
    work = Path(tempfile.mkdtemp(prefix="bench-steady-"))
    me = psutil.Process()
    out: dict[int, list[tuple[float, float, float]]] = {w: [] for w in workers}
    try:
        with contextlib.ExitStack() as stack:
            specs: dict[int, ExecutorSpec] = {}
            for w in workers:
                with dask.config.set(env), warnings.catch_warnings():
                    # the second scheduler's HTTP server moves off the port the first holds
                    warnings.filterwarnings("ignore", message="Port .* is already in use")
                    cluster = LocalCluster(
                        n_workers=w,
                        threads_per_worker=1,
                        processes=True,
                        host="127.0.0.1",
                        dashboard_address=None,
                        silence_logs=logging.CRITICAL,
                    )
                stack.enter_context(cluster)
                specs[w] = ExecutorSpec(kind="dask", scheduler=cluster.scheduler_address)
                analyze_batch(paths[: 3 * w], work / f"warm{w}", executor=specs[w])
            for r in range(rounds):
                # the order alternates (1, 2 | 2, 1 | ...): a drift of the machine's speed
                # within the rounds favours neither cluster
                for w in workers if r % 2 == 0 else workers[::-1]:
                    c0, t0 = _tree_cpu(me), time.perf_counter()
                    s = analyze_batch(paths, work / f"run{w}-{r}", executor=specs[w])
                    wall, cpu = time.perf_counter() - t0, _tree_cpu(me) - c0
                    if s.failed or len(s.done) != len(paths):
                        raise RuntimeError(f"steady-state batch failed: {s.to_dict()['failed']}")
                    out[w].append((len(paths) / wall, cpu / len(paths), os.getloadavg()[0]))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


_CORE_PROBE = """
import os, statistics, sys, time
from threadpoolctl import threadpool_limits
from gearbench.analysis import analyze_recording
os.sched_setaffinity(0, {int(sys.argv[1])})
with threadpool_limits(1):
    analyze_recording(sys.argv[2])
    ts = []
    for _ in range(5):
        t = time.process_time()
        analyze_recording(sys.argv[2])
        ts.append(time.process_time() - t)
print(statistics.median(ts))
"""


def core_speeds(path: Path) -> dict[int, float]:
    """CPU seconds of one analysis on each core, pinned (median of 5); empty off Linux."""
    import subprocess

    if not hasattr(os, "sched_getaffinity"):
        return {}
    out: dict[int, float] = {}
    for core in sorted(os.sched_getaffinity(0)):
        r = subprocess.run(
            [sys.executable, "-c", _CORE_PROBE, str(core), str(path)],
            capture_output=True,
            text=True,
            check=False,
        )
        if r.returncode == 0:
            out[core] = float(r.stdout.split()[-1])
    return out


def _print_cores(when: str, speeds: dict[int, float]) -> None:
    if not speeds:
        return
    cells = ", ".join(f"core {c} {t * 1e3:.0f} ms" for c, t in speeds.items())
    ratio = max(speeds.values()) / min(speeds.values())
    print(f"one analysis pinned to each core, {when}: {cells} (slowest/fastest {ratio:.2f})")


def main(quick: bool, n: int | None = None) -> int:
    from gearbench.batch import ExecutorSpec, analyze_batch

    n = n or (N_QUICK if quick else N_FULL)
    from gearbench.batch.executors import tls_available

    paths, long, generated = recordings(n)
    size_mb = sum(p.stat().st_size for p in paths) / 2**20
    print(
        f"{n} recordings of {DURATION_S:g} s ({size_mb:.0f} MiB) + one of {LONG_S:g} s; load "
        f"average {', '.join(f'{x:.1f}' for x in os.getloadavg())}; {os.cpu_count()} cores; "
        f"LocalCluster TLS {'on' if tls_available() else 'off (no cryptography)'}"
    )
    if generated:  # minutes of both cores at full load: let the machine's clock recover
        print(f"resting {REST_S:g} s after generating the recordings", flush=True)
        time.sleep(REST_S)
    # warm clusters first: the per-worker throughput once the workers are up (the targets);
    # the medians of WARM_ROUNDS rounds in which the 1- and the 2-worker cluster take turns.
    # First, because this 2-core machine runs ~1.4x slower after a minute of load on both
    # cores (it recovers within ~20 s; docs/batch.md): the phases below would otherwise slow
    # the one measured after them. The same slowing within the warm rounds is measured.
    _print_cores("before the warm rounds", core_speeds(paths[0]))
    rounds = steady_state(paths)
    _print_cores("after them", core_speeds(paths[0]))
    warm: dict[int, tuple[float, float, float]] = {}
    for w, runs_w in rounds.items():
        for r, (rate, cpu_rec, load) in enumerate(runs_w):
            print(
                f"warm cluster, {w} worker(s), round {r + 1}: {n} recordings {rate:7.3f} "
                f"recordings/s wall ({rate / w:.3f} per worker); {cpu_rec * 1e3:.1f} ms CPU per "
                f"recording (all processes); load average {load:.1f}",
                flush=True,
            )
        warm[w] = (
            statistics.median(x[0] for x in runs_w),
            statistics.median(x[1] for x in runs_w),
            statistics.median(x[2] for x in runs_w),
        )
        print(
            f"warm cluster, {w} worker(s), median of {len(runs_w)}: {warm[w][0]:7.3f} "
            f"recordings/s wall ({warm[w][0] / w:.3f} per worker); {warm[w][1] * 1e3:.1f} ms "
            f"CPU per recording (all processes: {1 / warm[w][1]:.2f} recordings per CPU-s)",
            flush=True,
        )

    st = stages(paths, long)
    per_rec = st["hash"] + st["run_id"] + st["task"] + st["write"]
    print(f"CPU per one-minute recording (median of {N_STAGES}, 1 BLAS thread):")
    for k, label in (
        ("hash", "content hash (client)"),
        ("run_id", "run id from the metadata (client)"),
        ("analysis", "analysis = gearbench analyze (baseline)"),
        ("rows", "dataset rows + Parquet encoding (worker)"),
        ("write", "Parquet file write (client)"),
    ):
        print(f"  {label:<44s} {st[k] * 1e3:8.1f} ms  {100 * st[k] / per_rec:5.1f} %")
    print(f"  {'total':<44s} {per_rec * 1e3:8.1f} ms")
    print(
        f"  baseline: replay + scipy.signal.welch, 4 channels {st['welch'] * 1e3:8.1f} ms "
        f"(the analysis costs {st['analysis'] / st['welch']:.2f}x that; a batch recording "
        f"{per_rec / st['welch']:.2f}x)"
    )
    report(
        f"CPU per one-minute recording, all stages (x{per_rec / st['welch']:.2f} welch)",
        per_rec * 1e3,
        "ms",
        f"<= {1e3 / TARGET_PER_WORKER:g}",
        per_rec <= 1.0 / TARGET_PER_WORKER,
    )

    n_local = min(n, N_IN_PROCESS)
    runs = [
        ("in-process", ExecutorSpec(), paths[:n_local]),
        ("dask 1 worker", ExecutorSpec(kind="dask", workers=1), paths),
        ("dask 2 workers", ExecutorSpec(kind="dask", workers=2), paths),
    ]
    thr: dict[str, float] = {}
    cpu_thr: dict[str, float] = {}
    datasets: dict[str, dict[str, bytes]] = {}
    work = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    try:
        for name, spec, todo in runs:
            out = work / name.replace(" ", "_")
            load0 = os.getloadavg()[0]
            c0 = _cpu_tree()
            s = analyze_batch(todo, out, executor=spec)
            cpu = _cpu_tree() - c0
            if s.failed or len(s.done) != len(todo):
                print(f"{name}: {len(s.done)} done, failures: {json.dumps(s.to_dict()['failed'])}")
                return 1
            thr[name] = len(todo) / s.elapsed_s
            cpu_thr[name] = len(todo) / cpu
            datasets[name] = _files(out)
            print(
                f"{name:<16s} {len(todo):4d} recordings {s.elapsed_s:8.1f} s wall "
                f"{thr[name]:7.3f} recordings/s; {cpu:7.1f} s CPU (all processes) "
                f"{cpu_thr[name]:6.3f} recordings per CPU-s; load average "
                f"{load0:.1f} -> {os.getloadavg()[0]:.1f}",
                flush=True,
            )
    finally:
        shutil.rmtree(work, ignore_errors=True)

    bare = 1.0 / st["analysis"]  # recordings/s of the analysis alone, one core
    ratio = thr["dask 2 workers"] / thr["dask 1 worker"]
    plumbing = thr["in-process"] / bare
    one, two, local = datasets["dask 1 worker"], datasets["dask 2 workers"], datasets["in-process"]
    same = one == two and len(local) == n_local and all(one.get(k) == v for k, v in local.items())
    ok = True
    ok &= report("analysis alone, 1 core (baseline)", bare, "rec/s", "-", True)
    # the targets, on warm clusters (a cluster's start-up is a cost per batch, printed above)
    w1, w2 = warm[1][0], warm[2][0] / 2
    ok &= report(
        f"warm dask 1 worker (x{w1 / bare:.2f} of baseline)",
        w1,
        "rec/s",
        f">= {TARGET_PER_WORKER:g}",
        w1 >= TARGET_PER_WORKER,
    )
    ok &= report(
        f"warm dask 2 workers, per worker (x{w2 / bare:.2f} of baseline)",
        w2,
        "rec/s",
        f">= {TARGET_PER_WORKER:g}",
        w2 >= TARGET_PER_WORKER,
    )
    # paired in time: each round's 2-worker rate over its 1-worker rate, measured beside it
    # (the machine's speed drifts over the minute; the ratio of the medians is printed too)
    scaling = statistics.median(b[0] / a[0] for a, b in zip(rounds[1], rounds[2], strict=True))
    print(f"scaling, ratio of the medians: {2 * w2 / w1:.3f} x (printed, not the target)")
    ok &= report(
        "warm scaling 2 workers / 1 worker (median of the rounds' ratios)",
        scaling,
        "x",
        f">= {TARGET_SCALING:g}",
        scaling >= TARGET_SCALING,
    )
    for w in (1, 2):
        report(
            f"warm dask {w} worker(s): CPU per recording (all processes)",
            warm[w][1] * 1e3,
            "ms",
            f"(<= {1e3 / TARGET_PER_WORKER:g})",
            warm[w][1] <= 1.0 / TARGET_PER_WORKER,
        )
    # cold clusters (start-up included): printed, not targets
    report(
        f"cold dask 1 worker (x{thr['dask 1 worker'] / bare:.2f} of baseline)",
        thr["dask 1 worker"],
        "rec/s",
        "(start-up incl.)",
        thr["dask 1 worker"] >= TARGET_PER_WORKER,
    )
    report(
        "cold scaling 2 workers / 1 worker",
        ratio,
        "x",
        "(start-up incl.)",
        ratio >= TARGET_SCALING,
    )
    # Printed, not a target: the in-process batch's wall rate over the bare analysis' CPU
    # rate. Its overhead is the batch's own work per recording (content hash, run id, rows:
    # ~17 ms, "CPU per one-minute recording" above), which this check held to 10 % while the
    # analysis cost ~120 ms; the analysis is now ~77 ms and the same work reads ~0.8 here.
    report(
        f"batch in-process / analysis alone ({n_local} rec; overhead "
        f"{1e3 * (per_rec - st['analysis']):.0f} ms)",
        plumbing,
        "x",
        f"(>= {st['analysis'] / per_rec:.2f})",
        plumbing >= st["analysis"] / per_rec,
    )
    ok &= report("datasets byte-identical", float(same), "bool", "1", same)
    # independent of the machine's load: recordings per CPU-second of all processes, i.e.
    # what one worker on an idle core does (cluster start-up and imports included)
    for name in ("in-process", "dask 1 worker", "dask 2 workers"):
        report(
            f"{name}: recordings per CPU-s (x{cpu_thr[name] / bare:.2f} of baseline)",
            cpu_thr[name],
            "rec/CPU-s",
            f"(>= {TARGET_PER_WORKER:g})",
            cpu_thr[name] >= TARGET_PER_WORKER,
        )

    # fleet cost on paper: analysis CPU = a + b * minutes; hashing at the measured rate
    b = (st["long_analysis"] - st["analysis"]) / (LONG_S / 60.0 - DURATION_S / 60.0)
    a = st["analysis"] - b * DURATION_S / 60.0
    hour_mb = st["long_mb"] * FLEET_MIN / (LONG_S / 60.0)
    hour_cpu = a + b * FLEET_MIN + st["rows"] + st["write"]
    hour_hash = hour_mb / st["long_hash_mb_s"]
    print(
        f"cost model: analysis CPU = {a:.3f} s + {b:.4f} s x minutes of signal "
        f"({b * 60:.2f} s per hour); per recording-minute {(a / FLEET_MIN + b) * 1e3:.1f} ms "
        f"for hour-long recordings ({st['analysis'] * 1e3:.0f} ms for one-minute ones)"
    )
    print(
        f"  hour-long recording: {hour_mb:.0f} MiB, {hour_cpu:.2f} s worker CPU, client hash "
        f"{hour_hash:.2f} s ({st['long_hash_mb_s']:.0f} MiB/s)"
    )
    for workers in (2, 8, 32, 128):
        # a fresh dataset: the workers hash (stream_jobs defer_keys); a dataset with runs:
        # the client hashes on 4 threads while the workers analyse
        fresh = FLEET_N * (hour_cpu + hour_hash) / workers
        rerun = max(FLEET_N * hour_cpu / workers, FLEET_N * hour_hash / 4)
        print(
            f"  {FLEET_N} hour-long recordings on {workers:3d} workers: {fresh / 3600:7.2f} h "
            f"into a fresh dataset ({FLEET_N * (hour_cpu + hour_hash) / 3600:.1f} CPU-hours, "
            f"hashing on the workers); {rerun / 3600:.2f} h into one with runs (client "
            f"hashing {FLEET_N * hour_hash / 4 / 3600:.2f} h with 4 threads)"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true")
    p.add_argument("--n", type=int, default=None, help="one-minute recordings (default 40)")
    a = p.parse_args()
    sys.exit(main(a.quick, a.n))
