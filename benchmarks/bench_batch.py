"""Batch analysis throughput: in-process vs a Dask LocalCluster with 1 and 2 workers.

``python benchmarks/bench_batch.py [--quick]``

Recordings: 200 (``--quick``: 16) one-minute synthetic NI-9234 runs (4 channels, 8192 Hz,
faults and operating points varied, one hour apart), generated once into a cache folder
under /tmp (``GEARBENCH_BENCH_CACHE`` overrides it) and reused by later runs.

Measured, each into a fresh dataset: ``analyze_batch`` on a ``LocalCluster`` with 1 worker
(the baseline) and with 2 workers (the target), all recordings; and the in-process executor on
the first 24 (to show the Dask overhead without doubling the run time). Throughput =
recordings / wall time of the whole batch (hashing and cluster start-up included). Targets:
2 workers scale by >= 1.5x over 1 worker (``--quick``: 1.2x, start-up weighs more; the machine
has 2 cores and is shared, so the load average is printed), a 1-worker cluster keeps >= 80 %
of the in-process throughput, and the datasets are byte-identical across executors.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import parse_quick, report

DURATION_S = 60.0
N_FULL, N_QUICK = 200, 16
N_IN_PROCESS = 24
CACHE = Path(os.environ.get("GEARBENCH_BENCH_CACHE", "/tmp/gearbench-bench-batch"))
T0_NS = 1_796_000_000 * 10**9  # 2026-11-30 00:53 UTC: fixed, so the cache is reproducible


def _config(i: int) -> object:
    from acquisition.synthetic import FAULTS, SyntheticConfig
    from models.geometry import OperatingPoint

    return SyntheticConfig(
        duration_s=DURATION_S,
        operating_point=OperatingPoint(speed_rpm=700.0 + 10.0 * (i % 21), load_torque_nm=165.0),
        fault=FAULTS[i % len(FAULTS)],
        seed=i,
        start_time_ns=T0_NS + i * 3600 * 10**9,
    )


def _make(i: int, path: str) -> str:
    from acquisition.recording import record
    from acquisition.synthetic import SyntheticNI9234

    tmp = Path(path).with_suffix(".tmp")
    record(SyntheticNI9234(_config(i), block_size=4096), tmp, overwrite=True)  # type: ignore[arg-type]
    os.replace(tmp, path)
    return path


def recordings(n: int) -> list[Path]:
    """The first ``n`` cached recordings, generating the missing ones (2 processes)."""
    folder = CACHE / f"v1-{int(DURATION_S)}s"
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"run_{i:03d}.mcap" for i in range(n)]
    missing = [(i, p) for i, p in enumerate(paths) if not p.exists()]
    if missing:
        t0 = time.perf_counter()
        print(f"generating {len(missing)} one-minute recordings into {folder} ...", flush=True)
        with cf.ProcessPoolExecutor(2) as ex:
            list(ex.map(_make, [i for i, _ in missing], [str(p) for _, p in missing]))
        print(f"  done in {time.perf_counter() - t0:.0f} s", flush=True)
    return paths


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*.parquet"))}


def main(quick: bool) -> int:
    from gearbench.batch import ExecutorSpec, analyze_batch

    n = N_QUICK if quick else N_FULL
    paths = recordings(n)
    size_mb = sum(p.stat().st_size for p in paths) / 2**20
    print(
        f"{n} recordings of {DURATION_S:g} s, {size_mb:.0f} MiB; load average "
        f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}; {os.cpu_count()} cores"
    )
    n_local = min(n, N_IN_PROCESS)
    runs = [
        ("in-process", ExecutorSpec(), paths[:n_local]),
        ("dask 1 worker", ExecutorSpec(kind="dask", workers=1), paths),
        ("dask 2 workers", ExecutorSpec(kind="dask", workers=2), paths),
    ]
    thr: dict[str, float] = {}
    datasets: dict[str, dict[str, bytes]] = {}
    work = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    try:
        for name, spec, todo in runs:
            out = work / name.replace(" ", "_")
            s = analyze_batch(todo, out, executor=spec)
            if s.failed or len(s.done) != len(todo):
                print(f"{name}: {len(s.done)} done, failures: {json.dumps(s.to_dict()['failed'])}")
                return 1
            thr[name] = len(todo) / s.elapsed_s
            datasets[name] = _files(out)
            print(
                f"{name:<16s} {len(todo):4d} recordings {s.elapsed_s:8.1f} s "
                f"{thr[name]:7.3f} recordings/s ({s.rows_written} rows); load average now "
                f"{os.getloadavg()[0]:.1f}",
                flush=True,
            )
    finally:
        shutil.rmtree(work, ignore_errors=True)
    ratio = thr["dask 2 workers"] / thr["dask 1 worker"]
    overhead = thr["dask 1 worker"] / thr["in-process"]
    one, two, local = datasets["dask 1 worker"], datasets["dask 2 workers"], datasets["in-process"]
    same = one == two and len(local) == n_local and all(one.get(k) == v for k, v in local.items())
    ok = True
    ok &= report("throughput dask 1 worker (baseline)", thr["dask 1 worker"], "rec/s", "-", True)
    ok &= report("throughput dask 2 workers", thr["dask 2 workers"], "rec/s", "-", True)
    ok &= report(f"throughput in-process ({n_local} rec)", thr["in-process"], "rec/s", "-", True)
    # --quick: the 2-worker cluster's start-up (1-2 s) is a large part of a 16-recording batch
    target = 1.2 if quick else 1.5
    ok &= report("scaling 2 workers / 1 worker", ratio, "x", f">= {target}", ratio >= target)
    ok &= report("dask 1 worker / in-process", overhead, "x", ">= 0.8", overhead >= 0.8)
    ok &= report("datasets byte-identical", float(same), "bool", "1", same)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(parse_quick()))
