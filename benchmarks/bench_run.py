"""Wall time of the main job ``gearbench run`` (issue 7: <= 60 s on a fresh clone).

A fresh clone has no numba cache, so the first run compiles every kernel (synthetic card,
lumped and contact models). Measured in the same run:

- **cold**: ``gearbench run`` in a fresh process with ``NUMBA_CACHE_DIR`` pointing at an empty
  folder, so every ``@njit(cache=True)`` kernel compiles (what a fresh clone pays); target
  <= 60 s wall, and also reported as process CPU time (the machine is shared);
- **warm** (baseline, no target): the same command again with that cache filled; median of
  the repeats.

The ratio cold / warm is the price of compilation. Each run writes to a temporary folder and
uses the default job (800 rpm, 165 N m, 10 s, both models, report, .rrd). Also reported: the
report stage of the warm run (issue 16: <= 2 s), from the JSON's stage times.

Issue 18's targets, measured in the same run:

- **cold start**: the cold run's stages (the sum of the JSON's stage times: what the job does
  once the command has started) <= 20 s, and the second run <= 8 s wall (the median of the
  warm repeats);
- **command start**: ``gearbench --help``, ``gearbench --version`` and a usage error (an
  unknown option of ``run``) each <= 0.3 s wall in a fresh process, the median of 7; the
  baseline is the bare interpreter (``python -c pass``) in the same minute, and the ratio
  says what the command adds to it.

Run: ``.venv/bin/python benchmarks/bench_run.py [--quick]`` (``--quick``: one warm repeat).

``--long [SECONDS]`` instead measures ``gearbench validate`` of a long recording (default one
hour, 4 channels at 8192 Hz, made once with ``gearbench record`` into a temporary folder):
peak RSS of the validating process (target <= 400 MB: the recording is read once, in blocks,
and the prediction's cost does not grow with the length) and its wall time per stage, with
and without the Rerun ``.rrd``.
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

from benchmarks.common import report

ROOT = Path(__file__).resolve().parent.parent
GEARBENCH = [sys.executable, "-m", "gearbench"]


COMMAND_REPEATS = 7
COMMANDS: tuple[tuple[str, list[str], int], ...] = (
    ("gearbench --help", ["--help"], 0),
    ("gearbench --version", ["--version"], 0),
    ("gearbench run --no-such-option (usage error)", ["run", "--no-such-option"], 2),
)


def _wall(argv: list[str], expect_rc: int) -> float:
    """Wall seconds of one fresh process running ``argv`` (its exit code checked)."""
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != expect_rc:
        raise SystemExit(
            f"{' '.join(argv[2:])} exited {proc.returncode}, expected {expect_rc}: "
            f"{proc.stderr.strip()[-300:]}"
        )
    return wall


def command_start() -> bool:
    """Issue 18: --help, --version and a usage error in <= 0.3 s (fresh processes, medians)."""
    bare = [sys.executable, "-c", "pass"]
    # interleaved: each round runs the bare interpreter and every command once
    times: dict[str, list[float]] = {"bare": [], **{name: [] for name, _, _ in COMMANDS}}
    for _ in range(COMMAND_REPEATS):
        times["bare"].append(_wall(bare, 0))
        for name, args, rc in COMMANDS:
            times[name].append(_wall([*GEARBENCH, *args], rc))
    base = statistics.median(times["bare"])
    print(f"bare interpreter start (baseline, median of {COMMAND_REPEATS}): {base * 1e3:.0f} ms")
    ok = True
    for name, _, _ in COMMANDS:
        t = statistics.median(times[name])
        ok &= report(f"{name} (x{t / base:.1f} bare)", t, "s", "<= 0.3", t <= 0.3)
    return ok


def _run_once(out: Path, cache: Path) -> tuple[float, float, float, float]:
    """(wall s, child CPU s, report stage s, all stages s) of one ``gearbench run`` in a fresh
    process."""
    import json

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
    stages = json.loads(proc.stdout)["stages"]
    report_s = next(s["seconds"] for s in stages if s["stage"].startswith("report"))
    return wall, cpu, report_s, sum(s["seconds"] for s in stages)


def main(quick: bool) -> int:
    repeats = 1 if quick else 3
    with tempfile.TemporaryDirectory(prefix="bench-run-") as tmp:
        t = Path(tmp)
        cache = t / "numba-cache"
        cache.mkdir()
        cold_wall, cold_cpu, _, cold_stages = _run_once(t / "cold", cache)
        warm = [_run_once(t / f"warm{i}", cache) for i in range(repeats)]
    warm_wall = statistics.median(w[0] for w in warm)
    warm_cpu = statistics.median(w[1] for w in warm)
    report_s = statistics.median(w[2] for w in warm)
    warm_stages = statistics.median(w[3] for w in warm)
    print(
        f"cold (empty numba cache): {cold_wall:.1f} s wall, {cold_cpu:.1f} s CPU, "
        f"{cold_stages:.1f} s of stages"
    )
    print(
        f"warm (median of {repeats}): {warm_wall:.1f} s wall, {warm_cpu:.1f} s CPU, "
        f"{warm_stages:.1f} s of stages; cold/warm wall ratio {cold_wall / warm_wall:.2f}"
    )
    ok = report(
        "gearbench run, fresh clone (cold cache) wall", cold_wall, "s", "<= 60", cold_wall <= 60.0
    )
    # issue 18: the first run's stages and the second run's wall (the warm run is the baseline)
    ok &= report(
        f"first run after install: stages (x{cold_stages / warm_stages:.1f} warm)",
        cold_stages,
        "s",
        "<= 20",
        cold_stages <= 20.0,
    )
    ok &= report("second run: wall (warm cache)", warm_wall, "s", "<= 8", warm_wall <= 8.0)
    # issue 16: the report stage (HTML with its two figures, JSON, Parquet) of the warm run
    ok &= report("report stage of the default run (warm)", report_s, "s", "<= 2", report_s <= 2.0)
    # the warm run is the baseline (what compilation costs on top); informative only
    print(f"{'gearbench run, warm cache wall (baseline)':<48s} {warm_wall:12.4g} s")
    ok &= command_start()
    return 0 if ok else 1


def _validate_long(rec: Path, out: Path, *extra: str) -> tuple[float, float, dict]:
    """(wall s, peak RSS MiB, JSON) of ``gearbench validate REC`` in a fresh process."""
    import json

    code = (
        "import resource, sys, runpy; sys.argv = ['gearbench'] + sys.argv[1:]\n"
        "try:\n    runpy.run_module('gearbench', run_name='__main__')\n"
        "finally:\n    print(f'PEAK_RSS_KB {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}',"
        " file=sys.stderr)\n"
    )
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", code, "validate", str(rec), "-o", str(out), "--json", *extra],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        print(proc.stderr[-3000:], file=sys.stderr)
        raise SystemExit(f"gearbench validate failed with exit code {proc.returncode}")
    peak_kb = next(
        int(ln.split()[1]) for ln in proc.stderr.splitlines() if ln.startswith("PEAK_RSS_KB")
    )
    return wall, peak_kb / 1024.0, json.loads(proc.stdout)


def main_long(duration_s: float) -> int:
    with tempfile.TemporaryDirectory(prefix="bench-run-long-") as tmp:
        t = Path(tmp)
        rec = t / "long.mcap"
        t0 = time.perf_counter()
        subprocess.run(
            [*GEARBENCH, "record", "--duration", f"{duration_s:g}", "-o", str(rec), "--json"],
            cwd=ROOT,
            capture_output=True,
            check=True,
        )
        print(
            f"recorded {duration_s:g} s ({rec.stat().st_size / 2**20:.0f} MiB) in "
            f"{time.perf_counter() - t0:.1f} s"
        )
        ok = True
        for label, extra in (("report", ()), ("report + .rrd", ("--rrd",))):
            wall, peak, doc = _validate_long(rec, t / label.replace(" ", ""), *extra)
            stages = ", ".join(f"{s['stage']} {s['seconds']:.1f} s" for s in doc["stages"])
            print(f"validate ({label}): {wall:.1f} s wall, overall {doc['overall']}; {stages}")
            ok &= report(
                f"validate {duration_s / 3600:g} h ({label}) peak RSS",
                peak,
                "MiB",
                "<= 400",
                peak <= 400.0,
            )
    return 0 if ok else 1


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--long", nargs="?", type=float, const=3600.0, default=None, metavar="S")
    a = ap.parse_args()
    sys.exit(main_long(a.long) if a.long is not None else main(a.quick))
