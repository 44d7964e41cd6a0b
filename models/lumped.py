"""The 6-DOF translational-rotational lumped-parameter model of a spur gear pair.

Degrees of freedom (``models.response.DOF_NAMES``): x_p, y_p, theta_p, x_g, y_g, theta_g.
y runs along the line of action (T1 -> T2), x is off the line of action (the friction
direction, from the pinion-centre side to the gear-centre side), theta is positive in each
gear's running sense. Internally the angles are replaced by u = r_b theta, so that
q = (x_p, y_p, u_p, x_g, y_g, u_g) and

    M q'' + C(t) q' + K(t) q = p,      delta = y_p + u_p - y_g - u_g,

    M = diag(m_p, m_p, I_p/r_bp^2, m_g, m_g, I_g/r_bg^2)
    K(t) = diag(k_px, k_py, 0, k_gx, k_gy, k_t/r_bg^2) + kw(t) d^T,   d = (0, 1, 1, 0, -1, -1)
    C(t) = diag(c_px, c_py, 0, c_gx, c_gy, c_t/r_bg^2) + cw(t) d^T
    p = (0, 0, T_p/r_bp, 0, 0, -T_g/r_bg)

with kw, cw from :mod:`models.mesh` (per-pair stiffness, friction direction and arm). T_g is
the load torque of the operating point; T_p is solved for, so that the mean rigid-body
acceleration is zero (the balanced input torque, which includes the friction loss).

The derivation, sign conventions and the comparison with the seed study's matrix are in
``docs/model.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np
from numba import njit
from numpy.typing import NDArray

from models.errors import ModelError, ParameterError, require
from models.geometry import GearPair, OperatingPoint
from models.mesh import (
    FRICTION_MODES,
    STIFFNESS_MODELS,
    iso6336_stiffness,
    mesh_coefficients,
    pack_kernel,
    sample_mesh,
)
from models.response import Response

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

D_VEC = np.array([0.0, 1.0, 1.0, 0.0, -1.0, -1.0])
"""delta = D_VEC . q: the mesh deflection along the line of action."""

StiffnessModel = Literal["harmonic", "rectangular", "rectangular_fourier", "iso6336"]
FrictionMode = Literal["pairs", "single"]

# Seed-bench support stiffnesses, fitted to seed Table 2 by ``models.calibration.calibrate``
# (see docs/model.md, "Calibration"); tests/test_lumped_modes.py reproduces them.
SEED_K_PX = 4.9018e7
SEED_K_PY = 2.1123e7
SEED_K_GX = 6.1611e7
SEED_K_GY = 4.2213e7


@dataclass(frozen=True)
class LumpedParams:
    """Parameters of the lumped model (SI). Defaults are the seed-bench preset.

    Parameters
    ----------
    mesh_stiffness_mean_n_per_m : float
        Mean mesh stiffness k_bar (N/m), > 0. Seed: 6e7. Not used by ``"iso6336"``.
    mesh_stiffness_amplitude_n_per_m : float
        Delta k of the harmonic model k_bar + Delta k cos(w_m t) (N/m), 0 <= Delta k < k_bar.
        Only the ``"harmonic"`` model uses it: the rectangular wave follows from the contact
        ratio (single pair k_bar/eps, double pair 2 k_bar/eps).
    stiffness_model : {"harmonic", "rectangular", "rectangular_fourier", "iso6336"}
        ``"rectangular_fourier"`` is the rectangular wave truncated to ``stiffness_harmonics``
        harmonics; ``"iso6336"`` is the rectangular wave with the ISO 6336-1 mean stiffness.
    stiffness_harmonics : int
        Harmonics kept by ``"rectangular_fourier"`` (>= 1).
    friction_coefficient : float
        Equivalent Coulomb friction coefficient f (-), 0 <= f < 0.5.
    friction_mode : {"pairs", "single"}
        ``"pairs"``: each pair in contact has its own lambda and arm; ``"single"``: one contact
        point carries the whole mesh force (the seed's formulation).
    k_px_n_per_m, k_py_n_per_m, k_gx_n_per_m, k_gy_n_per_m : float
        Support stiffnesses of pinion and gear centres in x and y (N/m), > 0.
    support_damping_ratio : float
        Damping ratio of each support (and of k_t) on its own body, 0 <= zeta < 1:
        c = 2 zeta sqrt(k m).
    mesh_damping_ratio : float
        c_m = 2 zeta_m sqrt(k_bar m_e), m_e = (J_p J_g)/(J_p + J_g), J = I/r_b^2.
    k_t_n_m_per_rad : float
        Torsional stiffness on the driven gear (N m/rad), >= 0; it enters K as k_t/r_bg^2.
        0 leaves the rigid-body rotation free (seed Table 2, mode 1 = 0 Hz).
    """

    mesh_stiffness_mean_n_per_m: float = 6e7
    mesh_stiffness_amplitude_n_per_m: float = 1e7
    stiffness_model: StiffnessModel = "harmonic"
    stiffness_harmonics: int = 5
    friction_coefficient: float = 0.05
    friction_mode: FrictionMode = "pairs"
    k_px_n_per_m: float = SEED_K_PX
    k_py_n_per_m: float = SEED_K_PY
    k_gx_n_per_m: float = SEED_K_GX
    k_gy_n_per_m: float = SEED_K_GY
    support_damping_ratio: float = 0.05
    mesh_damping_ratio: float = 0.05
    k_t_n_m_per_rad: float = 0.0

    def __post_init__(self) -> None:
        def finite(v: Any) -> bool:
            return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("stiffness_model", "friction_mode", "stiffness_harmonics"):
                continue
            require(finite(v), f.name, v, "a finite number")
        require(
            self.mesh_stiffness_mean_n_per_m > 0,
            "mesh_stiffness_mean_n_per_m",
            self.mesh_stiffness_mean_n_per_m,
            "> 0",
        )
        require(
            0 <= self.mesh_stiffness_amplitude_n_per_m < self.mesh_stiffness_mean_n_per_m,
            "mesh_stiffness_amplitude_n_per_m",
            self.mesh_stiffness_amplitude_n_per_m,
            f"in [0, mesh_stiffness_mean_n_per_m = {self.mesh_stiffness_mean_n_per_m:g})",
        )
        require(
            self.stiffness_model in STIFFNESS_MODELS,
            "stiffness_model",
            self.stiffness_model,
            "one of " + ", ".join(STIFFNESS_MODELS),
        )
        require(
            isinstance(self.stiffness_harmonics, int)
            and not isinstance(self.stiffness_harmonics, bool)
            and 1 <= self.stiffness_harmonics <= 200,
            "stiffness_harmonics",
            self.stiffness_harmonics,
            "an integer in 1..200",
        )
        require(
            0 <= self.friction_coefficient < 0.5,
            "friction_coefficient",
            self.friction_coefficient,
            "in [0, 0.5)",
        )
        require(
            self.friction_mode in FRICTION_MODES,
            "friction_mode",
            self.friction_mode,
            "one of " + ", ".join(FRICTION_MODES),
        )
        for name in ("k_px_n_per_m", "k_py_n_per_m", "k_gx_n_per_m", "k_gy_n_per_m"):
            require(getattr(self, name) > 0, name, getattr(self, name), "> 0")
        for name in ("support_damping_ratio", "mesh_damping_ratio"):
            require(0 <= getattr(self, name) < 1, name, getattr(self, name), "in [0, 1)")
        require(self.k_t_n_m_per_rad >= 0, "k_t_n_m_per_rad", self.k_t_n_m_per_rad, ">= 0")


def seed_bench_params() -> LumpedParams:
    """The seed-bench preset: seed k_m(t) = (6 + cos w_m t) 1e7 N/m, supports fitted to Table 2.

    The support stiffnesses are the least-squares fit (log frequency) of the undamped,
    frictionless natural frequencies to seed Table 2 (0/477/614/750/912/2025 Hz); modes 2-5 are
    reproduced within 0.2 %, the mesh mode is 4.4 % high (2115 Hz), which no support stiffness
    can fix with k_bar = 6e7 N/m and solid-disk inertias (``docs/model.md``). Friction 0.05 and
    5 % damping ratios are assumptions: the seed does not state them.
    """
    return LumpedParams()


# --------------------------------------------------------------------------------------------
# Assembled system
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class LumpedSystem:
    """The assembled model of one gear pair and parameter set (diagonal parts and mesh kernel).

    Attributes
    ----------
    mass, stiffness, damping : ndarray (6,)
        Diagonals of M (kg), of the support stiffness K_s (N/m) and damping C_s (N s/m) in the
        coordinates q = (x_p, y_p, u_p, x_g, y_g, u_g), u = r_b theta.
    kernel : ndarray
        Packed parameters of :func:`models.mesh.mesh_coefficients`.
    mean_mesh_stiffness_n_per_m, mesh_damping_n_s_per_m : float
        k_bar of the selected stiffness model and c_m.
    """

    pair: GearPair
    params: LumpedParams
    mass: FloatArray
    stiffness: FloatArray
    damping: FloatArray
    kernel: FloatArray
    mean_mesh_stiffness_n_per_m: float
    mesh_damping_n_s_per_m: float
    _grid: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def base_radii_m(self) -> tuple[float, float]:
        return self.pair.base_radius_pinion_m, self.pair.base_radius_gear_m

    @property
    def rigid_mode_free(self) -> bool:
        """True when k_t = 0: the pair can rotate as a rigid body (u_p = u_g)."""
        return self.params.k_t_n_m_per_rad == 0.0

    def mesh(self, phase: float | FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """kw (n, 6), cw (n, 6) and pairs in contact (n,) at mesh phases ``phase`` (cycles)."""
        ph = np.atleast_1d(np.asarray(phase, dtype=np.float64))
        kw, cw, pairs = sample_mesh(ph, self.kernel)
        return kw, cw, pairs

    def fourier(self, k_max: int) -> tuple[ComplexArray, ComplexArray]:
        """Fourier coefficients W_k, C_k (2 k_max + 1, 6) of kw and cw, k = -k_max..k_max.

        kw(phi) = sum_k W_k exp(2 pi i k phi). Computed once per system by an FFT of the
        kernel sampled at cell midpoints (at least 4096 per mesh period).
        """
        n_grid = max(4096, 1 << math.ceil(math.log2(8 * k_max + 8)))
        g = self._grid
        if g.get("n") != n_grid:
            phases = (np.arange(n_grid) + 0.5) / n_grid
            kw, cw, pairs = sample_mesh(phases, self.kernel)
            shift = np.exp(-1j * np.pi * np.fft.fftfreq(n_grid, 1.0 / n_grid) / n_grid)
            g.clear()
            g.update(
                n=n_grid,
                phases=phases,
                kw=kw,
                cw=cw,
                pairs=pairs,
                W=np.fft.fft(kw, axis=0) * shift[:, None] / n_grid,
                C=np.fft.fft(cw, axis=0) * shift[:, None] / n_grid,
            )
        idx = np.arange(-k_max, k_max + 1) % n_grid
        return g["W"][idx], g["C"][idx]

    def grid(self) -> dict[str, Any]:
        """The sampled kernel used by :meth:`fourier` (phases, kw, cw, pairs)."""
        if "n" not in self._grid:
            self.fourier(1)
        return self._grid

    def mean_stiffness_matrix(self) -> FloatArray:
        """K_s + <kw> d^T: the stiffness matrix averaged over one mesh period (6, 6)."""
        w0, _ = self.fourier(0)
        return np.diag(self.stiffness) + np.outer(w0[0].real, D_VEC)


def assemble(pair: GearPair, params: LumpedParams | None = None) -> LumpedSystem:
    """Build the :class:`LumpedSystem` of ``pair`` with ``params`` (default: seed bench)."""
    p = seed_bench_params() if params is None else params
    if not isinstance(p, LumpedParams):
        raise ParameterError(f"params must be a LumpedParams, got {type(p).__name__}")
    rbp, rbg = pair.base_radius_pinion_m, pair.base_radius_gear_m
    m_p, m_g = pair.pinion_mass_kg, pair.gear_mass_kg
    j_p, j_g = pair.pinion_inertia_kg_m2 / rbp**2, pair.gear_inertia_kg_m2 / rbg**2
    mass = np.array([m_p, m_p, j_p, m_g, m_g, j_g])
    kt = p.k_t_n_m_per_rad / rbg**2
    stiffness = np.array([p.k_px_n_per_m, p.k_py_n_per_m, 0.0, p.k_gx_n_per_m, p.k_gy_n_per_m, kt])
    damping = 2.0 * p.support_damping_ratio * np.sqrt(stiffness * mass)
    if p.stiffness_model == "iso6336":
        k_bar = iso6336_stiffness(pair).mean_n_per_m
    else:
        k_bar = p.mesh_stiffness_mean_n_per_m
    m_e = j_p * j_g / (j_p + j_g)
    c_m = 2.0 * p.mesh_damping_ratio * math.sqrt(k_bar * m_e)
    kernel = pack_kernel(
        pair,
        stiffness_model=p.stiffness_model,
        mean_n_per_m=k_bar,
        amplitude_n_per_m=p.mesh_stiffness_amplitude_n_per_m,
        n_fourier=p.stiffness_harmonics,
        mesh_damping_n_s_per_m=c_m,
        friction_coefficient=p.friction_coefficient,
        friction_mode=p.friction_mode,
    )
    return LumpedSystem(
        pair=pair,
        params=p,
        mass=mass,
        stiffness=stiffness,
        damping=damping,
        kernel=kernel,
        mean_mesh_stiffness_n_per_m=k_bar,
        mesh_damping_n_s_per_m=c_m,
    )


def _check_op(op: OperatingPoint) -> None:
    if not isinstance(op, OperatingPoint):
        raise ParameterError(f"op must be an OperatingPoint, got {type(op).__name__}")


def _forces(
    kw: FloatArray, cw: FloatArray, delta: FloatArray, delta_dot: FloatArray, alpha: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """F_p, F_f, F_t, F_r, F_total from kernel samples (n, 6) and delta, delta_dot (n,)."""
    fp = kw[:, 1] * delta + cw[:, 1] * delta_dot
    ff = kw[:, 0] * delta + cw[:, 0] * delta_dot
    ft = fp * math.cos(alpha) + ff * math.sin(alpha)
    fr = fp * math.sin(alpha) - ff * math.cos(alpha)
    return fp, ff, ft, fr, np.hypot(ft, fr)


# --------------------------------------------------------------------------------------------
# Periodic steady state: harmonic balance of the linear time-periodic system
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SteadyState:
    """Periodic steady state at one operating point (harmonic balance).

    Attributes
    ----------
    mesh_frequency_hz : float
        f_m (Hz); the response is periodic with 1/f_m.
    harmonics : ndarray of complex (6, n_harmonics + 1)
        q(t) = Re(sum_n harmonics[:, n] exp(i n 2 pi f_m t)) in the DOF order of
        ``models.response.DOF_NAMES`` (m, rad). ``|harmonics[:, n]|`` is the peak amplitude of
        harmonic n (one-sided); n = 0 is the mean (real). The mean of the angles is fixed by the
        gauge (zero mean rigid rotation when k_t = 0).
    mesh_force_harmonics : ndarray of complex (n_harmonics + 1,)
        F_p(t) in the same convention (N).
    contact_loss : bool
        F_p(t) <= 0 somewhere in the period: the linear model is invalid at this point.
    unstable : bool
        The largest Floquet multiplier exceeds 1 (parametric instability).
    speed_rpm, load_torque_nm : float
        The operating point.
    input_torque_nm : float
        Balanced pinion torque T_p (N m): zero mean rigid acceleration, friction loss included.
    min_mesh_force_n, max_mesh_force_n : float
        Extremes of F_p(t) over the period (N).
    floquet_multiplier : float
        Largest |Floquet multiplier| of the non-rigid motion (nan when not computed).
    """

    mesh_frequency_hz: float
    harmonics: ComplexArray
    mesh_force_harmonics: ComplexArray
    contact_loss: bool
    unstable: bool
    speed_rpm: float = math.nan
    load_torque_nm: float = math.nan
    input_torque_nm: float = math.nan
    min_mesh_force_n: float = math.nan
    max_mesh_force_n: float = math.nan
    floquet_multiplier: float = math.nan
    system: LumpedSystem | None = field(default=None, repr=False)

    @property
    def n_harmonics(self) -> int:
        return int(self.harmonics.shape[1] - 1)

    @property
    def omega_m_rad_s(self) -> float:
        return 2.0 * math.pi * self.mesh_frequency_hz

    def velocity_harmonics(self) -> ComplexArray:
        """i n w_m harmonics (m/s, rad/s)."""
        n = np.arange(self.n_harmonics + 1)
        return self.harmonics * (1j * n * self.omega_m_rad_s)

    def acceleration_harmonics(self) -> ComplexArray:
        """-(n w_m)^2 harmonics (m/s^2, rad/s^2), same convention as ``harmonics``."""
        n = np.arange(self.n_harmonics + 1)
        return self.harmonics * (-((n * self.omega_m_rad_s) ** 2))

    def evaluate(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Displacement, velocity and acceleration (6, n) at times ``t_s`` (s)."""
        t = np.asarray(t_s, dtype=np.float64)
        n = np.arange(self.n_harmonics + 1)
        e = np.exp(1j * self.omega_m_rad_s * np.outer(n, t))
        return (
            (self.harmonics @ e).real,
            (self.velocity_harmonics() @ e).real,
            (self.acceleration_harmonics() @ e).real,
        )

    def to_response(self, n_periods: int = 1, points_per_period: int = 64) -> Response:
        """The steady state sampled over ``n_periods`` mesh periods as a :class:`Response`."""
        require(
            isinstance(n_periods, int) and n_periods >= 1, "n_periods", n_periods, "an int >= 1"
        )
        require(
            isinstance(points_per_period, int) and points_per_period >= 2,
            "points_per_period",
            points_per_period,
            "an int >= 2",
        )
        if self.system is None:
            raise ModelError("to_response needs the SteadyState's system (built by steady_state)")
        sys_ = self.system
        n = n_periods * points_per_period
        t = np.arange(n) / (points_per_period * self.mesh_frequency_hz)
        disp, vel, acc = self.evaluate(t)
        rbp, rbg = sys_.base_radii_m
        r = np.array([1.0, 1.0, rbp, 1.0, 1.0, rbg])
        delta = D_VEC @ (disp * r[:, None])
        delta_dot = D_VEC @ (vel * r[:, None])
        kw, cw, pairs = sys_.mesh(self.mesh_frequency_hz * t)
        fp, _ff, ft, fr, ftot = _forces(kw, cw, delta, delta_dot, sys_.pair.pressure_angle_rad)
        pairs = np.where(fp > 0, pairs, 0)
        return Response(
            model="lumped",
            t_s=t,
            displacement=disp,
            velocity=vel,
            acceleration=acc,
            mesh_force_n=fp,
            tangential_force_n=ft,
            radial_force_n=fr,
            total_force_n=ftot,
            transmission_error_m=delta,
            pairs_in_contact=pairs.astype(np.int64),
            speed_rpm=self.speed_rpm,
            load_torque_nm=self.load_torque_nm,
            mesh_frequency_hz=self.mesh_frequency_hz,
            contact_loss=self.contact_loss,
            unstable=self.unstable,
            info={
                "method": "harmonic balance",
                "n_harmonics": self.n_harmonics,
                "input_torque_nm": self.input_torque_nm,
            },
        )

    def peak_to_peak(self, points_per_period: int = 512) -> dict[str, float]:
        """Peak-to-peak per DOF over one period (``x_p_um`` ..., ``theta_p_rad``)."""
        return self.to_response(1, points_per_period).peak_to_peak()


def _hb_solve(
    sys_: LumpedSystem, f_m: float, load_torque_nm: float, n_h: int
) -> tuple[ComplexArray, ComplexArray, float]:
    """Harmonic balance: (Q (2N+1, 6) two-sided in q coordinates, delta_n, T_p)."""
    w = 2.0 * math.pi * f_m
    W, C = sys_.fourier(2 * n_h)  # index k + 2N
    n = np.arange(-n_h, n_h + 1)
    nw = n * w
    h = (
        sys_.stiffness[None, :]
        - (nw**2)[:, None] * sys_.mass[None, :]
        + 1j * nw[:, None] * (sys_.damping[None, :])
    )
    h[n_h] = 1.0  # n = 0 row handled separately
    diff = n[:, None] - n[None, :] + 2 * n_h
    a = W[diff] + 1j * nw[None, :, None] * C[diff]  # (n, m, 6): W_{n-m} + i m w C_{n-m}
    b = np.einsum("nj,nmj->nm", D_VEC[None, :] / h, a)
    s = np.eye(2 * n_h + 1, dtype=np.complex128) + b
    rhs = np.zeros(2 * n_h + 1, dtype=np.complex128)
    rbp, rbg = sys_.base_radii_m
    # n = 0: the mean mesh moment on the gear balances the load (T_g = r_bg <sum F_j a_gj>;
    # the gear's k_t spring carries no mean torque), which closes the rigid null space.
    s[n_h] = a[n_h, :, 5]
    rhs[n_h] = -load_torque_nm / rbg
    try:
        delta = np.linalg.solve(s, rhs)
    except np.linalg.LinAlgError as exc:  # pragma: no cover - singular only for broken input
        raise ModelError(f"harmonic balance system is singular at f_m = {f_m:g} Hz") from exc
    g = np.einsum("nmj,m->nj", a, delta)
    q = -g / h
    t_p = float(rbp * g[n_h, 2].real)
    q0 = np.zeros(6, dtype=np.complex128)
    for j in (0, 1, 3, 4):
        q0[j] = -g[n_h, j].real / sys_.stiffness[j]
    dd = delta[n_h].real - q0[1].real + q0[4].real  # = u_p0 - u_g0
    # gauge: zero mean rigid rotation when it is free; the k_t spring carries no mean torque
    jp, jg = sys_.mass[2], sys_.mass[5]
    u_g0 = -jp * dd / (jp + jg) if sys_.rigid_mode_free else 0.0
    q0[5] = u_g0
    q0[2] = dd + u_g0
    q[n_h] = q0
    return q.astype(np.complex128), delta.astype(np.complex128), t_p


def _series_on_grid(two_sided: ComplexArray, n_grid: int) -> FloatArray:
    """Re sum_n c_n exp(2 pi i n phi_l) at the cell midpoints phi_l = (l + 1/2) / n_grid."""
    n_h = (two_sided.shape[0] - 1) // 2
    n = np.arange(-n_h, n_h + 1)
    spec = np.zeros(n_grid, dtype=np.complex128)
    spec[n % n_grid] = two_sided * np.exp(1j * np.pi * n / n_grid)
    out: FloatArray = np.fft.ifft(spec).real * n_grid
    return out


def steady_state(
    pair: GearPair,
    op: OperatingPoint,
    params: LumpedParams | None = None,
    *,
    n_harmonics: int = 32,
    check_stability: bool = True,
) -> SteadyState:
    """Periodic steady state of the lumped model at ``op`` by harmonic balance.

    The linear time-periodic system is expanded in ``n_harmonics`` mesh harmonics; because
    the time-varying part of K(t) and C(t) has rank one (kw d^T), the balance reduces to a
    (2N+1)-unknown system in the harmonics of delta. The rigid-body null space at n = 0 is
    closed by the torque balance of the gear, which yields the balanced input torque T_p.

    Parameters
    ----------
    pair : GearPair
        Gear geometry and masses.
    op : OperatingPoint
        Pinion speed (rpm) and load torque on the gear (N m).
    params : LumpedParams, optional
        Model parameters; default :func:`seed_bench_params`.
    n_harmonics : int
        N, the number of mesh harmonics kept (1..256).
    check_stability : bool
        Compute the Floquet multipliers (about 1 ms); if False, ``unstable`` is False and
        ``floquet_multiplier`` nan.

    Returns
    -------
    SteadyState
    """
    _check_op(op)
    require(
        isinstance(n_harmonics, int)
        and not isinstance(n_harmonics, bool)
        and 1 <= n_harmonics <= 256,
        "n_harmonics",
        n_harmonics,
        "an integer in 1..256",
    )
    sys_ = assemble(pair, params)
    return _steady_state(sys_, op, n_harmonics, check_stability)


def _steady_state(
    sys_: LumpedSystem, op: OperatingPoint, n_h: int, check_stability: bool
) -> SteadyState:
    pair = sys_.pair
    f_m = pair.mesh_frequency_hz(op.speed_rpm)
    q, delta, t_p = _hb_solve(sys_, f_m, op.load_torque_nm, n_h)
    rbp, rbg = sys_.base_radii_m
    r = np.array([1.0, 1.0, rbp, 1.0, 1.0, rbg])
    one = np.empty((6, n_h + 1), dtype=np.complex128)
    one[:, 0] = q[n_h].real
    one[:, 1:] = 2.0 * q[n_h + 1 :].T
    one /= r[:, None]
    # mesh force harmonics F_n = sum_m (W_{n-m} + i m w C_{n-m})[1] delta_m
    w = 2.0 * math.pi * f_m
    W, C = sys_.fourier(2 * n_h)
    n = np.arange(-n_h, n_h + 1)
    diff = n[:, None] - n[None, :] + 2 * n_h
    fa = W[diff, 1] + 1j * (n * w)[None, :] * C[diff, 1]
    f_two = fa @ delta
    f_one = np.empty(n_h + 1, dtype=np.complex128)
    f_one[0] = f_two[n_h].real
    f_one[1:] = 2.0 * f_two[n_h + 1 :]
    # F_p(t) on the kernel grid, from delta(t) (smooth) and the exact kernel samples
    g = sys_.grid()
    d_t = _series_on_grid(delta, g["n"])
    dd_t = _series_on_grid(1j * n * w * delta, g["n"])
    fp = g["kw"][:, 1] * d_t + g["cw"][:, 1] * dd_t
    mu = floquet_multiplier(sys_, f_m) if check_stability else math.nan
    return SteadyState(
        mesh_frequency_hz=f_m,
        harmonics=one,
        mesh_force_harmonics=f_one,
        contact_loss=bool(np.min(fp) <= 0.0),
        unstable=bool(mu > 1.0 + 1e-9) if check_stability else False,
        speed_rpm=op.speed_rpm,
        load_torque_nm=op.load_torque_nm,
        input_torque_nm=t_p,
        min_mesh_force_n=float(np.min(fp)),
        max_mesh_force_n=float(np.max(fp)),
        floquet_multiplier=mu,
        system=sys_,
    )


# --------------------------------------------------------------------------------------------
# Floquet stability (compiled monodromy matrix)
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def _homog_accel(
    phase: float,
    x: FloatArray,
    par: FloatArray,
    minv: FloatArray,
    ks: FloatArray,
    cs: FloatArray,
    kw: FloatArray,
    cw: FloatArray,
    out: FloatArray,
) -> None:
    """out (12, n) = d/dt of x (12, n) for the homogeneous system at ``phase``."""
    mesh_coefficients(phase, par, kw, cw)
    ncol = x.shape[1]
    for c in range(ncol):
        dl = x[1, c] + x[2, c] - x[4, c] - x[5, c]
        dd = x[7, c] + x[8, c] - x[10, c] - x[11, c]
        for j in range(6):
            out[j, c] = x[6 + j, c]
            out[6 + j, c] = minv[j] * (
                -cs[j] * x[6 + j, c] - ks[j] * x[j, c] - kw[j] * dl - cw[j] * dd
            )


@njit(cache=True)
def _monodromy(
    par: FloatArray,
    mass: FloatArray,
    ks: FloatArray,
    cs: FloatArray,
    f_m: float,
    n_steps: int,
    x0: FloatArray,
) -> FloatArray:
    """Propagate the columns of x0 (12, n) over one mesh period with RK4 (n_steps steps)."""
    minv = 1.0 / mass
    kw = np.zeros(6)
    cw = np.zeros(6)
    x = x0.copy()
    k1 = np.zeros_like(x)
    k2 = np.zeros_like(x)
    k3 = np.zeros_like(x)
    k4 = np.zeros_like(x)
    h = 1.0 / (f_m * n_steps)
    for i in range(n_steps):
        ph = i / n_steps
        phm = (i + 0.5) / n_steps
        ph1 = (i + 1.0) / n_steps
        _homog_accel(ph, x, par, minv, ks, cs, kw, cw, k1)
        _homog_accel(phm, x + 0.5 * h * k1, par, minv, ks, cs, kw, cw, k2)
        _homog_accel(phm, x + 0.5 * h * k2, par, minv, ks, cs, kw, cw, k3)
        _homog_accel(ph1, x + h * k3, par, minv, ks, cs, kw, cw, k4)
        x += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def max_natural_frequency_rad_s(sys_: LumpedSystem) -> float:
    """Upper estimate of the highest natural frequency (rad/s), for step-size choices."""
    kmax = float(np.max(np.abs(sys_.grid()["kw"][:, 1])))
    k = np.diag(sys_.stiffness) + kmax * np.outer(np.abs(D_VEC), np.abs(D_VEC))
    lam = np.linalg.eigvalsh(k / np.sqrt(np.outer(sys_.mass, sys_.mass)))
    return float(math.sqrt(max(float(lam[-1]), 0.0)))


def floquet_multipliers(sys_: LumpedSystem, f_m: float) -> ComplexArray:
    """Floquet multipliers of the non-rigid motion over one mesh period.

    With k_t = 0 the rigid rotation (u_p = u_g) is an invariant subspace with multipliers 1;
    it is factored out (coordinates x_p, y_p, u_p - u_g, x_g, y_g and their rates), so the
    10 multipliers returned belong to the elastic motion. With k_t > 0 all 12 are returned.
    """
    omega_max = max_natural_frequency_rad_s(sys_)
    n_steps = max(64, math.ceil(omega_max / f_m / 0.3))
    if sys_.rigid_mode_free:
        jp, jg = sys_.mass[2], sys_.mass[5]
        lift = np.zeros((12, 10))
        proj = np.zeros((10, 12))
        for blk in (0, 1):
            o, r = 6 * blk, 5 * blk
            for a in (0, 1, 3, 4):
                lift[o + a, r + a] = 1.0
                proj[r + a, o + a] = 1.0
            lift[o + 2, r + 2] = jg / (jp + jg)
            lift[o + 5, r + 2] = -jp / (jp + jg)
            proj[r + 2, o + 2] = 1.0
            proj[r + 2, o + 5] = -1.0
        phi = proj @ _monodromy(
            sys_.kernel, sys_.mass, sys_.stiffness, sys_.damping, f_m, n_steps, lift
        )
    else:
        phi = _monodromy(
            sys_.kernel, sys_.mass, sys_.stiffness, sys_.damping, f_m, n_steps, np.eye(12)
        )
    return np.asarray(np.linalg.eigvals(phi), dtype=np.complex128)


def floquet_multiplier(sys_: LumpedSystem, f_m: float) -> float:
    """Largest |Floquet multiplier| of the elastic motion (> 1: parametrically unstable)."""
    return float(np.max(np.abs(floquet_multipliers(sys_, f_m))))
