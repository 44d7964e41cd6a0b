"""``batch sweep``: grid parsing and validation, model runs into the dataset, skipping."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from gearbench.batch import read_dataset
from gearbench.batch.grid import load_grid, parse_grid
from gearbench.batch.sweep import sweep_batch
from gearbench.cli import main
from gearbench.errors import UsageError
from models.geometry import GearPair

GRID = """
model = "lumped"
name = "speed-load"

[operating_point]
speed_rpm = { start = 400.0, stop = 1200.0, num = 3 }
load_torque_nm = [100.0, 165.0]

[lumped]
mesh_damping_ratio = [0.03, 0.05]
"""


def _write(tmp_path: Path, text: str, name: str = "grid.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_grid_is_the_cartesian_product_last_axis_fastest(tmp_path: Path) -> None:
    grid = load_grid(_write(tmp_path, GRID))
    assert grid.name == "speed-load" and grid.model.name == "lumped"
    assert grid.n_points == 3 * 2 * 2
    assert [a.column for a in grid.axes] == [
        "operating_point__speed_rpm",
        "operating_point__load_torque_nm",
        "lumped__mesh_damping_ratio",
    ]
    pts = list(grid.points())
    # linspace with exact end points: 400, 800, 1200
    assert [p["operating_point"]["speed_rpm"] for p in pts[::4]] == [400.0, 800.0, 1200.0]
    assert [p["lumped"]["mesh_damping_ratio"] for p in pts[:4]] == [0.03, 0.05, 0.03, 0.05]
    assert [p["operating_point"]["load_torque_nm"] for p in pts[:4]] == [100, 100, 165, 165]
    assert pts[0]["options"] == {"n_harmonics": 32}  # the model's default options are filled in


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ('model = "fem"', "model must be one of "),
        ('model = "lumped"\nspeed = 3', "unknown key(s) speed; allowed: model, name, "),
        (
            'model = "lumped"\n[lumped]\nmesh_damping = 0.1',
            "unknown key(s) mesh_damping in lumped; allowed: ",
        ),
        (
            'model = "lumped"\n[operating_point]\nspeed_rpm = [800.0, -5.0]',
            "point 1 (speed_rpm=-5.0): speed_rpm must be > 0, got -5.0",
        ),
        ('model = "lumped"\n[lumped]\nmesh_damping_ratio = []', "is an empty list"),
        (
            'model = "lumped"\n[operating_point]\nspeed_rpm = { start = 1, stop = 2 }',
            "a range needs exactly start, stop, num",
        ),
        (
            'model = "lumped"\n[operating_point]\nspeed_rpm = { start = 1, stop = 2, num = 0.5 }',
            "speed_rpm.num must be an integer",
        ),
        ('model = "lumped"\n[options]\nsteps = 3', "unknown option(s) steps for model lumped"),
        (
            'model = "lumped"\n[options]\nn_harmonics = "many"',
            "options.n_harmonics must be a int like 32, got 'many'",
        ),
        ('model = "lumped"\n[gear_pair\n', "Expected ']'"),
    ],
)
def test_bad_grids_are_rejected_with_the_key_and_value(
    tmp_path: Path, text: str, fragment: str
) -> None:
    with pytest.raises(UsageError, match=re.escape(fragment)):
        load_grid(_write(tmp_path, text))


def test_sweep_results_follow_from_the_model_and_reruns_skip(tmp_path: Path) -> None:
    grid = _write(tmp_path, GRID)
    ds = tmp_path / "sweep"
    first = sweep_batch(grid, ds)
    assert len(first.done) == 12 and not first.failed and not first.skipped
    df = read_dataset(ds)
    assert set(df["source"]) == {"lumped"} and set(df["fault"]) == {"healthy"}
    assert df["start_time"].isna().all()
    pair = GearPair()
    piv = df.pivot_table(
        index=["speed_rpm", "load_torque_nm", "lumped__mesh_damping_ratio"],
        columns="feature",
        values="value",
        aggfunc="first",
    )
    # f_m = z_p n / 60 exactly (to rounding)
    np.testing.assert_allclose(
        piv["mesh_frequency"], pair.teeth_pinion * piv.index.get_level_values(0) / 60, rtol=1e-12
    )
    # torque balance: mean mesh force ~ T_g / r_bg; friction (f = 0.05) shifts it by < 1 %
    t_over_rb = piv.index.get_level_values(1) / pair.base_radius_gear_m
    np.testing.assert_allclose(piv["mesh_force_mean"], t_over_rb, rtol=0.01)
    # the model is linear in the load: the mean force scales with it exactly and the dynamic
    # factor does not depend on it (1e-9: harmonic-balance solve rounding)
    lo = piv.xs(100.0, level=1)
    hi = piv.xs(165.0, level=1)
    np.testing.assert_allclose(hi["mesh_force_mean"], 1.65 * lo["mesh_force_mean"], rtol=1e-9)
    np.testing.assert_allclose(hi["dynamic_factor"], lo["dynamic_factor"], rtol=1e-9)
    assert (piv["dynamic_factor"] > 1).all()
    params = json.loads(df["params_json"].iloc[0])
    assert set(params) == {"operating_point", "gear_pair", "lumped", "options"}

    # a grid that extends one axis runs only the new points
    bigger = _write(tmp_path, GRID.replace("[100.0, 165.0]", "[100.0, 165.0, 250.0]"), "g2.toml")
    again = sweep_batch(bigger, ds)
    assert len(again.done) == 6 and len(again.skipped) == 12
    assert read_dataset(ds)["run_id"].nunique() == 18


def test_cli_sweep_json_and_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid = _write(tmp_path, 'model = "lumped"\n[operating_point]\nspeed_rpm = [600.0, 900.0]\n')
    out = tmp_path / "ds"
    assert main(["batch", "sweep", str(grid), "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_done"] == 2 and summary["n_failed"] == 0 and summary["kind"] == "sweep"
    assert summary["done"] == ["grid#0", "grid#1"]
    assert summary["rows_written"] == len(read_dataset(out))

    bad = _write(tmp_path, 'model = "lumped"\n[lumped]\nfriction_coefficient = 0.7\n', "b.toml")
    assert main(["batch", "sweep", str(bad), "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "friction_coefficient must be in [0, 0.5), got 0.7" in err[0]
    assert main(["batch", "sweep", str(tmp_path / "missing.toml")]) == 2
    assert "No such file or directory" in capsys.readouterr().err


def test_grid_from_mapping_reports_where() -> None:
    with pytest.raises(UsageError, match=r"^inline: model must be one of"):
        parse_grid({"model": 3}, where="inline")
    only = parse_grid({"model": "lumped"}, where="inline")
    assert only.n_points == 1 and not only.axes  # no axis: the single default point
