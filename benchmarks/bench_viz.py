"""Rerun views: a recording with its analysis logged to ``.rrd``.

Targets (issue 8): a 60 s 4-channel recording (8192 Hz) with its analysis logged to an
``.rrd`` in <= 3 s; an hour-long one in <= 20 s with bounded memory (peak RSS printed; the
hour must not need more than the 60 s run plus 600 MiB, i.e. memory does not grow with
length). Baseline, same run: per-sample ``rr.log(rr.Scalars)`` of the same samples
(extrapolated from 20,000 samples), the way the views must not log.

Each timed run is a fresh process (``python benchmarks/bench_viz.py --child REC OUT 1``), so the
peak RSS is that run's own; library imports (rerun, ``processing.analysis`` with pandas: 1-2.5 s
cold on a loaded machine) happen before the clock starts. Recordings are made first: 10 s of
the synthetic NI-9234 (healthy, seed 0) repeated to length and written with
``acquisition.recording.Recorder``.

    .venv/bin/python benchmarks/bench_viz.py [--quick]      (--quick: 10 min instead of 1 h)
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from common import report  # noqa: E402


def make_recording(path: Path, duration_s: float) -> Path:
    """``duration_s`` of synthetic bench signal (10 s generated, then repeated) as MCAP."""
    import numpy as np

    from acquisition.contracts import make_block
    from acquisition.recording import Recorder
    from acquisition.synthetic import SyntheticConfig, SyntheticNI9234

    src = SyntheticNI9234(SyntheticConfig(duration_s=10.0, seed=0))
    with src:
        base = np.concatenate([b.data for b in src.blocks()], axis=1)
        stream, md = src.stream, src.metadata
    n_total = round(duration_s * stream.fs_hz)
    bs = 1024
    with Recorder(path, stream, md, overwrite=True) as rec:
        for seq, start in enumerate(range(0, n_total, bs)):
            stop = min(start + bs, n_total)
            lo = start % base.shape[1]
            data = base[:, lo : lo + (stop - start)]
            if data.shape[1] < stop - start:
                data = np.concatenate([data, base[:, : stop - start - data.shape[1]]], axis=1)
            rec.write(make_block(stream, data, start, seq))
    return path


def child(rec: str, out: str, analysis: bool = True) -> int:
    """One timed run: log ``rec`` (with its analysis) to ``out``; print JSON (time, RSS)."""
    import resource

    import rerun  # noqa: F401  (library import cost is not part of the target)

    import processing.analysis  # noqa: F401
    from gearbench.viz.offline import log_recording

    t0 = time.perf_counter()
    summary = log_recording(rec, save=Path(out), compute_analysis=analysis)
    elapsed = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(
        json.dumps(
            {
                "elapsed_s": elapsed,
                "peak_rss_mb": rss,
                "decimation": summary.decimation,
                "trace_points": summary.trace_points,
                "analysis": summary.analysis,
                "rrd_mb": Path(out).stat().st_size / 2**20,
            }
        )
    )
    return 0


def timed(rec: Path, out: Path, analysis: bool = True) -> dict[str, float]:
    res = subprocess.run(
        [sys.executable, __file__, "--child", str(rec), str(out), str(int(analysis))],
        capture_output=True,
        text=True,
        check=True,
        cwd=HERE.parent,
    )
    return dict(json.loads(res.stdout.strip().splitlines()[-1]))


def baseline_per_sample_s(n_samples_total: int, probe: int = 20_000) -> float:
    """Per-sample ``rr.log`` time for ``n_samples_total`` samples, from ``probe`` samples."""
    import numpy as np
    import rerun as rr

    with tempfile.TemporaryDirectory() as tmp:
        rec = rr.RecordingStream("bench-baseline")
        rec.save(str(Path(tmp) / "base.rrd"))
        x = np.random.default_rng(0).standard_normal(probe)
        t0 = time.perf_counter()
        for i in range(probe):
            rec.set_time("sample", sequence=i)
            rec.log("/bench/accel/pinion_x", rr.Scalars(float(x[i])))
        rec.flush()
        el = time.perf_counter() - t0
        rec.disconnect()
    return el / probe * n_samples_total


def main(quick: bool) -> int:
    long_s = 600.0 if quick else 3600.0
    repeats = 3
    ok = True
    with tempfile.TemporaryDirectory(prefix="bench-viz-") as tmp_s:
        tmp = Path(tmp_s)
        t0 = time.perf_counter()
        short = make_recording(tmp / "60s.mcap", 60.0)
        long = make_recording(tmp / "long.mcap", long_s)
        print(f"recordings made in {time.perf_counter() - t0:.1f} s (not timed)")

        runs = [timed(short, tmp / "60s.rrd") for _ in range(repeats)]
        t_short = statistics.median(r["elapsed_s"] for r in runs)
        rss_short = max(r["peak_rss_mb"] for r in runs)
        print(
            f"60 s: decimation {runs[0]['decimation']}, {runs[0]['trace_points']} points/channel,"
            f" rrd {runs[0]['rrd_mb']:.0f} MiB, times "
            + ", ".join(f"{r['elapsed_s']:.2f}" for r in runs)
        )
        ok &= report(
            "60 s recording + analysis -> .rrd (median)", t_short, "s", "<= 3", t_short <= 3
        )
        base = baseline_per_sample_s(4 * 60 * 8192)
        print(
            f"baseline per-sample rr.log of the 60 s accel samples: {base:.1f} s "
            f"(x{base / t_short:.0f} the bulk path, which also logs velocity, displacement, "
            "spectra and the analysis)"
        )

        run = timed(long, tmp / "long.rrd")
        label = f"{long_s / 60:.0f} min recording + analysis -> .rrd"
        target = 20.0 * long_s / 3600.0
        print(
            f"{long_s / 60:.0f} min: decimation {run['decimation']}, {run['trace_points']} "
            f"points/channel, rrd {run['rrd_mb']:.0f} MiB"
        )
        ok &= report(label, run["elapsed_s"], "s", f"<= {target:g}", run["elapsed_s"] <= target)
        bare = timed(long, tmp / "long_bare.rrd", analysis=False)
        print(
            f"  of which the views alone (--no-analysis): {bare['elapsed_s']:.2f} s; "
            "the rest is processing.analysis.analyze running beside them"
        )
        ok &= report(
            f"peak RSS {long_s / 60:.0f} min (60 s: {rss_short:.0f} MiB)",
            run["peak_rss_mb"],
            "MiB",
            f"<= {rss_short + 600:.0f}",
            run["peak_rss_mb"] <= rss_short + 600,
        )
    return 0 if ok else 1


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--child":
        sys.exit(child(sys.argv[2], sys.argv[3], sys.argv[4] == "1"))
    from common import parse_quick

    sys.exit(main(parse_quick()))
