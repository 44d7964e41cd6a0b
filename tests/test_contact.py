"""Tooth-contact model (models.contact) against geometry, statics, energy and the lumped model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gearbench.config import dumps_toml, loads_toml
from models import GearPair, OperatingPoint, ParameterError
from models.contact import ContactParams, hertz_stiffness, mean_forces, simulate_contact
from models.response import Response
from models.serde import from_dict, to_dict

SEED = GearPair()
SEED_OP = OperatingPoint(speed_rpm=800.0, load_torque_nm=165.0)
FRICTIONLESS = ContactParams(mu_static=0.0, mu_dynamic=0.0)


@pytest.fixture(scope="module")
def seed_run() -> Response:
    """0.12 s at the seed point with a 10 us output step (136 samples per mesh period)."""
    return simulate_contact(SEED, SEED_OP, duration_s=0.12, out_step_s=1e-5)


def test_hertz_constant_in_si_and_the_seeds_unit_slip() -> None:
    # Independent arithmetic: E* = E / (2 (1 - nu^2)), R = r1 r2 / (r1 + r2), K = 4/3 sqrt(R) E*.
    e_star = 210e9 / (2 * (1 - 0.29**2))
    r_pitch = 0.055 * 0.075 / 0.130
    assert_allclose(
        hertz_stiffness(SEED, "pitch_radii"), 4 / 3 * math.sqrt(r_pitch) * e_star, rtol=1e-12
    )
    assert_allclose(hertz_stiffness(SEED), 2.72e10, rtol=2e-3)  # planning note's 2.72e10
    rb = (0.055 * math.cos(math.radians(20)), 0.075 * math.cos(math.radians(20)))
    r_base = rb[0] * rb[1] / sum(rb)
    assert_allclose(
        hertz_stiffness(SEED, "base_radii"), 4 / 3 * math.sqrt(r_base) * e_star, rtol=1e-12
    )
    rho = (rb[0] * math.tan(math.radians(20)), rb[1] * math.tan(math.radians(20)))
    r_curv = rho[0] * rho[1] / sum(rho)
    assert_allclose(
        hertz_stiffness(SEED, "pitch_point_curvature"),
        4 / 3 * math.sqrt(r_curv) * e_star,
        rtol=1e-12,
    )
    # The seed's 8.667e8: pitch radii, nu = 0.3, N and mm (N/mm^1.5), times 1000 (wrong) instead
    # of 1000^1.5. Reproduced to the 4 digits it prints:
    e_star_mpa = 210e3 / (2 * (1 - 0.3**2))
    k_n_mm = 4 / 3 * math.sqrt(r_pitch * 1e3) * e_star_mpa
    assert_allclose(k_n_mm * 1e3, 8.667e8, rtol=1e-4)
    seed_pair_nu03 = GearPair(material=SEED.material.__class__(poisson_ratio=0.3))
    assert_allclose(hertz_stiffness(seed_pair_nu03), k_n_mm * 1e3**1.5, rtol=1e-12)


@pytest.mark.parametrize(
    "pair",
    [SEED, GearPair(module_m=3e-3, teeth_pinion=24, teeth_gear=37, face_width_m=0.03)],
    ids=["seed_55_75", "m3_24_37"],
)
def test_two_pair_fraction_is_contact_ratio_minus_one(pair: GearPair) -> None:
    r = simulate_contact(pair, SEED_OP, duration_s=0.08)
    frac = r.info["time_fraction_pairs"]
    # Acceptance: within 1 % of the mesh period. The windows are exact (steps split at entry and
    # exit), so only dynamic contact loss could move this; there is none at this load.
    assert abs(frac.get(2, 0.0) - (pair.contact_ratio - 1.0)) < 0.01
    assert abs(frac.get(1, 0.0) - (2.0 - pair.contact_ratio)) < 0.01
    assert set(np.unique(r.pairs_in_contact)) <= {1, 2}
    assert r.info["contact_loss_events"] == 0


def test_mean_tangential_force_equals_torque_balance(seed_run: Response) -> None:
    # Torque balance of the gear: mean F_t = T_g / r_g = 2200 N. With friction the contact is off
    # the pitch point, so F_t r_g differs from the gear torque by mean(mu F |s - s_P|), about
    # 0.4 % here; acceptance is 1 %. Frictionless it must hold to the integration accuracy.
    target = SEED_OP.load_torque_nm / SEED.pitch_radius_gear_m
    m = mean_forces(seed_run, 0.06)
    assert abs(m["tangential_mean"] / target - 1) < 0.01
    r0 = simulate_contact(SEED, SEED_OP, FRICTIONLESS, duration_s=0.12, out_step_s=1e-5)
    m0 = mean_forces(r0, 0.06)
    # 4 ms of transient left in a 60 ms window, damped but not zero: 0.1 % (measured 0.015 %).
    assert_allclose(m0["tangential_mean"], target, rtol=1e-3)
    assert_allclose(m0["normal_mean"], SEED_OP.load_torque_nm / SEED.base_radius_gear_m, rtol=1e-3)
    assert_allclose(m0["radial_mean"], target * math.tan(SEED.pressure_angle_rad), rtol=1e-3)
    # the sampled means at 10 us agree with the exact time means to 0.1 % as well
    s = r0.window(0.06, None).mesh_force_summary()
    assert_allclose(s["tangential_mean"], m0["tangential_mean"], rtol=1e-3)


@pytest.mark.parametrize(
    "case",
    ["seed", "seed_adams_velocities", "skew_18_90"],
)
def test_mean_forces_equal_the_bearing_reactions(seed_run: Response, case: str) -> None:
    # Independent of any F_t/F_r formula: integrating the x and y equations of motion of each
    # centre over a window [t0, t1] gives the mean mesh force on it,
    #   <F_mesh,x> = (k int x dt + c (x(t1) - x(t0)) + m (x'(t1) - x'(t0))) / (t1 - t0),
    # i.e. minus the mean bearing reaction (plus the inertia and damper terms, which vanish in
    # a periodic steady state but not over a finite window). Rotated into the tangential/radial
    # frame of the line of centres, built from the centre positions alone
    # (tests/test_lumped_forces.py::pitch_frame), it must equal mean_forces' F_t and F_r on the
    # gear and minus them on the pinion. mean_forces integrates the forces exactly; the
    # trapezoid of x at 10 us is the only quadrature here: measured <= 4e-4 N against a 2 us
    # output step, so 0.05 N leaves a margin of 100. A reversed friction term would move F_r
    # by 2 |<F_f>| cos a: 37 N at the seed point, 83 N with the ADAMS velocities, 95 N on
    # the 18/90 pair.
    from tests.test_lumped_forces import pitch_frame

    if case == "seed":
        pair, r = SEED, seed_run
    elif case == "seed_adams_velocities":
        pair = SEED
        prm = ContactParams(stiction_velocity_m_s=0.1, friction_velocity_m_s=1.0)
        r = simulate_contact(pair, SEED_OP, prm, duration_s=0.12, out_step_s=1e-5)
    else:
        pair = GearPair(teeth_pinion=18, teeth_gear=90)
        r = simulate_contact(pair, SEED_OP, duration_s=0.12, out_step_s=1e-5)
    t0 = 0.06
    m = mean_forces(r, t0)
    k0 = int(np.searchsorted(r.t_s, t0))
    t = r.t_s[k0:]
    span = float(t[-1] - t[0])
    kpx, kpy, kgx, kgy = r.info["support_stiffness_n_per_m"]
    zeta = r.info["support_damping_ratio"]
    mass = (pair.pinion_mass_kg, pair.pinion_mass_kg, pair.gear_mass_kg, pair.gear_mass_kg)
    force = []
    for j, k, mj in zip((0, 1, 3, 4), (kpx, kpy, kgx, kgy), mass, strict=True):
        x, v = r.displacement[j, k0:], r.velocity[j, k0:]
        c = 2.0 * zeta * math.sqrt(k * mj)
        force.append((k * np.trapezoid(x, t) + c * (x[-1] - x[0]) + mj * (v[-1] - v[0])) / span)
    fr = pitch_frame(pair)
    f_p, f_g = np.array(force[:2]), np.array(force[2:])
    assert_allclose(f_g @ fr["t"], m["tangential_mean"], atol=0.05)
    assert_allclose(f_g @ fr["r"], m["radial_mean"], atol=0.05)
    assert_allclose(f_p @ fr["t"], -m["tangential_mean"], atol=0.05)
    assert_allclose(f_p @ fr["r"], -m["radial_mean"], atol=0.05)


def _energy(r: Response, pair: GearPair, op: OperatingPoint) -> np.ndarray:
    """Kinetic + support + tooth elastic energy (J) at the output times, computed here."""
    d, v = r.displacement, r.velocity
    info = r.info
    kpx, kpy, kgx, kgy = info["support_stiffness_n_per_m"]
    k_c = info["contact_stiffness_n_per_m1_5"]
    prm: ContactParams = info["params"]
    rbp, rbg = pair.base_radius_pinion_m, pair.base_radius_gear_m
    w_p = op.omega_pinion_rad_s
    w_g = w_p * rbp / rbg
    ke = 0.5 * pair.pinion_mass_kg * (v[0] ** 2 + v[1] ** 2)
    ke += 0.5 * pair.gear_mass_kg * (v[3] ** 2 + v[4] ** 2)
    ke += 0.5 * pair.pinion_inertia_kg_m2 * (w_p + v[2]) ** 2
    ke += 0.5 * pair.gear_inertia_kg_m2 * (w_g + v[5]) ** 2
    pe = 0.5 * (kpx * d[0] ** 2 + kpy * d[1] ** 2 + kgx * d[3] ** 2 + kgy * d[4] ** 2)
    sa, se, pb = pair.path_start_m, pair.path_end_m, pair.base_pitch_m
    u = rbp * (w_p * r.t_s + d[2])
    a2 = 2 * pair.pressure_angle_rad
    ep = np.asarray(prm.pitch_error_pinion_m or [0.0])
    eg = np.asarray(prm.pitch_error_gear_m or [0.0])
    drive = d[1] + rbp * d[2] - d[4] - rbg * d[5]
    back = (d[0] - d[3]) * math.sin(a2) - (d[1] - d[4]) * math.cos(a2) - rbp * d[2] + rbg * d[5]
    uc = np.zeros_like(ke)
    for i in range(-3, int(u.max() / pb) + 4):
        s = u + sa - i * pb  # drive pair i, from T1
        on = (s >= sa) & (s <= se)
        pen = drive + ep[i % ep.size] - eg[i % eg.size]
        uc += np.where(on & (pen > 0), k_c * np.clip(pen, 0, None) ** 2.5 / 2.5, 0.0)
        sb = 2 * pair.pitch_point_m + pb / 2 - s  # back flank of the same pinion tooth
        on_b = (sb >= sa) & (sb <= se)
        pen_b = back - prm.backlash_m - ep[i % ep.size] + eg[(i + 1) % eg.size]
        uc += np.where(on_b & (pen_b > 0), k_c * np.clip(pen_b, 0, None) ** 2.5 / 2.5, 0.0)
    return ke + pe + uc


@pytest.mark.parametrize(
    ("op", "params"),
    [
        (SEED_OP, FRICTIONLESS),
        # rattle: no load, 60 um backlash, one pinion tooth 40 um ahead: drive and back impacts
        (
            OperatingPoint(800.0, 0.0),
            ContactParams(
                mu_static=0.0,
                mu_dynamic=0.0,
                backlash_m=60e-6,
                pitch_error_pinion_m=(40e-6,) + (0.0,) * 54,
            ),
        ),
        (SEED_OP, ContactParams()),  # with friction: its dissipation closes the balance too
    ],
    ids=["frictionless", "rattle_back_flanks", "friction"],
)
def test_energy_balance(op: OperatingPoint, params: ContactParams) -> None:
    # Output step 7 us, an odd fraction of the mesh period, so no sample sits on an entry/exit.
    r = simulate_contact(SEED, op, params, duration_s=0.05, out_step_s=7e-6)
    e = r.info["energy_j"]
    energy = _energy(r, SEED, op)
    budget = (
        e["work_input"]
        + e["work_load"]
        - e["dissipated_damping"]
        - e["dissipated_friction"]
        + e["work_window"]
    )
    lhs = energy - energy[0]
    scale = np.max(np.abs(e["work_window"])) + e["dissipated_damping"][-1]
    assert scale > 1e-3  # the balance is not trivially zero: energy does flow
    # RK4 at 2 us conserves to ~1e-9 relative; allow 1e-5 of the energy that flows.
    assert np.max(np.abs(lhs - budget)) < 1e-5 * scale
    assert np.all(np.diff(e["dissipated_damping"]) >= -1e-12)
    assert np.all(np.diff(e["dissipated_friction"]) >= -1e-12)
    if params.mu_dynamic == 0:
        assert e["dissipated_friction"][-1] == 0.0
    else:
        assert e["dissipated_friction"][-1] > 0.0
    if op.load_torque_nm == 0:
        assert r.info["back_flank_contact_time_s"] > 0  # the back flanks were exercised


def test_zero_load_no_contact_force_with_backlash_open() -> None:
    op0 = OperatingPoint(800.0, 0.0)
    j = 60e-6
    r = simulate_contact(SEED, op0, ContactParams(backlash_m=j), duration_s=0.02)
    # the gear starts mid-backlash at the nominal speed: nothing touches, exactly
    assert np.all(r.mesh_force_n == 0.0) and np.all(r.pair_forces_n == 0.0)
    assert np.all(r.pairs_in_contact == 0)
    assert np.all(np.ptp(r.displacement, axis=1) == 0.0)  # no motion (theta_g: the offset)
    assert_allclose(r.displacement[5, 0] * SEED.base_radius_gear_m, j / 2, rtol=1e-12)
    # pitch errors below half the backlash keep it open ...
    small = ContactParams(backlash_m=j, pitch_error_pinion_m=(0.45 * j,) + (0.0,) * 54)
    r = simulate_contact(SEED, op0, small, duration_s=0.02)
    assert np.all(r.total_force_n == 0.0)
    # ... one above it closes the drive flank once per pinion turn (75 ms): impacts
    big = ContactParams(backlash_m=j, pitch_error_pinion_m=(0.55 * j,) + (0.0,) * 54)
    r = simulate_contact(SEED, op0, big, duration_s=0.02)
    assert r.mesh_force_n.max() > 0.0


def test_results_converge_with_step_size() -> None:
    def run(h: float) -> np.ndarray:
        r = simulate_contact(SEED, SEED_OP, duration_s=0.04, out_step_s=1e-5, max_step_s=h)
        return np.concatenate(
            [r.displacement[[0, 1, 3, 4, 5]].ravel() * 1e6, r.mesh_force_n * 1e-3]
        )

    ref = run(0.5e-6)
    errs = [np.max(np.abs(run(h) - ref)) for h in (8e-6, 4e-6, 2e-6)]
    # errors in um and kN; RK4 is 4th order on the smooth segments between entries and exits
    assert errs[0] > errs[1] > errs[2]
    # at least 1.5th order over two halvings (measured 12.4x: the friction STEP and the load
    # switching are only C1, which caps RK4's 4th order)
    assert errs[0] / errs[2] > 8
    assert errs[2] < 1e-3  # 1 nm / 1 N at the default 2 us step


@pytest.mark.parametrize("tooth_stiffness", [None, 2.8e8])
def test_quasi_static_deflection_matches_hertz_in_series_with_tooth(
    tooth_stiffness: float | None,
) -> None:
    # 20 rpm: mesh at 18 Hz, far below the kHz contact modes; mid single-pair zone the pair
    # carries F_n = T_g / r_bg and pen = F/k_t + (F/K)^(2/3); mid double zone F/2 each.
    op = OperatingPoint(20.0, 165.0)
    # the load steps at pair entry/exit ring the supports whatever the speed: damp them hard
    prm = ContactParams(
        tooth_stiffness_n_per_m=tooth_stiffness,
        mu_static=0.0,
        mu_dynamic=0.0,
        support_damping_ratio=0.4,
    )
    f_m = SEED.mesh_frequency_hz(op.speed_rpm)
    r = simulate_contact(SEED, op, prm, duration_s=3 / f_m, out_step_s=1e-5, max_step_s=1e-5)
    k_c = hertz_stiffness(SEED)
    f_n = op.load_torque_nm / SEED.base_radius_gear_m
    eps = SEED.contact_ratio

    def pen(f: float) -> float:
        return (f / k_c) ** (2 / 3) + (0.0 if tooth_stiffness is None else f / tooth_stiffness)

    phase = (r.t_s * f_m) % 1.0
    period = (r.t_s * f_m) >= 2.0  # third period: the start transient has decayed
    single = period & (np.abs(phase - (eps - 1 + (2 - eps) / 2)) < 0.02)
    double = period & (np.abs(phase - (eps - 1) / 2) < 0.02)
    # 0.5 %: residual ringing of the entry shock and the slow mesh dynamics
    assert_allclose(r.transmission_error_m[single], pen(f_n), rtol=5e-3)
    assert_allclose(r.transmission_error_m[double], pen(f_n / 2), rtol=5e-3)
    assert_allclose(r.mesh_force_n[single], f_n, rtol=5e-3)


def test_torque_drive_holds_speed_and_matches_speed_drive() -> None:
    rs = simulate_contact(SEED, SEED_OP, duration_s=0.3)
    rt = simulate_contact(SEED, SEED_OP, ContactParams(drive="torque"), duration_s=0.3)
    ms, mt = mean_forces(rs, 0.15), mean_forces(rt, 0.15)
    for k in ms:  # same mean forces within 0.5 % (free pinion changes the dynamics only) ...
        assert_allclose(mt[k], ms[k], rtol=5e-3 if k != "radial_mean" else 2e-2)
    # ... except F_r, which carries the net friction force (measured 0.8 % apart)
    # input torque = output torque / efficiency in both; the governor supplies the loss
    assert_allclose(rt.info["input_torque_mean_nm"], rs.info["input_torque_mean_nm"], rtol=5e-3)
    assert rt.info["efficiency"] < 1.0
    # the vibratory pinion angle has no drift left: its mean over the steady window is ~0
    th = rt.window(0.15, None).displacement[2]
    assert abs(float(np.mean(th))) < 0.05 * float(np.ptp(th))


def test_response_shape_and_consistency(seed_run: Response) -> None:
    r = seed_run
    n = round(0.12 / 1e-5)
    assert r.model == "contact" and r.n_samples == n
    assert r.pair_forces_n.shape == (4, n)
    # without back-flank contact the drive rows add up to the mesh force
    assert_allclose(r.pair_forces_n[:2].sum(axis=0), r.mesh_force_n, rtol=1e-12)
    assert np.all(r.pair_forces_n >= 0)
    assert_allclose(np.hypot(r.tangential_force_n, r.radial_force_n), r.total_force_n, rtol=1e-12)
    # velocity is the derivative of displacement (central differences, 10 us << 1.36 ms)
    d, v = r.displacement, r.velocity
    dv = np.gradient(d[4], 1e-5)
    assert np.max(np.abs(dv[10:-10] - v[4, 10:-10])) < 0.05 * np.ptp(v[4])
    assert r.displacement[2].max() == 0.0  # kinematic pinion: no vibratory pinion angle


def test_mean_forces_match_lumped_model() -> None:
    from models.lumped import simulate

    lumped = simulate(SEED, SEED_OP, duration_s=0.4).window(0.2, None).mesh_force_summary()
    contact = mean_forces(simulate_contact(SEED, SEED_OP, duration_s=0.4), 0.2)
    # Acceptance (the seed's "within 1 %"): normal, tangential and total mean forces.
    for k in ("normal_mean", "tangential_mean", "total_mean"):
        assert abs(contact[k] / lumped[k] - 1) < 0.01, k
    # F_r carries the net friction force on the gear, F_f cos a, which differs between the
    # models: +2 N in the lumped preset (f = 0.05, nominal slip direction), -20 N here (mu_d =
    # 0.1, stiction near the pitch point, and the x vibration moves the slip reversal; see
    # docs/contact.md): 3 % (measured -2.74 %).
    assert abs(contact["radial_mean"] / lumped["radial_mean"] - 1) < 0.03


def test_params_round_trip_through_dict_and_toml() -> None:
    p = ContactParams(
        tooth_stiffness_n_per_m=2.8e8,
        pitch_error_gear_m=tuple(np.linspace(-5e-6, 5e-6, 75)),
        drive="torque",
        k_py_n_per_m=3e7,
    )
    assert from_dict(ContactParams, to_dict(p)) == p
    assert loads_toml(ContactParams, dumps_toml(p)) == p
    assert loads_toml(ContactParams, dumps_toml(ContactParams())) == ContactParams()


@pytest.mark.parametrize(
    ("kwargs", "names"),
    [
        ({"exponent": 0.5}, "exponent"),
        ({"mu_static": 0.05, "mu_dynamic": 0.1}, "mu_dynamic, mu_static"),
        ({"stiction_velocity_m_s": 0.2, "friction_velocity_m_s": 0.1}, "stiction_velocity_m_s"),
        ({"drive": "belt"}, "drive"),
        ({"backlash_m": -1e-6}, "backlash_m"),
        ({"hertz_radius": "tip"}, "hertz_radius"),
    ],
)
def test_bad_parameters_name_the_parameter(kwargs: dict[str, object], names: str) -> None:
    with pytest.raises(ParameterError, match=names):
        ContactParams(**kwargs)


def test_bad_run_arguments_raise() -> None:
    with pytest.raises(ParameterError, match="pitch_error_pinion_m must have 55"):
        simulate_contact(
            SEED, SEED_OP, ContactParams(pitch_error_pinion_m=(1e-6,)), duration_s=0.01
        )
    with pytest.raises(ParameterError, match="max_step_s"):
        simulate_contact(SEED, SEED_OP, duration_s=0.01, max_step_s=5e-4)
    with pytest.raises(ParameterError, match="start_s"):
        mean_forces(simulate_contact(SEED, SEED_OP, duration_s=0.01), 1.0)
