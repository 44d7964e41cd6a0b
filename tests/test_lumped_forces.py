"""Mean mesh forces of the lumped model against the bearing reactions (no F_t/F_r formula used).

In a periodic steady state the mean mesh force on a gear equals minus the mean reaction of its
bearing: the x and y equations of motion averaged over a period leave <F_mesh,x> = k_x <x> and
<F_mesh,y> = k_y <y>. Rotating that force from the (x, y) frame into the tangential/radial
frame of the line of centres with the geometry alone must give the model's mean F_t and F_r.
The frame is built from the positions of the centres (``pitch_frame``), and its x orientation is
checked against the model's own friction moments, so the check does not assume either of the
decomposition formulas F_t = F_p cos a -/+ F_f sin a.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from models import GearPair, OperatingPoint
from models.lumped import LumpedParams, assemble, simulate, steady_state
from models.mesh import _add_pair

SEED = GearPair()
OP = OperatingPoint(800.0, 165.0)
# a pair whose pitch point lies far from the middle of the active path (approach 2.6 times the
# recess), so that the mean net friction force is large and its sign matters
SKEW = GearPair(teeth_pinion=18, teeth_gear=90)


def pitch_frame(pair: GearPair) -> dict[str, np.ndarray]:
    """Centres and the tangential/radial unit vectors in the models' (x, y) frame.

    T1 is the origin and y runs along the line of action to T2; x is perpendicular to it and
    points to the side of the gear centre, so O_p = (-r_bp, 0) and O_g = (r_bg, T1T2). The
    radial unit vector r points along the line of centres from O_p to O_g (a positive radial
    force separates the gears), the tangential one t is perpendicular to it with a positive
    y component (the sense in which the tooth force drives the gear).
    """
    o_p = np.array([-pair.base_radius_pinion_m, 0.0])
    o_g = np.array([pair.base_radius_gear_m, pair.line_of_action_length_m])
    centre_line = o_g - o_p
    a = float(np.hypot(*centre_line))
    assert_allclose(a, pair.centre_distance_m, rtol=1e-12)  # the frame fits the geometry
    r_hat = centre_line / a
    t_hat = np.array([-r_hat[1], r_hat[0]])
    if t_hat[1] < 0:
        t_hat = -t_hat
    return {"o_p": o_p, "o_g": o_g, "t": t_hat, "r": r_hat}


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


@pytest.mark.parametrize("pair", [SEED, SKEW], ids=["seed", "skew"])
def test_kernel_moments_are_those_of_the_frame(pair: GearPair) -> None:
    # The lumped model's generalised mesh forces of one tooth pair per unit deflection, -w
    # (N/m), are the force on each centre (x, y) and the moment / r_b in the running sense.
    # They must be the force and moment of a contact force applied at the contact point
    # C = (0, s) of this frame: that pins the x orientation (with x reversed the friction
    # moments would change sign). One point in approach and one in recess; exact.
    fr = pitch_frame(pair)
    sys_ = assemble(pair, LumpedParams(friction_coefficient=0.2))
    rbp, rbg = pair.base_radius_pinion_m, pair.base_radius_gear_m
    y_hat = np.array([0.0, 1.0])
    for s in (pair.path_start_m + 1e-4, pair.path_end_m - 1e-4):
        kw, cw = np.zeros(6), np.zeros(6)
        _add_pair(s, 1.0, 0.0, sys_.kernel, kw, cw)
        c = np.array([0.0, s])
        f_gear, f_pinion = -kw[3:5], -kw[0:2]
        assert_allclose(f_pinion, -f_gear, rtol=1e-12)  # action = reaction
        assert f_gear[1] == 1.0  # unit normal force on the gear along +y
        # running senses (+1: along z = x cross y): the normal force +y on the gear drives it,
        # -y on the pinion brakes it
        sense_g = math.copysign(1.0, _cross(c - fr["o_g"], y_hat))
        sense_p = math.copysign(1.0, _cross(c - fr["o_p"], y_hat))
        assert sense_g == -sense_p  # the two gears turn in opposite senses
        assert_allclose(-kw[5] * rbg, sense_g * _cross(c - fr["o_g"], f_gear), rtol=1e-12)
        assert_allclose(-kw[2] * rbp, sense_p * _cross(c - fr["o_p"], f_pinion), rtol=1e-12)
        # the friction on the gear is along +x in approach, -x in recess, with |f| = 0.2
        assert_allclose(f_gear[0], 0.2 if s < pair.pitch_point_m else -0.2, rtol=1e-12)
        # and it dissipates: the pinion surface slips relative to the gear surface along
        # the friction force on the gear (the gear is dragged along), both at their speeds
        w_p = OP.omega_pinion_rad_s
        w_g = w_p * rbp / rbg
        v_p = sense_p * w_p * np.array([-(c - fr["o_p"])[1], (c - fr["o_p"])[0]])
        v_g = sense_g * w_g * np.array([-(c - fr["o_g"])[1], (c - fr["o_g"])[0]])
        assert_allclose((v_p - v_g)[1], 0.0, atol=1e-12)  # no relative motion along the LOA
        assert (v_p - v_g)[0] * f_gear[0] > 0


def _support_forces(
    k: tuple[float, float, float, float], mean_xy: np.ndarray, pair: GearPair
) -> dict[str, float]:
    """Mean mesh force on the gear and on the pinion (k x means) in the t/r frame (N)."""
    fr = pitch_frame(pair)
    k_px, k_py, k_gx, k_gy = k
    x_p, y_p, x_g, y_g = mean_xy
    f_g = np.array([k_gx * x_g, k_gy * y_g])
    f_p = np.array([k_px * x_p, k_py * y_p])
    return {
        "gear_t": float(f_g @ fr["t"]),
        "gear_r": float(f_g @ fr["r"]),
        "pinion_t": float(f_p @ fr["t"]),
        "pinion_r": float(f_p @ fr["r"]),
    }


@pytest.mark.parametrize(
    ("pair", "friction", "mode"),
    [
        (SEED, 0.05, "pairs"),
        (SEED, 0.3, "pairs"),
        (SEED, 0.1, "single"),
        (SKEW, 0.05, "pairs"),
        (SKEW, 0.3, "pairs"),
    ],
)
def test_mean_forces_equal_the_bearing_reactions_steady_state(
    pair: GearPair, friction: float, mode: str
) -> None:
    params = LumpedParams(friction_coefficient=friction, friction_mode=mode)
    ss = steady_state(pair, OP, params)
    assert not ss.contact_loss
    h0 = ss.harmonics[:, 0].real  # exact period means of the DOFs (harmonic balance)
    k = (params.k_px_n_per_m, params.k_py_n_per_m, params.k_gx_n_per_m, params.k_gy_n_per_m)
    sup = _support_forces(k, h0[[0, 1, 3, 4]], pair)
    n = 8192
    m = ss.to_response(1, n).mesh_force_summary()
    # The support means are the n = 0 balance of the harmonic balance (exact algebra). The
    # force means are n-sample means of a force whose friction part jumps (by at most
    # 2 f max F_p) at no more than 8 phases a period: error <= 8 f max F_p / n (0.14 N at
    # f = 0.05, 0.9 N at f = 0.3). A wrong sign of F_f would move F_t by 2 |<F_f>| sin a and
    # F_r by 2 |<F_f>| cos a (seed pair f = 0.3: about 4 N and 11 N; skew pair: about 60 N).
    tol = 8 * friction * ss.max_mesh_force_n / n + 1e-6 * m["normal_mean"]
    assert_allclose(sup["gear_t"], m["tangential_mean"], atol=tol)
    assert_allclose(sup["gear_r"], m["radial_mean"], atol=tol)
    assert_allclose(sup["pinion_t"], -m["tangential_mean"], atol=tol)
    assert_allclose(sup["pinion_r"], -m["radial_mean"], atol=tol)
    # A second, power-based answer for F_t: the gear's torque balance T_g = <sum_j F_j
    # (r_bg - lambda_j f X_gj)> and r_g sin a = X_g at the pitch point give
    # <F_t> r_g - T_g = <sum_j f F_j |s_j - s_P|>, and the sliding loss is
    # T_p W_p - T_g W_g = (W_p + W_g) <sum_j f F_j |s_j - s_P|> (section 2 of docs/model.md), so
    # <F_t> = T_g / r_g + (T_p W_p - T_g W_g) / ((W_p + W_g) r_g).
    w_p = OP.omega_pinion_rad_s
    w_g = w_p * pair.teeth_pinion / pair.teeth_gear
    r_g = pair.pitch_radius_gear_m
    loss = ss.input_torque_nm * w_p - OP.load_torque_nm * w_g
    ft_power = OP.load_torque_nm / r_g + loss / ((w_p + w_g) * r_g)
    assert_allclose(m["tangential_mean"], ft_power, atol=tol)


def test_mean_forces_equal_the_bearing_reactions_time_response() -> None:
    # The same balance for the RK4 time response, without assuming a steady state: over any
    # window [t0, t1], int F_mesh,x dt = k int x dt + c (x(t1) - x(t0)) + m (x'(t1) - x'(t0)).
    # Start from the steady state (small transient), 30 mesh periods at 1024 samples each.
    # Trapezoid of the sampled force: its jumps (<= 2 f max F_p, <= 8 a period) give
    # <= 8 f max F_p / 1024 = 5 N at f = 0.3 on the skew pair; a wrong F_f sign is ~60 N.
    pair, f = SKEW, 0.3
    params = LumpedParams(friction_coefficient=f)
    ss = steady_state(pair, OP, params)
    f_m = ss.mesh_frequency_hz
    disp0, vel0, _ = ss.evaluate(np.array([0.0]))
    r = simulate(
        pair,
        OP,
        params,
        duration_s=30 / f_m,
        out_step_s=1 / (1024 * f_m),
        initial_displacement=disp0[:, 0],
        initial_velocity=vel0[:, 0],
    )
    sys_ = assemble(pair, params)
    t = r.t_s
    span = float(t[-1] - t[0])
    means = []
    for j in (0, 1, 3, 4):
        x, v = r.displacement[j], r.velocity[j]
        integral = sys_.stiffness[j] * np.trapezoid(x, t)
        integral += sys_.damping[j] * (x[-1] - x[0]) + sys_.mass[j] * (v[-1] - v[0])
        means.append(integral / span)
    fr = pitch_frame(pair)
    f_g = np.array([means[2], means[3]])
    f_p = np.array([means[0], means[1]])
    ft = np.trapezoid(r.tangential_force_n, t) / span
    frad = np.trapezoid(r.radial_force_n, t) / span
    tol = 8 * f * float(np.max(r.mesh_force_n)) / 1024
    assert_allclose(f_g @ fr["t"], ft, atol=tol)
    assert_allclose(f_g @ fr["r"], frad, atol=tol)
    assert_allclose(f_p @ fr["t"], -ft, atol=tol)
    assert_allclose(f_p @ fr["r"], -frad, atol=tol)
