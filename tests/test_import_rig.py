"""Honest imports of a rig with a tacho: unknown without a rig file, filled from one (issue 14)."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from acquisition.replay import ReplaySource
from gearbench.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``gearbench ARGS`` in this process (the CLI's own ``main``; stdout and stderr kept)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse's usage errors
            code = exc.code if isinstance(exc.code, int) else 2
    return subprocess.CompletedProcess(["gearbench", *args], code, out.getvalue(), err.getvalue())


@pytest.fixture(scope="module")
def bench_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """4 accelerometers and a once-per-rev tacho of the seed bench at 800 rpm, 6 s, 8192 Hz."""
    from acquisition.synthetic import SyntheticConfig, SyntheticNI9234

    src = SyntheticNI9234(SyntheticConfig(duration_s=6.0, seed=4, start_time_ns=0))
    x = np.concatenate([b.data for b in src.blocks()], axis=1)
    fs = src.stream.fs_hz
    t = np.arange(x.shape[1]) / fs
    turns = 800.0 / 60.0 * t
    tacho = np.where((turns % 1.0) < 0.1, 5.0, 0.0)  # a 10 % duty pulse per revolution
    path = tmp_path_factory.mktemp("csv") / "bench.csv"
    header = "time_s," + ",".join(src.stream.channel_names) + ",tacho"
    cols = np.vstack([t, x, tacho]).T
    np.savetxt(path, cols, delimiter=",", header=header, comments="", fmt="%.9g")
    return path


def test_without_a_rig_sensors_and_pair_stay_unknown_and_analyze_asks(
    bench_csv: Path, tmp_path: Path
) -> None:
    out = tmp_path / "bare.mcap"
    r = _cli("import", str(bench_csv), "--tacho", "tacho", "--tacho-ppr", "1", "-o", str(out))
    assert r.returncode == 0, r.stderr
    info = _cli("info", str(out)).stdout
    assert info.count("sensitivity unknown") == 4 and info.count("range unknown") == 4
    assert "gear pair: unknown" in info and "tacho" in info
    r = _cli("analyze", str(out))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "--pinion-teeth and --gear-teeth" in r.stderr
    r = _cli("analyze", str(out), "--pinion-teeth", "55", "--gear-teeth", "75", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    # 55 teeth at 800 rpm: 733.33 Hz (from the tacho, 0.01 %)
    assert doc["mesh_frequency_hz"] == pytest.approx(55 * 800 / 60, rel=1e-4)


def test_a_rig_file_fills_sensors_tacho_and_gear_pair(bench_csv: Path, tmp_path: Path) -> None:
    out = tmp_path / "rig.mcap"
    rig = ROOT / "examples" / "rig.toml"
    r = _cli("import", str(bench_csv), "--rig", str(rig), "-o", str(out))
    assert r.returncode == 0, r.stderr
    from acquisition.rig import load_rig

    expected = {c.name: c for c in load_rig(rig).channel_infos}
    with ReplaySource(out) as src:
        s, md = src.stream, src.metadata
        assert s.tacho is not None and s.tacho.name == "tacho"
        assert md.gear_pair_known and md.gear_pair.teeth_pinion == 55
        for c in s.channels:
            e = expected[c.name]
            assert (c.sensitivity_mv_per_g, c.range_v, c.serial, c.physical_channel) == (
                e.sensitivity_mv_per_g,
                e.range_v,
                e.serial,
                e.physical_channel,
            )
    r = _cli("analyze", str(out), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["mesh_frequency_hz"] == pytest.approx(733.333, rel=1e-4)
