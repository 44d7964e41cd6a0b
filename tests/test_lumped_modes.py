"""Modal analysis and calibration of the lumped model against closed-form answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gearbench.config import dumps_toml, loads_toml
from models import GearPair, ParameterError
from models.calibration import calibrate
from models.lumped import (
    SEED_K_GX,
    SEED_K_GY,
    SEED_K_PX,
    SEED_K_PY,
    LumpedParams,
    modes,
    seed_bench_params,
)
from models.mesh import iso6336_stiffness

PAIR = GearPair()
TABLE2 = [0.0, 477.0, 614.0, 750.0, 912.0, 2025.0]  # seed Table 2 (Hz)


def test_x_modes_are_sqrt_k_over_m() -> None:
    p = LumpedParams(k_px_n_per_m=3e7, k_gx_n_per_m=8e7)
    res = modes(PAIR, p)
    f_xp = math.sqrt(3e7 / PAIR.pinion_mass_kg) / (2 * math.pi)
    f_xg = math.sqrt(8e7 / PAIR.gear_mass_kg) / (2 * math.pi)
    # x does not enter the mesh deflection: the x modes are exactly the single-DOF ones
    # (eigen-solver rounding, 1e-10).
    i_p = res.dominant_dof.index("x_p")
    i_g = res.dominant_dof.index("x_g")
    assert_allclose(res.natural_frequencies_hz[i_p], f_xp, rtol=1e-10)
    assert_allclose(res.natural_frequencies_hz[i_g], f_xg, rtol=1e-10)
    assert_allclose(res.energy_fractions[0, i_p], 1.0, rtol=1e-12)
    # friction couples x to the mesh force but x never feeds back: same x frequencies
    rf = modes(PAIR, p, friction=True)
    assert_allclose(rf.natural_frequencies_hz[rf.dominant_dof.index("x_p")], f_xp, rtol=1e-9)


def test_torsional_mesh_mode_with_rigid_supports() -> None:
    # With (nearly) rigid supports the y-theta block leaves the rigid mode and one torsional
    # mesh mode w^2 = k_m (1/J_p + 1/J_g), J = I/r_b^2. Supports at 1e14 N/m shift it by
    # ~k_m/k_s = 6e-7 relative.
    p = LumpedParams(k_py_n_per_m=1e14, k_gy_n_per_m=1e14)
    res = modes(PAIR, p)
    j_p = PAIR.pinion_inertia_kg_m2 / PAIR.base_radius_pinion_m**2
    j_g = PAIR.gear_inertia_kg_m2 / PAIR.base_radius_gear_m**2
    f_t = math.sqrt(6e7 * (1 / j_p + 1 / j_g)) / (2 * math.pi)
    assert res.natural_frequencies_hz[0] == 0.0 and res.dominant_dof[0] == "rigid"
    assert_allclose(res.natural_frequencies_hz[1:], np.sort([*res.natural_frequencies_hz[1:]]))
    i = int(np.argmin(np.abs(res.natural_frequencies_hz - f_t)))
    assert_allclose(res.natural_frequencies_hz[i], f_t, rtol=1e-5)
    # the rigid mode: u_p = u_g, i.e. r_bp theta_p = r_bg theta_g
    shape = res.mode_shapes[:, 0]
    assert_allclose(
        PAIR.base_radius_pinion_m * shape[2], PAIR.base_radius_gear_m * shape[5], rtol=1e-9
    )


def test_trace_identity_and_torsional_stiffness() -> None:
    # sum w_i^2 = trace(M^-1 K): the mesh term adds k_m (1/m_p + 1/J_p + 1/m_g + 1/J_g), and
    # k_t adds k_t/(r_bg^2 J_g) = k_t/I_g. Independent of the eigen-solver (1e-9).
    kt = 5e4
    p = LumpedParams(k_t_n_m_per_rad=kt)
    res = modes(PAIR, p)
    w2 = np.sum((2 * math.pi * res.natural_frequencies_hz) ** 2)
    m_p, m_g = PAIR.pinion_mass_kg, PAIR.gear_mass_kg
    j_p = PAIR.pinion_inertia_kg_m2 / PAIR.base_radius_pinion_m**2
    j_g = PAIR.gear_inertia_kg_m2 / PAIR.base_radius_gear_m**2
    trace = (
        p.k_px_n_per_m / m_p
        + p.k_py_n_per_m / m_p
        + p.k_gx_n_per_m / m_g
        + p.k_gy_n_per_m / m_g
        + 6e7 * (1 / m_p + 1 / j_p + 1 / m_g + 1 / j_g)
        + kt / PAIR.gear_inertia_kg_m2
    )
    assert_allclose(w2, trace, rtol=1e-9)
    assert res.natural_frequencies_hz[0] > 0  # k_t removes the rigid mode
    assert "rigid" not in res.dominant_dof


def test_seed_preset_against_table2() -> None:
    res = modes(PAIR, seed_bench_params())
    f = res.natural_frequencies_hz
    # Acceptance: modes 2-5 within 1 %, the mesh mode within 5 % (docs/model.md says why
    # no support stiffness does better: the trace identity pins the mesh mode).
    assert f[0] == 0.0
    assert_allclose(f[1:5], TABLE2[1:5], rtol=1e-2)
    assert_allclose(f[5], TABLE2[5], rtol=5e-2)
    # the planning note's prototype fit: 476.4 / 613.8 / 750.0 / 912.0 / 2115 Hz
    assert_allclose(f[1:], [476.4, 613.8, 750.0, 912.0, 2115.0], rtol=2e-4)
    assert res.dominant_dof == ("rigid", "y_p", "y_g", "x_g", "x_p", "theta_p")


def test_calibration_reproduces_the_shipped_preset() -> None:
    start = LumpedParams(k_px_n_per_m=1e7, k_py_n_per_m=1e7, k_gx_n_per_m=1e7, k_gy_n_per_m=1e7)
    res = calibrate(PAIR, TABLE2, start, n_starts=8)
    fitted = res.params
    # the constants are the fit rounded to 5 significant digits: 1e-4 relative
    assert_allclose(
        [fitted.k_px_n_per_m, fitted.k_py_n_per_m, fitted.k_gx_n_per_m, fitted.k_gy_n_per_m],
        [SEED_K_PX, SEED_K_PY, SEED_K_GX, SEED_K_GY],
        rtol=1e-4,
    )
    assert res.rms_log_error == pytest.approx(0.0195, abs=5e-4)  # planning note: 0.0195
    assert np.all(np.abs(res.relative_error[1:5]) < 2e-3)
    assert 0.04 < res.relative_error[5] < 0.05
    table = res.to_pandas()
    assert_allclose(table["target_hz"].to_numpy(), TABLE2)
    assert_allclose(table["fitted_hz"].to_numpy(), modes(PAIR, fitted).natural_frequencies_hz)


def test_calibration_recovers_known_parameters() -> None:
    # A self-consistent target (the model's own frequencies for chosen y supports and k_t)
    # must be recovered: residual ~0 and parameters within 1e-6. (The x supports are left
    # out on purpose: a pure x mode can be matched to any target, which makes the sorted
    # matching ambiguous; they are closed-form anyway, see test_x_modes_are_sqrt_k_over_m.)
    truth = LumpedParams(k_py_n_per_m=2.6e7, k_gy_n_per_m=3.4e7, k_t_n_m_per_rad=3e5)
    target = modes(PAIR, truth).natural_frequencies_hz
    free = ("k_py_n_per_m", "k_gy_n_per_m", "k_t_n_m_per_rad")
    res = calibrate(PAIR, target, LumpedParams(k_t_n_m_per_rad=1e6), free=free, n_starts=8)
    assert res.rms_log_error < 1e-8
    for name in free:
        assert_allclose(getattr(res.params, name), getattr(truth, name), rtol=1e-6, err_msg=name)


def test_calibration_rejects_bad_requests() -> None:
    with pytest.raises(ParameterError, match="free"):
        calibrate(PAIR, TABLE2, free=("support_damping_ratio",))
    with pytest.raises(ParameterError, match="targets_hz"):
        calibrate(PAIR, [1.0, 2.0])
    with pytest.raises(ParameterError, match="k_t_n_m_per_rad"):
        calibrate(PAIR, TABLE2, free=("k_t_n_m_per_rad",))


def test_iso6336_mean_stiffness_by_hand() -> None:
    # ISO 6336-1 method B for z = 55/75, x = 0, alpha = 20 deg, h_fP = 1.25 m, b = 20 mm:
    # q' = 0.04723 + 0.15551/55 + 0.25791/75 = 0.053496 mm um/N; c' = 0.8 * 0.975 / q'
    # = 14.580 N/(mm um); c_gamma = c' (0.75 * 1.7940 + 0.25) = 23.264 N/(mm um); times 20 mm.
    iso = iso6336_stiffness(PAIR)
    assert_allclose(iso.q_prime_mm_um_per_n, 0.053496, rtol=1e-4)
    assert_allclose(iso.single_pair_n_per_mm_um, 14.580, rtol=1e-3)
    assert_allclose(iso.mesh_n_per_mm_um, 23.26, rtol=1e-3)
    assert_allclose(iso.mean_n_per_m, 23.26 * 20 * 1e6, rtol=1e-3)
    # the model uses it as the mean of the rectangular wave: period mean of k_m(t)
    res = modes(PAIR, LumpedParams(stiffness_model="iso6336"))
    assert res.natural_frequencies_hz[-1] > 2 * 2115.0  # 7.8x stiffer mesh: mesh mode up


def test_params_round_trip_through_toml() -> None:
    p = LumpedParams(
        stiffness_model="rectangular_fourier",
        stiffness_harmonics=7,
        friction_mode="single",
        k_t_n_m_per_rad=1234.5,
        friction_coefficient=0.07,
    )
    text = dumps_toml(p)
    assert 'stiffness_model = "rectangular_fourier"' in text
    assert loads_toml(LumpedParams, text) == p
    assert loads_toml(LumpedParams, dumps_toml(seed_bench_params())) == seed_bench_params()
    with pytest.raises(ParameterError, match="stiffness_model"):
        loads_toml(LumpedParams, 'stiffness_model = "sine"')
