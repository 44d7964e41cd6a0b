"""Wall time of the main job ``gearbench run`` (issue 7: <= 60 s on a fresh clone).

A fresh clone has no numba cache, so the first run compiles every kernel (synthetic card,
lumped and contact models). Measured in the same run:

- **cold**: ``gearbench run`` in a fresh process with ``NUMBA_CACHE_DIR`` pointing at an empty
  folder, so every ``@njit(cache=True)`` kernel compiles (what a fresh clone pays); target
  <= 60 s wall, and also reported as process CPU time (the machine is shared);
- **warm** (baseline, no target): the same command again with that cache filled; median of
  the repeats.

The ratio cold / warm is the price of compilation. Each run writes to a temporary folder and
uses the default job (800 rpm, 165 N m, 10 s, both models, report, .rrd).

Run: ``.venv/bin/python benchmarks/bench_run.py [--quick]`` (``--quick``: one warm repeat).
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import parse_quick, report

ROOT = Path(__file__).resolve().parent.parent
GEARBENCH = [sys.executable, "-m", "gearbench"]


def _run_once(out: Path, cache: Path) -> tuple[float, float]:
    """(wall s, child CPU s) of one ``gearbench run`` in a fresh process."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*GEARBENCH, "run", "-o", str(out), "--json"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        print(proc.stderr[-2000:], file=sys.stderr)
        raise SystemExit(f"gearbench run failed with exit code {proc.returncode}")
    for name in ("report.html", "report.json", "views.rrd"):
        if not (out / name).is_file():
            raise SystemExit(f"gearbench run did not write {name}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main(quick: bool) -> int:
    repeats = 1 if quick else 3
    with tempfile.TemporaryDirectory(prefix="bench-run-") as tmp:
        t = Path(tmp)
        cache = t / "numba-cache"
        cache.mkdir()
        cold_wall, cold_cpu = _run_once(t / "cold", cache)
        warm = [_run_once(t / f"warm{i}", cache) for i in range(repeats)]
    warm_wall = statistics.median(w for w, _ in warm)
    warm_cpu = statistics.median(c for _, c in warm)
    print(f"cold (empty numba cache): {cold_wall:.1f} s wall, {cold_cpu:.1f} s CPU")
    print(
        f"warm (median of {repeats}): {warm_wall:.1f} s wall, {warm_cpu:.1f} s CPU; "
        f"cold/warm wall ratio {cold_wall / warm_wall:.2f}"
    )
    ok = report(
        "gearbench run, fresh clone (cold cache) wall", cold_wall, "s", "<= 60", cold_wall <= 60.0
    )
    # the warm run is the baseline (what compilation costs on top); informative only
    print(f"{'gearbench run, warm cache wall (baseline)':<48s} {warm_wall:12.4g} s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(parse_quick()))
