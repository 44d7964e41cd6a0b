"""ADAMS-style rigid-body tooth-contact model of a spur gear pair.

Both gears are rigid bodies on bearing supports (linear spring-dampers in x and y). The pinion is
driven at its nominal speed (``drive="speed"``, kinematic, like an ADAMS joint motion) or by an
input torque (``drive="torque"``); the gear is loaded by the torque of the operating point. The
teeth touch through the IMPACT contact law of ADAMS, one contact per tooth pair, on both flanks:

    F_i = max(0, K pen_i^n - STEP(pen_i, 0, 0, d, C_max) pen_i'),    n = 1.5,

with Coulomb friction mu(v_rel) F_i (ADAMS STEP blending between mu_s and mu_d, stiction and
friction transition velocities v_s, v_d) along the sliding direction.

Frame and coordinates (the same as :mod:`models.lumped`): y runs along the drive line of action
(LOA) from T1 (pinion base-circle tangent point) to T2, x is off the LOA, from the pinion-centre
side to the gear-centre side; theta is positive in each gear's running sense and is the
*vibratory* angle (the nominal rotation Omega t removed).

Tooth pairs. The pinion flank of drive pair i crosses the LOA at

    s_i = u + s_A - i p_b,     u = r_bp (Omega_p t + theta_p)        (m from T1)

(pair 0 enters the active path A at t = 0). Pair i is *on the path of contact* while
s_A <= s_i <= s_E; its penetration is

    pen_i = y_p + r_bp theta_p - y_g - r_bg theta_g + e_p[i mod z_p] - e_g[i mod z_g],

with e the per-tooth pitch errors (positive: the tooth is ahead in the running sense), so the
number of pairs in contact, and the contact ratio, follow from the geometry. The back (coast)
flank of pinion tooth i meets gear tooth i + 1 on the mirrored line of action (direction
n_b = (sin 2 alpha, -cos 2 alpha)) at s'_i = 2 s_P + p_b/2 - s_i from its tangent point, with

    pen'_i = n_b . (r_p - r_g) - r_bp theta_p + r_bg theta_g - j_bn - e_p[i] + e_g[i + 1]

where j_bn is the normal backlash. Both penetrations are first order in the centre displacements
(the same linearisation as the lumped model).

Integration is a fixed-step RK4 compiled with numba. The steps are split exactly at the instants
where a pair enters or leaves the path of contact (the right-hand side is discontinuous there),
and the potential energy a pair brings in or takes out at that instant is booked as
``work_window`` in the energy balance (``info["energy_j"]``). The derivation, the Hertz constant
and the comparison with the lumped model are in ``docs/contact.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numba import njit
from numpy.typing import NDArray

from models.errors import ParameterError, require
from models.geometry import GearPair, OperatingPoint
from models.response import Response

FloatArray = NDArray[np.float64]

DriveMode = Literal["speed", "torque"]
HertzRadius = Literal["pitch_radii", "base_radii", "pitch_point_curvature"]
DRIVE_MODES: tuple[str, ...] = ("speed", "torque")
HERTZ_RADII: tuple[str, ...] = ("pitch_radii", "base_radii", "pitch_point_curvature")

DEFAULT_MAX_STEP_S = 2e-6  # RK4 step unless told otherwise (s)
MAX_EVENTS = 512  # contact-loss intervals kept in ``info`` (the count and total are exact)


@dataclass(frozen=True)
class ContactParams:
    """Parameters of the tooth-contact model (SI).

    Parameters
    ----------
    contact_stiffness_n_per_m1_5 : float or None
        IMPACT stiffness K (N/m^1.5). ``None``: Hertz, K = (4/3) sqrt(R) E*, with
        1/E* = (1 - nu^2)/E + (1 - nu^2)/E (both gears of the pair's material) and R from
        ``hertz_radius`` (:func:`hertz_stiffness`). Seed pair, pitch radii: 2.72e10 N/m^1.5.
    hertz_radius : {"pitch_radii", "base_radii", "pitch_point_curvature"}
        Radii entering 1/R = 1/R_1 + 1/R_2: the seed's choice (pitch radii), the base radii the
        seed's text names, or the involute radii of curvature at the pitch point.
    exponent : float
        Force exponent n of the IMPACT law (-), 1 <= n <= 3; 1.5 for Hertz.
    tooth_stiffness_n_per_m : float or None
        Linear tooth-pair bending/foundation stiffness in series with Hertz (N/m); ``None``
        means rigid teeth (Hertz only, as in ADAMS). ISO 6336 gives c' b ~ 2.8e8 N/m.
    max_damping_n_s_per_m : float
        C_max of the IMPACT law (N s/m).
    full_damping_depth_m : float
        d, the penetration at which the damping reaches C_max (m).
    mu_static, mu_dynamic : float
        Static and dynamic friction coefficients (-); the seed uses 0.3 and 0.1.
    stiction_velocity_m_s, friction_velocity_m_s : float
        Stiction transition v_s and friction transition v_d (m/s), 0 < v_s < v_d. ADAMS/View's
        contact defaults (commonly cited) are 0.1 and 1.0 m/s; the seed pair's sliding speed
        (at most 0.78 m/s at 800 rpm) never reaches 1 m/s, so the load-weighted mean mu would
        be 0.170 instead of mu_d (``docs/contact.md``); the defaults here, 0.01 and 0.05 m/s,
        make mu = mu_d except within about 0.35 mm of the pitch point (mean mu 0.116).
    backlash_m : float
        Normal backlash j_bn along the line of action (m), >= 0. The back flanks touch when the
        gear runs ahead of the pinion by more than it.
    pitch_error_pinion_m, pitch_error_gear_m : tuple of float
        Per-tooth pitch errors along the line of action (m), one per tooth or empty (none).
        Tooth k of the pinion is the k-th to enter the mesh (tooth 0 at t = 0).
    k_px_n_per_m, k_py_n_per_m, k_gx_n_per_m, k_gy_n_per_m : float or None
        Support stiffnesses (N/m); ``None`` takes the lumped model's seed-bench preset
        (:func:`models.lumped.seed_bench_params`).
    support_damping_ratio : float or None
        Damping ratio zeta of each support, c = 2 zeta sqrt(k m) (-); ``None``: the preset's.
    drive : {"speed", "torque"}
        ``"speed"``: the pinion turns at exactly the operating speed (kinematic drive).
        ``"torque"``: the pinion is a free body driven by ``input_torque_nm`` plus a slow
        PI speed governor (a torsional spring-damper to the nominal angle, critically damped at
        ``governor_bandwidth_hz``), so the mean speed holds while the mesh dynamics are free.
    input_torque_nm : float or None
        Feed-forward input torque in torque drive (N m); ``None``: T_g r_bp / r_bg.
    governor_bandwidth_hz : float
        Bandwidth of the speed governor in torque drive (Hz), well below the mesh frequency.
    """

    contact_stiffness_n_per_m1_5: float | None = None
    hertz_radius: HertzRadius = "pitch_radii"
    exponent: float = 1.5
    tooth_stiffness_n_per_m: float | None = None
    max_damping_n_s_per_m: float = 5e4
    full_damping_depth_m: float = 1e-4
    mu_static: float = 0.3
    mu_dynamic: float = 0.1
    stiction_velocity_m_s: float = 0.01
    friction_velocity_m_s: float = 0.05
    backlash_m: float = 50e-6
    pitch_error_pinion_m: tuple[float, ...] = ()
    pitch_error_gear_m: tuple[float, ...] = ()
    k_px_n_per_m: float | None = None
    k_py_n_per_m: float | None = None
    k_gx_n_per_m: float | None = None
    k_gy_n_per_m: float | None = None
    support_damping_ratio: float | None = None
    drive: DriveMode = "speed"
    input_torque_nm: float | None = None
    governor_bandwidth_hz: float = 5.0

    def __post_init__(self) -> None:
        k = self.contact_stiffness_n_per_m1_5
        require(
            k is None or (math.isfinite(k) and k > 0),
            "contact_stiffness_n_per_m1_5",
            k,
            "> 0 or unset (Hertz)",
        )
        require(
            self.hertz_radius in HERTZ_RADII,
            "hertz_radius",
            self.hertz_radius,
            f"one of {', '.join(HERTZ_RADII)}",
        )
        require(1.0 <= self.exponent <= 3.0, "exponent", self.exponent, "in [1, 3]")
        kt = self.tooth_stiffness_n_per_m
        require(
            kt is None or (math.isfinite(kt) and kt > 0),
            "tooth_stiffness_n_per_m",
            kt,
            "> 0 or unset (rigid teeth)",
        )
        require(
            self.max_damping_n_s_per_m >= 0,
            "max_damping_n_s_per_m",
            self.max_damping_n_s_per_m,
            ">= 0",
        )
        require(
            self.full_damping_depth_m > 0, "full_damping_depth_m", self.full_damping_depth_m, "> 0"
        )
        require(
            0 <= self.mu_dynamic <= self.mu_static < 1,
            "mu_dynamic, mu_static",
            (self.mu_dynamic, self.mu_static),
            "0 <= mu_dynamic <= mu_static < 1",
        )
        require(
            0 < self.stiction_velocity_m_s < self.friction_velocity_m_s,
            "stiction_velocity_m_s, friction_velocity_m_s",
            (self.stiction_velocity_m_s, self.friction_velocity_m_s),
            "0 < v_s < v_d",
        )
        require(
            math.isfinite(self.backlash_m) and self.backlash_m >= 0,
            "backlash_m",
            self.backlash_m,
            ">= 0",
        )
        for name in ("pitch_error_pinion_m", "pitch_error_gear_m"):
            v = getattr(self, name)
            require(
                all(math.isfinite(e) and abs(e) < 1e-3 for e in v),
                name,
                v,
                "finite values below 1 mm",
            )
        for name in ("k_px_n_per_m", "k_py_n_per_m", "k_gx_n_per_m", "k_gy_n_per_m"):
            v = getattr(self, name)
            require(v is None or (math.isfinite(v) and v > 0), name, v, "> 0 or unset (preset)")
        z = self.support_damping_ratio
        require(z is None or 0 <= z < 1, "support_damping_ratio", z, "in [0, 1) or unset")
        require(self.drive in DRIVE_MODES, "drive", self.drive, f"one of {', '.join(DRIVE_MODES)}")
        t = self.input_torque_nm
        require(t is None or (math.isfinite(t) and t >= 0), "input_torque_nm", t, ">= 0 or unset")
        require(
            self.governor_bandwidth_hz > 0,
            "governor_bandwidth_hz",
            self.governor_bandwidth_hz,
            "> 0",
        )


# --------------------------------------------------------------------------------------------
# Hertz constant
# --------------------------------------------------------------------------------------------
def hertz_stiffness(pair: GearPair, radius: str = "pitch_radii") -> float:
    """Hertz contact constant K = (4/3) sqrt(R) E* of the pair (N/m^1.5), in SI.

    1/E* = 2 (1 - nu^2) / E (same material), 1/R = 1/R_1 + 1/R_2 with R_1, R_2 the pitch radii
    (the seed's evaluation), the base radii, or the involute radii of curvature at the pitch point
    (r_bp tan alpha, r_bg tan alpha). The seed's 8.667e8 is this formula with pitch radii and
    nu = 0.3 evaluated in N and mm (8.666e5 N/mm^1.5) and multiplied by 1000 instead of
    1000^1.5 = 31623 (``docs/contact.md``).
    """
    require(radius in HERTZ_RADII, "radius", radius, f"one of {', '.join(HERTZ_RADII)}")
    if radius == "pitch_radii":
        r1, r2 = pair.pitch_radius_pinion_m, pair.pitch_radius_gear_m
    elif radius == "base_radii":
        r1, r2 = pair.base_radius_pinion_m, pair.base_radius_gear_m
    else:
        r1, r2 = pair.contact_arms_m(pair.pitch_point_m)
    r_eq = r1 * r2 / (r1 + r2)
    e_star = 1.0 / (2.0 * (1.0 - pair.material.poisson_ratio**2) / pair.material.youngs_modulus_pa)
    return 4.0 / 3.0 * math.sqrt(r_eq) * e_star


# --------------------------------------------------------------------------------------------
# Packed kernel parameters
# --------------------------------------------------------------------------------------------
(
    P_RBP,
    P_RBG,
    P_LOA,
    P_SA,
    P_SE,
    P_PB,
    P_ALPHA,
    P_WP,
    P_WG,
    P_MP,
    P_MG,
    P_IP,
    P_IG,
    P_KPX,
    P_KPY,
    P_KGX,
    P_KGY,
    P_CPX,
    P_CPY,
    P_CGX,
    P_CGY,
    P_K,
    P_N,
    P_KT,
    P_D,
    P_CMAX,
    P_MUS,
    P_MUD,
    P_VS,
    P_VD,
    P_JBN,
    P_TG,
    P_DRIVE,
    P_TFF,
    P_KGOV,
    P_CGOV,
    P_SP,
    P_NPE,
    P_NGE,
    P_NSLOT,
    P_COS,
    P_SIN,
    P_COS2,
    P_SIN2,
    N_PAR,
) = range(45)

# state: x_p y_p th_p x_g y_g th_g, their rates, W_in W_load D_damp D_fric, then the time
# integrals of F_p, F_t, F_r, F_total (exact time means, free of output-sampling aliasing),
# and of sum |F_f,i| and sum F_i (the load-weighted mean friction coefficient)
N_STATE = 22
# per-evaluation summary: F_drive_sum, F_back_sum, F_t, F_r, n_loaded, T_drive, n_back_loaded,
# elastic energy stored in the pairs of the window
N_SUM = 8


@njit(cache=True)
def _step(x: float, x0: float, h0: float, x1: float, h1: float) -> float:
    """ADAMS STEP: cubic from (x0, h0) to (x1, h1), constant outside."""
    if x <= x0:
        return h0
    if x >= x1:
        return h1
    r = (x - x0) / (x1 - x0)
    return h0 + (h1 - h0) * r * r * (3.0 - 2.0 * r)


@njit(cache=True)
def _mu(v: float, mus: float, mud: float, vs: float, vd: float) -> float:
    """Signed ADAMS friction coefficient: same sign as the slip velocity v."""
    if v >= vd:
        return mud
    if v <= -vd:
        return -mud
    if -vs < v < vs:
        return _step(v, -vs, -mus, vs, mus)
    if v > 0.0:
        return _step(v, vs, mus, vd, mud)
    return -_step(-v, vs, mus, vd, mud)


@njit(cache=True)
def _elastic(pen: float, p: NDArray[np.float64]) -> tuple[float, float]:
    """Elastic force (N) and stored energy (J) of one pair at penetration ``pen`` > 0."""
    k = p[P_K]
    n = p[P_N]
    kt = p[P_KT]
    if kt <= 0.0:
        f = k * pen * math.sqrt(pen) if n == 1.5 else k * pen**n
        return f, f * pen / (n + 1.0)
    # series Hertz + linear tooth: pen = w + K w^n / kt, w the Hertz approach; h(w) convex
    a = k / kt
    w = min(pen, (pen / a) ** (1.0 / n))
    for _ in range(50):
        wn = w**n
        h = w + a * wn - pen
        dh = 1.0 + a * n * wn / w
        dw = h / dh
        w -= dw
        if dw <= 1e-15 * pen:
            break
    f = k * w**n
    return f, f * f / (2.0 * kt) + f * w / (n + 1.0)


@njit(cache=True)
def _window(u: float, p: NDArray[np.float64]) -> tuple[int, int, int, int]:
    """Index ranges [lo, hi] of drive and back pairs on the path of contact at roll ``u``."""
    sa = p[P_SA]
    se = p[P_SE]
    pb = p[P_PB]
    d_lo = math.ceil((u - (se - sa)) / pb)
    d_hi = math.floor(u / pb)
    # back flank of pinion tooth i at s' = 2 s_P + p_b / 2 - s_i, on the path when in [s_A, s_E]
    c = 2.0 * p[P_SP] + 0.5 * pb
    b_lo = math.ceil((u + sa - (c - sa)) / pb)
    b_hi = math.floor((u + sa - (c - se)) / pb)
    return d_lo, d_hi, b_lo, b_hi


@njit(cache=True)
def _next_event(u: float, p: NDArray[np.float64]) -> float:
    """Roll distance from ``u`` to the next entry or exit of a pair (m), > 0."""
    sa = p[P_SA]
    se = p[P_SE]
    pb = p[P_PB]
    c = 2.0 * p[P_SP] + 0.5 * pb
    best = pb
    for off in (0.0, se - sa, c - 2.0 * sa, c - sa - se):
        d = (off - u) % pb
        if d < 1e-12 * pb:
            d += pb
        best = min(best, d)
    return best


@njit(cache=True)
def _eval(
    t: float,
    z: NDArray[np.float64],
    p: NDArray[np.float64],
    ep: NDArray[np.float64],
    eg: NDArray[np.float64],
    win: NDArray[np.int64],
    dz: NDArray[np.float64],
    summ: NDArray[np.float64],
    pair_f: NDArray[np.float64],
) -> None:
    """Right-hand side dz/dt with the pair set ``win`` (d_lo, d_hi, b_lo, b_hi) held fixed."""
    rbp = p[P_RBP]
    rbg = p[P_RBG]
    loa = p[P_LOA]
    sa = p[P_SA]
    pb = p[P_PB]
    wp = p[P_WP] + z[8]
    wg = p[P_WG] + z[11]
    ca = p[P_COS]
    sna = p[P_SIN]
    c2 = p[P_COS2]
    s2 = p[P_SIN2]
    cmax = p[P_CMAX]
    dmax = p[P_D]
    kinematic = p[P_DRIVE] < 0.5
    npe = int(p[P_NPE])
    nge = int(p[P_NGE])
    nslot = int(p[P_NSLOT])
    u = rbp * (p[P_WP] * t + z[2])
    # resultant contact force on the gear (the pinion gets the opposite) and torques
    gx = 0.0
    gy = 0.0
    tau_p = 0.0
    tau_g = 0.0
    f_drive = 0.0
    f_back = 0.0
    ft = 0.0
    fr = 0.0
    n_loaded = 0
    n_back = 0
    d_damp = 0.0
    d_fric = 0.0
    f_abs = 0.0
    e_el = 0.0
    for r in range(pair_f.shape[0]):
        pair_f[r] = 0.0
    delta = z[1] + rbp * z[2] - z[4] - rbg * z[5]
    delta_dot = z[7] + rbp * z[8] - z[10] - rbg * z[11]
    for i in range(win[0], win[1] + 1):
        pen = delta
        if npe > 0:
            pen += ep[i % npe]
        if nge > 0:
            pen -= eg[i % nge]
        if pen <= 0.0:
            continue
        fe, ee = _elastic(pen, p)
        e_el += ee
        c = _step(pen, 0.0, 0.0, dmax, cmax)
        fn = fe + c * delta_dot
        if fn <= 0.0:
            d_damp -= fe * delta_dot
            continue
        d_damp += c * delta_dot * delta_dot
        s = u + sa - i * pb
        xp = s
        xg = loa - s
        # slip of the pinion surface relative to the gear surface along +x
        v_rel = (z[6] - z[9]) - wp * xp + wg * xg
        mu = _mu(v_rel, p[P_MUS], p[P_MUD], p[P_VS], p[P_VD])
        ff = mu * fn  # friction on the gear along +x
        d_fric += ff * v_rel
        f_abs += abs(ff)
        gx += ff
        gy += fn
        tau_p += -fn * rbp + ff * xp
        tau_g += fn * rbg - ff * xg
        f_drive += fn
        ft += fn * ca - ff * sna
        fr += fn * sna + ff * ca
        n_loaded += 1
        pair_f[i % nslot] += fn
    if win[3] >= win[2]:
        nbx = s2
        nby = -c2
        # back line: T1' = O1 + r_bp (cos 2a, sin 2a); sliding direction t_b = (cos 2a, sin 2a)
        dxy = (z[0] - z[3]) * nbx + (z[1] - z[4]) * nby
        dxy_dot = (z[6] - z[9]) * nbx + (z[7] - z[10]) * nby
        pen0 = dxy - rbp * z[2] + rbg * z[5] - p[P_JBN]
        pen0_dot = dxy_dot - rbp * z[8] + rbg * z[11]
        cpt = 2.0 * p[P_SP] + 0.5 * pb
        for i in range(win[2], win[3] + 1):
            pen = pen0
            if npe > 0:
                pen -= ep[i % npe]
            if nge > 0:
                pen += eg[(i + 1) % nge]
            if pen <= 0.0:
                continue
            fe, ee = _elastic(pen, p)
            e_el += ee
            c = _step(pen, 0.0, 0.0, dmax, cmax)
            fn = fe + c * pen0_dot
            if fn <= 0.0:
                d_damp -= fe * pen0_dot
                continue
            d_damp += c * pen0_dot * pen0_dot
            sb = cpt - (u + sa - i * pb)
            # contact point relative to O1 and O2 (O1 = (-r_bp, 0), O2 = (r_bg, T1T2))
            r1x = rbp * c2 + sb * nbx
            r1y = rbp * s2 + sb * nby
            r2x = r1x - rbp - rbg
            r2y = r1y - loa
            # surface velocities (omega_z: +w_p for the pinion, -w_g for the gear)
            vpx = z[6] - wp * r1y
            vpy = z[7] + wp * r1x
            vgx = z[9] + wg * r2y
            vgy = z[10] - wg * r2x
            v_rel = (vpx - vgx) * c2 + (vpy - vgy) * s2
            mu = _mu(v_rel, p[P_MUS], p[P_MUD], p[P_VS], p[P_VD])
            ff = mu * fn
            d_fric += ff * v_rel
            f_abs += abs(ff)
            fx = fn * nbx + ff * c2
            fy = fn * nby + ff * s2
            gx += fx
            gy += fy
            tau_p += -(r1x * fy - r1y * fx)
            tau_g += -(r2x * fy - r2y * fx)
            f_back += fn
            # tangential direction (-sin a, cos a), radial (cos a, sin a) at the pitch point
            ft += -fx * sna + fy * ca
            fr += fx * ca + fy * sna
            n_back += 1
            pair_f[nslot + i % nslot] += fn
    mp = p[P_MP]
    mg = p[P_MG]
    dz[0] = z[6]
    dz[1] = z[7]
    dz[3] = z[9]
    dz[4] = z[10]
    dz[5] = z[11]
    dz[6] = (-p[P_KPX] * z[0] - p[P_CPX] * z[6] - gx) / mp
    dz[7] = (-p[P_KPY] * z[1] - p[P_CPY] * z[7] - gy) / mp
    dz[9] = (-p[P_KGX] * z[3] - p[P_CGX] * z[9] + gx) / mg
    dz[10] = (-p[P_KGY] * z[4] - p[P_CGY] * z[10] + gy) / mg
    dz[11] = (tau_g - p[P_TG]) / p[P_IG]
    if kinematic:
        t_drive = -tau_p
        dz[2] = 0.0
        dz[8] = 0.0
    else:
        t_drive = p[P_TFF] - p[P_KGOV] * z[2] - p[P_CGOV] * z[8]
        dz[2] = z[8]
        dz[8] = (t_drive + tau_p) / p[P_IP]
    dz[12] = t_drive * wp
    dz[13] = -p[P_TG] * wg
    dz[14] = (
        d_damp
        + p[P_CPX] * z[6] * z[6]
        + p[P_CPY] * z[7] * z[7]
        + p[P_CGX] * z[9] * z[9]
        + p[P_CGY] * z[10] * z[10]
    )
    dz[15] = d_fric
    dz[16] = f_drive - f_back
    dz[17] = ft
    dz[18] = fr
    dz[19] = math.sqrt(ft * ft + fr * fr)
    dz[20] = f_abs
    dz[21] = f_drive + f_back
    summ[0] = f_drive
    summ[1] = f_back
    summ[2] = ft
    summ[3] = fr
    summ[4] = n_loaded + n_back
    summ[5] = t_drive
    summ[6] = n_back
    summ[7] = e_el


@njit(cache=True)
def _contact_energy(
    t: float,
    z: NDArray[np.float64],
    p: NDArray[np.float64],
    ep: NDArray[np.float64],
    eg: NDArray[np.float64],
    win: NDArray[np.int64],
    scratch: NDArray[np.float64],
    summ: NDArray[np.float64],
    pair_f: NDArray[np.float64],
) -> float:
    """Elastic energy stored in the pairs of ``win`` (J), from :func:`_eval` (scratch space)."""
    _eval(t, z, p, ep, eg, win, scratch, summ, pair_f)
    return summ[7]


@njit(cache=True)
def _set_window(u: float, p: NDArray[np.float64], win: NDArray[np.int64]) -> None:
    d_lo, d_hi, b_lo, b_hi = _window(u, p)
    win[0] = d_lo
    win[1] = d_hi
    win[2] = b_lo
    win[3] = b_hi


@njit(cache=True)
def _integrate(
    p: NDArray[np.float64],
    ep: NDArray[np.float64],
    eg: NDArray[np.float64],
    z0: NDArray[np.float64],
    n_out: int,
    out_step: float,
    max_step: float,
) -> tuple[
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.int64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
]:
    """RK4 with steps split at pair entry/exit; outputs at k * out_step, k < n_out."""
    nslot = int(p[P_NSLOT])
    states = np.empty((N_STATE, n_out))
    rates = np.empty((N_STATE, n_out))
    summ_out = np.empty((N_SUM, n_out))
    pair_out = np.empty((2 * nslot, n_out))
    pairs_out = np.empty(n_out, dtype=np.int64)
    hist = np.zeros(8)  # time with 0..7 pairs loaded (s)
    loss = np.zeros((MAX_EVENTS, 2))
    # stats: [work_window, n_loss_events, loss_time, back_contact_time, n_steps, min_drive_force]
    stats = np.zeros(6)
    stats[5] = np.inf
    counts = np.zeros(1, dtype=np.int64)
    wwin = np.empty(n_out)
    z = z0.copy()
    zt = np.empty(N_STATE)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    summ = np.empty(N_SUM)
    pf = np.empty(2 * nslot)
    win = np.zeros(4, dtype=np.int64)
    prev = np.zeros(4, dtype=np.int64)
    rbp = p[P_RBP]
    wp0 = p[P_WP]
    kinematic = p[P_DRIVE] < 0.5
    n_sub = max(1, math.ceil(out_step / max_step - 1e-9))
    h_nom = out_step / n_sub
    in_loss = False
    t_loss = 0.0
    t = 0.0
    _set_window(rbp * (wp0 * t + z[2]) + 1e-12 * p[P_PB], p, prev)
    for k in range(n_out):
        # output sample at t: window just to the right of t
        _set_window(rbp * (wp0 * t + z[2]) + 1e-12 * p[P_PB], p, win)
        _eval(t, z, p, ep, eg, win, k1, summ, pf)
        states[:, k] = z
        rates[:, k] = k1
        summ_out[:, k] = summ
        pair_out[:, k] = pf
        pairs_out[k] = int(summ[4])
        wwin[k] = stats[0]
        t_end = (k + 1) * out_step
        while t < t_end:
            h = min(h_nom, t_end - t)
            if t_end - t - h < 1e-6 * h_nom:
                h = t_end - t
            w_abs = wp0 + (0.0 if kinematic else z[8])
            u = rbp * (wp0 * t + z[2])
            if w_abs > 0.0:
                dt_e = _next_event(u, p) / (rbp * w_abs)
                if dt_e < h:
                    h = dt_e
            u_mid = rbp * (wp0 * (t + 0.5 * h) + z[2] + 0.5 * h * (0.0 if kinematic else z[8]))
            _set_window(u_mid, p, win)
            if win[0] != prev[0] or win[1] != prev[1] or win[2] != prev[2] or win[3] != prev[3]:
                stats[0] += _contact_energy(t, z, p, ep, eg, win, k2, summ, pf) - _contact_energy(
                    t, z, p, ep, eg, prev, k2, summ, pf
                )
                prev[:] = win
            _eval(t, z, p, ep, eg, win, k1, summ, pf)
            # bookkeeping at the step start (left-point rule)
            n_l = int(summ[4])
            hist[min(n_l, 7)] += h
            if summ[6] > 0:
                stats[3] += h
            if summ[0] < stats[5]:
                stats[5] = summ[0]
            if summ[0] <= 0.0:
                if not in_loss:
                    in_loss = True
                    t_loss = t
            elif in_loss:
                in_loss = False
                ne = int(stats[1])
                if ne < MAX_EVENTS:
                    loss[ne, 0] = t_loss
                    loss[ne, 1] = t
                stats[1] += 1
                stats[2] += t - t_loss
            for j in range(N_STATE):
                zt[j] = z[j] + 0.5 * h * k1[j]
            _eval(t + 0.5 * h, zt, p, ep, eg, win, k2, summ, pf)
            for j in range(N_STATE):
                zt[j] = z[j] + 0.5 * h * k2[j]
            _eval(t + 0.5 * h, zt, p, ep, eg, win, k3, summ, pf)
            for j in range(N_STATE):
                zt[j] = z[j] + h * k3[j]
            _eval(t + h, zt, p, ep, eg, win, k4, summ, pf)
            for j in range(N_STATE):
                z[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            t = t_end if h == t_end - t else t + h
            counts[0] += 1
    if in_loss:
        ne = int(stats[1])
        if ne < MAX_EVENTS:
            loss[ne, 0] = t_loss
            loss[ne, 1] = t
        stats[1] += 1
        stats[2] += t - t_loss
    stats[4] = counts[0]
    return states, rates, summ_out, pair_out, pairs_out, hist, loss, stats, wwin


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Resolved:
    """Parameters resolved against the pair and the lumped preset (SI)."""

    stiffness_n_per_m1_5: float
    supports_n_per_m: tuple[float, float, float, float]
    support_damping_ratio: float
    packed: FloatArray = field(repr=False)
    z0: FloatArray = field(repr=False)


def _resolve(pair: GearPair, op: OperatingPoint, prm: ContactParams) -> _Resolved:
    if prm.pitch_error_pinion_m and len(prm.pitch_error_pinion_m) != pair.teeth_pinion:
        raise ParameterError(
            f"pitch_error_pinion_m must have {pair.teeth_pinion} values (one per tooth) or none, "
            f"got {len(prm.pitch_error_pinion_m)}"
        )
    if prm.pitch_error_gear_m and len(prm.pitch_error_gear_m) != pair.teeth_gear:
        raise ParameterError(
            f"pitch_error_gear_m must have {pair.teeth_gear} values (one per tooth) or none, "
            f"got {len(prm.pitch_error_gear_m)}"
        )
    preset: Any = None
    if (
        None in (prm.k_px_n_per_m, prm.k_py_n_per_m, prm.k_gx_n_per_m, prm.k_gy_n_per_m)
        or prm.support_damping_ratio is None
    ):
        from models.lumped import seed_bench_params

        preset = seed_bench_params()

    def pick(v: float | None, name: str) -> float:
        return float(getattr(preset, name)) if v is None else float(v)

    ks = (
        pick(prm.k_px_n_per_m, "k_px_n_per_m"),
        pick(prm.k_py_n_per_m, "k_py_n_per_m"),
        pick(prm.k_gx_n_per_m, "k_gx_n_per_m"),
        pick(prm.k_gy_n_per_m, "k_gy_n_per_m"),
    )
    zeta = pick(prm.support_damping_ratio, "support_damping_ratio")
    k_c = (
        hertz_stiffness(pair, prm.hertz_radius)
        if prm.contact_stiffness_n_per_m1_5 is None
        else float(prm.contact_stiffness_n_per_m1_5)
    )
    m_p, m_g = pair.pinion_mass_kg, pair.gear_mass_kg
    i_p, i_g = pair.pinion_inertia_kg_m2, pair.gear_inertia_kg_m2
    rbp, rbg = pair.base_radius_pinion_m, pair.base_radius_gear_m
    w_p = op.omega_pinion_rad_s
    w_g = w_p * rbp / rbg
    p = np.zeros(N_PAR)
    p[P_RBP], p[P_RBG], p[P_LOA] = rbp, rbg, pair.line_of_action_length_m
    p[P_SA], p[P_SE], p[P_PB] = pair.path_start_m, pair.path_end_m, pair.base_pitch_m
    p[P_ALPHA], p[P_SP] = pair.pressure_angle_rad, pair.pitch_point_m
    p[P_COS], p[P_SIN] = math.cos(pair.pressure_angle_rad), math.sin(pair.pressure_angle_rad)
    p[P_COS2] = math.cos(2.0 * pair.pressure_angle_rad)
    p[P_SIN2] = math.sin(2.0 * pair.pressure_angle_rad)
    p[P_WP], p[P_WG] = w_p, w_g
    p[P_MP], p[P_MG], p[P_IP], p[P_IG] = m_p, m_g, i_p, i_g
    p[P_KPX], p[P_KPY], p[P_KGX], p[P_KGY] = ks
    p[P_CPX] = 2.0 * zeta * math.sqrt(ks[0] * m_p)
    p[P_CPY] = 2.0 * zeta * math.sqrt(ks[1] * m_p)
    p[P_CGX] = 2.0 * zeta * math.sqrt(ks[2] * m_g)
    p[P_CGY] = 2.0 * zeta * math.sqrt(ks[3] * m_g)
    p[P_K], p[P_N] = k_c, prm.exponent
    p[P_KT] = 0.0 if prm.tooth_stiffness_n_per_m is None else prm.tooth_stiffness_n_per_m
    p[P_D], p[P_CMAX] = prm.full_damping_depth_m, prm.max_damping_n_s_per_m
    p[P_MUS], p[P_MUD] = prm.mu_static, prm.mu_dynamic
    p[P_VS], p[P_VD] = prm.stiction_velocity_m_s, prm.friction_velocity_m_s
    p[P_JBN] = prm.backlash_m
    p[P_TG] = op.load_torque_nm
    p[P_DRIVE] = 0.0 if prm.drive == "speed" else 1.0
    p[P_TFF] = op.load_torque_nm * rbp / rbg if prm.input_torque_nm is None else prm.input_torque_nm
    i_eq = i_p + i_g * (rbp / rbg) ** 2
    w_c = 2.0 * math.pi * prm.governor_bandwidth_hz
    p[P_KGOV] = i_eq * w_c**2
    p[P_CGOV] = 2.0 * i_eq * w_c
    p[P_NPE] = len(prm.pitch_error_pinion_m)
    p[P_NGE] = len(prm.pitch_error_gear_m)
    p[P_NSLOT] = math.floor(pair.contact_ratio) + 1
    # Initial state: static equilibrium with the pairs in contact at t = 0 (frictionless).
    z0 = np.zeros(N_STATE)
    f_n = op.load_torque_nm / rbg
    if f_n > 0.0:
        d_lo, d_hi, _, _ = _window(1e-12 * pair.base_pitch_m, p)
        n0 = max(1, d_hi - d_lo + 1)
        f_pair = f_n / n0
        pen = (f_pair / k_c) ** (1.0 / prm.exponent)
        if prm.tooth_stiffness_n_per_m is not None:
            pen += f_pair / prm.tooth_stiffness_n_per_m
        z0[1] = -f_n / ks[1]
        z0[4] = f_n / ks[3]
        z0[5] = (z0[1] - z0[4] - pen) / rbg
    else:
        z0[5] = 0.5 * prm.backlash_m / rbg  # gear in the middle of the backlash
    return _Resolved(k_c, ks, zeta, p, z0)


def mean_forces(response: Response, start_s: float | None = None) -> dict[str, float]:
    """Exact time means (N) of F_p, F_t, F_r and F_total of a contact response from ``start_s``.

    The contact forces are impulsive at every pair entry and exit, so means over the output
    samples alias (at 1e-4 s and 800 rpm only 15 mesh phases are sampled: up to 0.5 % off);
    these means come from the time integrals the integrator carries along. Keys: ``normal_mean``
    (F_p), ``tangential_mean``, ``radial_mean``, ``total_mean``.
    """
    ints = response.info.get("force_integrals_n_s")
    if response.model != "contact" or ints is None:
        raise ParameterError(
            f"response must come from simulate_contact, got model {response.model!r}"
        )
    t = response.t_s
    k0 = 0 if start_s is None else int(np.searchsorted(t, start_s))
    require(k0 < t.shape[0] - 1, "start_s", start_s, f"< {t[-2]} (the last output time but one)")
    span = float(t[-1] - t[k0])
    return {
        f"{name}_mean": float(ints[key][-1] - ints[key][k0]) / span
        for name, key in (
            ("normal", "mesh"),
            ("tangential", "tangential"),
            ("radial", "radial"),
            ("total", "total"),
        )
    }


def _detrend_rigid(
    disp: FloatArray, vel: FloatArray, acc: FloatArray, ratio: float, n_avg: int, dt: float
) -> None:
    """Remove the slow rigid-body rotation (torque drive) from both angles, in place."""
    from scipy.ndimage import uniform_filter1d

    phi = uniform_filter1d(disp[2], size=max(1, n_avg), mode="nearest")
    dphi = np.gradient(phi, dt)
    ddphi = np.gradient(dphi, dt)
    for arr, corr in ((disp, phi), (vel, dphi), (acc, ddphi)):
        arr[2] -= corr
        arr[5] -= corr * ratio


def simulate_contact(
    pair: GearPair,
    op: OperatingPoint,
    params: ContactParams | None = None,
    *,
    duration_s: float = 1.0,
    out_step_s: float = 1e-4,
    max_step_s: float | None = None,
) -> Response:
    """Time response of the rigid-body tooth-contact model.

    Parameters
    ----------
    pair : GearPair
        Gear pair geometry and masses.
    op : OperatingPoint
        Pinion speed (rpm) and load torque on the gear (N m).
    params : ContactParams or None
        Contact, friction, support and drive parameters; ``None``: ``ContactParams()``.
    duration_s : float
        Simulated time (s); the output has ``round(duration_s / out_step_s)`` samples.
    out_step_s : float
        Output sample interval (s). The seed's run: 1 s at 1e-4 s.
    max_step_s : float or None
        Largest RK4 step (s); steps are also split at every pair entry and exit. ``None``:
        min(2e-6 s, out_step_s); 2e-6 s is about 1/680 of the mesh period at 800 rpm and
        0.05 rad of the highest contact mode.

    Returns
    -------
    Response
        ``model="contact"``; displacements (m, rad), velocities, accelerations per DOF;
        ``mesh_force_n`` = sum of drive-flank pair forces minus back-flank ones (N);
        F_t, F_r (projections of the total contact force on the gear on the tangent and the
        centre line at the pitch point) and F_total (N); ``pair_forces_n`` rows are named in
        ``info["pair_force_rows"]`` (drive pairs alternate between the drive rows, tooth k in
        row k mod n); ``pairs_in_contact`` counts loaded pairs. ``info`` holds the time
        fractions with 0, 1, 2 ... pairs loaded, the contact-loss intervals, the mean input
        torque, the efficiency and the energy balance.
    """
    prm = ContactParams() if params is None else params
    if not isinstance(prm, ContactParams):
        raise ParameterError(f"params must be a ContactParams, got {type(prm).__name__}")
    if not isinstance(op, OperatingPoint):
        raise ParameterError(f"op must be an OperatingPoint, got {type(op).__name__}")
    require(math.isfinite(out_step_s) and out_step_s > 0, "out_step_s", out_step_s, "> 0")
    require(
        math.isfinite(duration_s) and duration_s >= 2 * out_step_s,
        "duration_s",
        duration_s,
        f">= 2 out_step_s ({2 * out_step_s})",
    )
    if max_step_s is None:
        max_step_s = min(DEFAULT_MAX_STEP_S, out_step_s)
    require(
        math.isfinite(max_step_s) and 0 < max_step_s <= out_step_s,
        "max_step_s",
        max_step_s,
        f"in (0, out_step_s = {out_step_s}]",
    )
    f_m = pair.mesh_frequency_hz(op.speed_rpm)
    require(
        max_step_s <= 0.05 / f_m,
        "max_step_s",
        max_step_s,
        f"<= 1/20 of the mesh period ({0.05 / f_m:.3g} s)",
    )
    res = _resolve(pair, op, prm)
    n_out = round(duration_s / out_step_s)
    ep = np.asarray(prm.pitch_error_pinion_m or (0.0,), dtype=np.float64)
    eg = np.asarray(prm.pitch_error_gear_m or (0.0,), dtype=np.float64)
    states, rates, summ, pair_f, pairs, hist, loss, stats, wwin = _integrate(
        res.packed, ep, eg, res.z0, n_out, out_step_s, max_step_s
    )
    t = np.arange(n_out, dtype=np.float64) * out_step_s
    disp = np.ascontiguousarray(states[:6])
    vel = np.ascontiguousarray(states[6:12])
    acc = np.ascontiguousarray(rates[6:12])
    ratio = pair.base_radius_pinion_m / pair.base_radius_gear_m
    if prm.drive == "torque":
        _detrend_rigid(disp, vel, acc, ratio, round(1.0 / (f_m * out_step_s)), out_step_s)
    rbp, rbg = pair.base_radius_pinion_m, pair.base_radius_gear_m
    f_t, f_r = summ[2], summ[3]
    nslot = int(res.packed[P_NSLOT])
    total_time = float(hist.sum())
    n_ev = int(stats[1])
    # steady-state input torque and efficiency from the work integrals over the second half
    k0 = n_out // 2
    span = t[-1] - t[k0]
    w_in = float(states[12, -1] - states[12, k0])
    w_out = -float(states[13, -1] - states[13, k0])
    t_in = w_in / (op.omega_pinion_rad_s * span)
    info: dict[str, Any] = {
        "integrator": "RK4, fixed step, split at pair entry/exit (numba)",
        "max_step_s": max_step_s,
        "rk4_steps": int(stats[4]),
        "params": prm,
        "contact_stiffness_n_per_m1_5": res.stiffness_n_per_m1_5,
        "support_stiffness_n_per_m": res.supports_n_per_m,
        "support_damping_ratio": res.support_damping_ratio,
        "contact_ratio": pair.contact_ratio,
        "pair_force_rows": tuple(f"drive_{r}" for r in range(nslot))
        + tuple(f"back_{r}" for r in range(nslot)),
        "time_fraction_pairs": {
            n: float(hist[n] / total_time) for n in range(hist.shape[0]) if hist[n] > 0
        },
        "contact_loss_events": n_ev,
        "contact_loss_time_s": float(stats[2]),
        "contact_loss_intervals_s": [
            (float(a), float(b)) for a, b in loss[: min(n_ev, MAX_EVENTS)]
        ],
        "back_flank_contact_time_s": float(stats[3]),
        "min_drive_force_n": float(stats[5]),
        "input_torque_mean_nm": t_in,
        "efficiency": w_out / w_in if w_in > 0 else math.nan,
        # load-weighted mean |mu| over the steady window: sum |F_f,i| dt / sum F_i dt
        "mean_friction_coefficient": (
            float((states[20, -1] - states[20, k0]) / (states[21, -1] - states[21, k0]))
            if states[21, -1] > states[21, k0]
            else math.nan
        ),
        "steady_window_s": (float(t[k0]), float(t[-1])),
        # cumulative, at the output times (J): E(t) - E(0) = input + load - damping - friction
        # + window, E the kinetic, support-spring and pair elastic energy
        "energy_j": {
            "work_input": states[12].copy(),
            "work_load": states[13].copy(),
            "dissipated_damping": states[14].copy(),
            "dissipated_friction": states[15].copy(),
            "work_window": wwin,
        },
        # cumulative time integrals at the output times (N s), for exact time means
        "force_integrals_n_s": {
            "mesh": states[16].copy(),
            "tangential": states[17].copy(),
            "radial": states[18].copy(),
            "total": states[19].copy(),
        },
    }
    return Response(
        model="contact",
        t_s=t,
        displacement=disp,
        velocity=vel,
        acceleration=acc,
        mesh_force_n=summ[0] - summ[1],
        tangential_force_n=f_t.copy(),
        radial_force_n=f_r.copy(),
        total_force_n=np.hypot(f_t, f_r),
        transmission_error_m=disp[1] + rbp * disp[2] - disp[4] - rbg * disp[5],
        pairs_in_contact=pairs,
        speed_rpm=op.speed_rpm,
        load_torque_nm=op.load_torque_nm,
        mesh_frequency_hz=f_m,
        contact_loss=n_ev > 0 and op.load_torque_nm > 0,
        unstable=False,
        pair_forces_n=pair_f,
        info=info,
    )
