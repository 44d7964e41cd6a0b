"""The example recordings in ``recordings/``: what their README says, and that the project's
own commands work on them with their defaults (no ``--segment-s``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from acquisition.replay import inspect
from gearbench.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "recordings"
FAULTS = ("healthy", "tooth_crack", "eccentricity_pinion")
MESH_HZ = 55 * 800 / 60  # pinion teeth x pinion speed (rpm) / 60 = 733.33 Hz


def example(fault: str) -> Path:
    return EXAMPLES / f"example_{fault}.mcap"


def test_examples_are_as_the_readme_says() -> None:
    assert sorted(p.name for p in EXAMPLES.glob("example_*.mcap")) == sorted(
        example(f).name for f in FAULTS
    )
    for fault in FAULTS:
        info = inspect(example(fault), verify=True)  # every block read and CRC-checked
        assert info.status == "ok" and info.gaps == () and info.out_of_order == ()
        assert info.duration_s == 6.0 and info.stream.fs_hz == 8192.0
        assert info.stream.n_channels == 4 and info.run.fault == fault and info.run.seed == 0
        op = info.run.operating_point
        assert (op.speed_rpm, op.load_torque_nm) == (800.0, 165.0)
        assert info.stream.start_time_ns == 1_797_228_000 * 10**9  # 2026-12-14T06:00:00Z
        assert "synthetic_config.toml" in info.attachments
        assert info.size_bytes < 1 << 20  # "small": under 1 MiB each


@pytest.mark.parametrize("fault", FAULTS)
def test_analyze_with_defaults_finds_the_mesh_frequency(
    fault: str, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["analyze", str(example(fault)), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    res = json.loads(out)
    assert res["duration_s"] == 6.0 and res["spectrum"]["segment_s"] == 4.0  # the default
    # 0.05 % of 733 Hz is 0.37 Hz, 1.5 bins of the default 0.25 Hz resolution: the sub-bin
    # kernel fit of each channel's first harmonic must land within it; a wrong bin, harmonic
    # or teeth count would be off by >= 0.25 Hz (a bin) or by 13 Hz (a shaft sideband)
    assert res["mesh_frequency_hz"] == pytest.approx(MESH_HZ, rel=5e-4)
    assert len(res["channels"]) == 4
    for ch in res["channels"]:
        assert not ch["dead"]
        assert ch["mesh_frequency_hz"] == pytest.approx(MESH_HZ, rel=5e-4), ch["name"]
