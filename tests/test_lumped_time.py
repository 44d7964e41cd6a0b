"""Time response of the lumped model: agreement with the steady state, convergence, energy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from models import GearPair, OperatingPoint, ParameterError
from models.lumped import LumpedParams, assemble, simulate, steady_state

PAIR = GearPair()
OP = OperatingPoint(800.0, 165.0)
F_M = 55 * 800 / 60


@pytest.mark.parametrize(
    ("params", "rpm"),
    [
        (LumpedParams(), 800.0),  # seed bench: harmonic k_m, two-pair friction f = 0.05
        # rectangular single/double-pair wave at a speed where it keeps contact
        (LumpedParams(stiffness_model="rectangular", friction_coefficient=0.1), 400.0),
    ],
    ids=["seed", "rectangular"],
)
def test_time_response_agrees_with_steady_state(params: LumpedParams, rpm: float) -> None:
    # 0.3 s from the mean state: the slowest mode (477 Hz, 5 % damping) has decayed by e^-45.
    # Output 128 samples per mesh period so that sampled peaks are within (pi/128)^2/2 = 3e-4
    # of the true ones. Acceptance: the two methods agree within 1 %.
    op = OperatingPoint(rpm, 165.0)
    f_m = 55 * rpm / 60
    resp = simulate(PAIR, op, params, duration_s=0.3, out_step_s=1 / (128 * f_m))
    ss = steady_state(PAIR, op, params, n_harmonics=64)
    assert not ss.contact_loss
    win = resp.last_periods(20)
    pp_t, pp_s = win.peak_to_peak(), ss.peak_to_peak(points_per_period=2048)
    for k, v in pp_s.items():
        if v == 0.0:
            assert pp_t[k] < 1e-12, k
        else:
            assert_allclose(pp_t[k], v, rtol=1e-2, err_msg=k)
    m_t, m_s = win.mesh_force_summary(), ss.to_response(1, 2048).mesh_force_summary()
    for k in ("tangential_mean", "radial_mean", "total_mean", "normal_mean"):
        # the friction force jumps at pair entry/exit and at the pitch point: a mean over 128
        # samples per period is accurate to ~1/128 of the jump share, well inside 0.5 %
        assert_allclose(m_t[k], m_s[k], rtol=5e-3, err_msg=k)
    # harmonics of the DOFs (peak amplitude of h1, h2) from the time record's own DFT
    n = 20 * 128
    spec = np.fft.rfft(win.displacement[:, -n:], axis=1) * 2 / n
    for h in (1, 2):
        big = np.abs(ss.harmonics[:, h]) > 0.05 * np.max(np.abs(ss.harmonics[:, h]))
        assert_allclose(
            np.abs(spec[big, 20 * h]), np.abs(ss.harmonics[big, h]), rtol=1e-2, err_msg=f"h{h}"
        )
    # simulate balances T_p with N = 32 harmonics, the reference used N = 64
    assert resp.info["input_torque_nm"] == pytest.approx(ss.input_torque_nm, rel=1e-6)
    assert not resp.unstable


def test_response_layout_and_units() -> None:
    resp = simulate(PAIR, OP, duration_s=0.05)
    assert resp.n_samples == 500 and resp.dt_s == pytest.approx(1e-4, rel=1e-12)
    assert resp.displacement.shape == (6, 500)
    assert resp.model == "lumped" and resp.mesh_frequency_hz == pytest.approx(F_M)
    # velocity and acceleration are the derivatives of the displacement (angles included,
    # after the rigid-drift removal). Checked with central differences at a 1 us output step,
    # whose error (w dt)^2/6 is 3e-5 at the 2115 Hz mode; allowed 1e-3 of each signal's scale.
    # Friction is off here: with it the acceleration really jumps where lambda_j does, and a
    # difference quotient across a jump is not a derivative.
    smooth = LumpedParams(friction_coefficient=0.0)
    fine = simulate(PAIR, OP, smooth, duration_s=0.01, out_step_s=1e-6)
    inner = slice(5, -5)
    for sig, der in ((fine.displacement, fine.velocity), (fine.velocity, fine.acceleration)):
        num = np.gradient(sig, fine.t_s, axis=1)
        scale = np.max(np.abs(der), axis=1, keepdims=True)
        assert np.all(np.abs(num[:, inner] - der[:, inner]) <= 1e-3 * scale + 1e-18)
    # total force as the seed defines it
    assert_allclose(resp.total_force_n, np.hypot(resp.tangential_force_n, resp.radial_force_n))
    assert set(resp.to_pandas().columns) >= {"x_p", "theta_g_ddot", "mesh_force_n"}


def _integrate_case(out_step: float, friction: float) -> np.ndarray:
    p = LumpedParams(friction_coefficient=friction)
    r = simulate(PAIR, OP, p, duration_s=0.01, out_step_s=out_step, steps_per_period=8)
    return r.displacement[:, :: round(1 / (40 * F_M) / out_step)]  # common times: T/40 grid


@pytest.mark.parametrize("friction", [0.0, 0.1])
def test_integrator_converges_at_fourth_order(friction: float) -> None:
    # Fixed-step RK4 with the step split at the mesh kernel's jumps (pair entry/exit, pitch
    # point) must stay fourth order also with friction, whose lambda_j jump. Steps T/40, T/80,
    # T/160 against T/640 (all below the 0.5/omega_max cap, so the step is exactly the output
    # step). Fourth order halves the error 16x; require > 10x per halving.
    steps = [1 / (k * F_M) for k in (40, 80, 160, 640)]
    runs = [_integrate_case(s, friction) for s in steps]
    n = min(r.shape[1] for r in runs)
    ref = runs[-1][:, :n]
    scale = np.max(np.abs(ref[[1, 4]]))
    err = [float(np.max(np.abs(r[[1, 4], :n] - ref[[1, 4]]))) / scale for r in runs[:-1]]
    assert err[0] / err[1] > 10 and err[1] / err[2] > 10, err
    assert err[0] < 1e-3, err


def _energy_terms(friction: float):  # type: ignore[no-untyped-def]
    """Work-energy bookkeeping of a response with k_t > 0 (no rigid drift is removed)."""
    p = LumpedParams(friction_coefficient=friction, k_t_n_m_per_rad=2e4)
    sys_ = assemble(PAIR, p)
    dt = 1 / (256 * F_M)
    resp = simulate(PAIR, OP, p, duration_s=0.05, out_step_s=dt)
    rbp, rbg = sys_.base_radii_m
    r = np.array([1.0, 1.0, rbp, 1.0, 1.0, rbg])
    q = resp.displacement * r[:, None]
    v = resp.velocity * r[:, None]
    kw, cw, _ = sys_.mesh(F_M * resp.t_s)
    d = np.array([0.0, 1.0, 1.0, 0.0, -1.0, -1.0])
    delta, delta_dot = d @ q, d @ v
    g = kw.T * delta + cw.T * delta_dot  # generalised mesh force (6, n)
    force = np.array([0.0, 0.0, resp.info["input_torque_nm"] / rbp, 0, 0, -165.0 / rbg])
    return sys_, resp, q, v, g, force


@pytest.mark.parametrize("friction", [0.0, 0.08])
def test_work_energy_balance_closes(friction: float) -> None:
    # E = 1/2 v'Mv + 1/2 q'K_s q changes by the work of the torques, the mesh force and the
    # support damping: E(t) - E(0) = int v'(p - C_s v - G) dt. Trapezoid on 256 samples per
    # mesh period integrates the smooth parts to ~(w dt)^2/12 = 3e-5; the kernel jumps add
    # O(dt) per jump: require closure within 1e-3 of the total exchanged work.
    sys_, resp, q, v, g, force = _energy_terms(friction)
    m, ks, cs = sys_.mass, sys_.stiffness, sys_.damping
    e = 0.5 * np.sum(m[:, None] * v**2, axis=0) + 0.5 * np.sum(ks[:, None] * q**2, axis=0)
    power = np.sum(v * (force[:, None] - cs[:, None] * v - g), axis=0)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(resp.t_s))])
    exchanged = float(np.sum(np.abs(power[1:]) * np.diff(resp.t_s)))
    assert np.max(np.abs((e - e[0]) - work)) < 1e-3 * exchanged
    damping_power = (
        np.sum(cs[:, None] * v**2, axis=0)
        + sys_.mesh_damping_n_s_per_m * (np.array([0.0, 1.0, 1.0, 0.0, -1.0, -1.0]) @ v) ** 2
    )
    assert np.all(damping_power >= 0)  # dampers only ever take energy out


def test_free_vibration_decays_by_damping_alone() -> None:
    # No load, constant mesh stiffness, no friction: the total energy
    # 1/2 v'Mv + 1/2 q'(K_s + k d d')q can only decrease, and its loss equals the damper work.
    p = LumpedParams(
        mesh_stiffness_amplitude_n_per_m=0.0, friction_coefficient=0.0, k_t_n_m_per_rad=1e4
    )
    sys_ = assemble(PAIR, p)
    dt = 2e-6
    v0 = np.array([0.01, 0.02, 0.5, -0.01, -0.02, 0.3])
    resp = simulate(
        PAIR, OperatingPoint(800.0, 0.0), p, duration_s=0.02, out_step_s=dt, initial_velocity=v0
    )
    rbp, rbg = sys_.base_radii_m
    r = np.array([1.0, 1.0, rbp, 1.0, 1.0, rbg])
    q, v = resp.displacement * r[:, None], resp.velocity * r[:, None]
    d = np.array([0.0, 1.0, 1.0, 0.0, -1.0, -1.0])
    k_m = p.mesh_stiffness_mean_n_per_m
    e = (
        0.5 * np.sum(sys_.mass[:, None] * v**2, axis=0)
        + 0.5 * np.sum(sys_.stiffness[:, None] * q**2, axis=0)
        + 0.5 * k_m * (d @ q) ** 2
    )
    diss = np.sum(sys_.damping[:, None] * v**2, axis=0) + sys_.mesh_damping_n_s_per_m * (d @ v) ** 2
    lost = np.concatenate([[0.0], np.cumsum(0.5 * (diss[1:] + diss[:-1]) * dt)])
    assert np.all(np.diff(e) <= 1e-12 * e[0])  # monotone (up to rounding)
    assert e[-1] < 0.5 * e[0]  # and it really decays
    # trapezoid error ~ (w dt)^2/12 = 2e-4 at the 2115 Hz mode: 1e-3 of the initial energy
    assert np.max(np.abs(e[0] - e - lost)) < 1e-3 * e[0]


def test_contact_loss_flag_in_time_response() -> None:
    # Near the mesh-mode resonance the harmonic-balance steady state loses contact; the time
    # response must say so too.
    resp = simulate(PAIR, OperatingPoint(2300.0, 165.0), duration_s=0.1)
    assert resp.contact_loss
    assert np.any(resp.pairs_in_contact == 0)
    ok = simulate(PAIR, OP, duration_s=0.05)
    assert not ok.contact_loss and np.all(ok.pairs_in_contact >= 1)
    assert set(np.unique(ok.pairs_in_contact)) == {1, 2}  # contact ratio 1.79


def test_linear_in_load() -> None:
    # The model is linear and every excitation is proportional to the load: doubling T_g
    # doubles every vibration amplitude and force (to rounding, 1e-9).
    a = simulate(PAIR, OperatingPoint(800.0, 100.0), duration_s=0.05)
    b = simulate(PAIR, OperatingPoint(800.0, 200.0), duration_s=0.05)
    assert_allclose(b.displacement, 2 * a.displacement, rtol=1e-9, atol=1e-20)
    assert_allclose(b.mesh_force_n, 2 * a.mesh_force_n, rtol=1e-9)


def test_bad_simulation_arguments_name_the_parameter() -> None:
    with pytest.raises(ParameterError, match="duration_s"):
        simulate(PAIR, OP, duration_s=0.0)
    with pytest.raises(ParameterError, match="out_step_s"):
        simulate(PAIR, OP, duration_s=0.1, out_step_s=-1e-4)
    with pytest.raises(ParameterError, match="steps_per_period"):
        simulate(PAIR, OP, steps_per_period=2)
    with pytest.raises(ParameterError, match="initial_velocity"):
        simulate(PAIR, OP, duration_s=0.01, initial_velocity=np.zeros(3))
    for kwargs, name in (
        ({"teeth_pinion": -55}, "teeth_pinion"),
        ({"module_m": 0.0}, "module_m"),
        ({"pressure_angle_rad": math.radians(50)}, "pressure_angle_rad"),
        ({"teeth_pinion": 10}, "undercut"),
    ):
        with pytest.raises(ParameterError, match=name):
            simulate(GearPair(**kwargs), OP, duration_s=0.01)  # type: ignore[arg-type]


def test_contact_loss_is_found_between_the_output_samples() -> None:
    # Inside the contact-loss band (docs/model.md section 11: 2198..2388 rpm) F_p(t) < 0 for a
    # part of each mesh period. With an output step of 8 mesh periods every sample sees the
    # same phase, where F_p > 0; the flag must still be set (checked at every internal step).
    op = OperatingPoint(2300.0, 165.0)
    f_m = PAIR.mesh_frequency_hz(op.speed_rpm)
    assert steady_state(PAIR, op).contact_loss
    resp = simulate(PAIR, op, duration_s=0.3, out_step_s=8 / f_m)
    assert np.min(resp.mesh_force_n[resp.t_s > 0.1]) > 0.0  # the samples alone miss it
    assert resp.contact_loss
    # and at the seed point, where F_p stays within +-5 % of its mean, it is not set
    assert not simulate(
        PAIR, OP, duration_s=0.3, out_step_s=8 / PAIR.mesh_frequency_hz(800.0)
    ).contact_loss
