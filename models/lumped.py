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
SEED_K_PX = 4.8992e7
SEED_K_PY = 2.1130e7
SEED_K_GX = 6.1610e7
SEED_K_GY = 4.2225e7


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

    def __post_init__(self) -> None:
        # the last kernel grid used (not a field: results that hold the system stay small
        # when serialised); the grids themselves are memoised by _kernel_grid
        self._grid: dict[str, Any]
        object.__setattr__(self, "_grid", {})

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
            g.clear()
            g.update(_kernel_grid(self.kernel, n_grid))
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


_GRID_CACHE: dict[tuple[bytes, int], dict[str, Any]] = {}
_GRID_CACHE_SIZE = 64


def _kernel_grid(kernel: FloatArray, n_grid: int) -> dict[str, Any]:
    """Kernel sampled at n_grid cell midpoints and its FFT (memoised: pure in its inputs)."""
    key = (kernel.tobytes(), n_grid)
    hit = _GRID_CACHE.get(key)
    if hit is not None:
        return hit
    phases = (np.arange(n_grid) + 0.5) / n_grid
    kw, cw, pairs = sample_mesh(phases, kernel)
    shift = np.exp(-1j * np.pi * np.fft.fftfreq(n_grid, 1.0 / n_grid) / n_grid)
    g = {
        "n": n_grid,
        "phases": phases,
        "kw": kw,
        "cw": cw,
        "pairs": pairs,
        "W": np.fft.fft(kw, axis=0) * shift[:, None] / n_grid,
        "C": np.fft.fft(cw, axis=0) * shift[:, None] / n_grid,
    }
    for a in g.values():
        if isinstance(a, np.ndarray):
            a.flags.writeable = False
    if len(_GRID_CACHE) >= _GRID_CACHE_SIZE:
        _GRID_CACHE.pop(next(iter(_GRID_CACHE)))
    _GRID_CACHE[key] = g
    return g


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


def _pitch_frame_forces(
    fp: FloatArray, ff: FloatArray, alpha: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """F_t, F_r, F_total of the mesh force on the gear, F_p y + F_f x (N).

    F_f is the net friction force on the gear along +x, and x points from the pinion-centre
    side of the line of action to the gear-centre side, so in the (x, y) frame the centres are
    O_p = (-r_bp, 0), O_g = (r_bg, T1T2). The radial direction (line of centres, pinion to
    gear) is then r = (cos a, sin a) and the tangential one (perpendicular to it, the gear's
    running sense at the pitch point) t = (-sin a, cos a):

        F_t = F_p cos a - F_f sin a,      F_r = F_p sin a + F_f cos a.

    (The seed writes F_t = F_p cos a + F_f sin a, F_r = F_p sin a - F_f cos a: the same with
    its x pointing the other way, ``docs/model.md`` section 1.)
    """
    ca, sa = math.cos(alpha), math.sin(alpha)
    ft = fp * ca - ff * sa
    fr = fp * sa + ff * ca
    return ft, fr, np.hypot(ft, fr)


def _forces(
    kw: FloatArray, cw: FloatArray, delta: FloatArray, delta_dot: FloatArray, alpha: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """F_p, F_f, F_t, F_r, F_total from kernel samples (n, 6) and delta, delta_dot (n,)."""
    fp = kw[:, 1] * delta + cw[:, 1] * delta_dot
    ff = kw[:, 0] * delta + cw[:, 0] * delta_dot
    return (fp, ff, *_pitch_frame_forces(fp, ff, alpha))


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

    def to_pandas(self) -> Any:
        """One row per harmonic n: frequency, peak amplitude and phase per DOF and of F_p.

        Columns ``frequency_hz``, ``<dof>_amplitude`` (m or rad), ``<dof>_phase_rad``,
        ``mesh_force_amplitude_n``, ``mesh_force_phase_rad``; n = 0 holds the means.
        """
        import pandas as pd

        from models.response import DOF_NAMES

        n = np.arange(self.n_harmonics + 1)
        cols: dict[str, Any] = {"frequency_hz": n * self.mesh_frequency_hz}
        for i, name in enumerate(DOF_NAMES):
            cols[f"{name}_amplitude"] = np.abs(self.harmonics[i])
            cols[f"{name}_phase_rad"] = np.angle(self.harmonics[i])
        cols["mesh_force_amplitude_n"] = np.abs(self.mesh_force_harmonics)
        cols["mesh_force_phase_rad"] = np.angle(self.mesh_force_harmonics)
        return pd.DataFrame(cols, index=pd.Index(n, name="harmonic"))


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


# --------------------------------------------------------------------------------------------
# Time response: compiled fixed-step RK4
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def _accel(
    q: FloatArray,
    v: FloatArray,
    kw: FloatArray,
    cw: FloatArray,
    minv: FloatArray,
    ks: FloatArray,
    cs: FloatArray,
    p: FloatArray,
    out: FloatArray,
) -> None:
    dl = q[1] + q[2] - q[4] - q[5]
    dd = v[1] + v[2] - v[4] - v[5]
    for j in range(6):
        out[j] = minv[j] * (p[j] - cs[j] * v[j] - ks[j] * q[j] - kw[j] * dl - cw[j] * dd)


@njit(cache=True)
def _rk4_substep(
    q: FloatArray,
    v: FloatArray,
    h: float,
    kwc: FloatArray,
    minv: FloatArray,
    ks: FloatArray,
    cs: FloatArray,
    p: FloatArray,
    work: FloatArray,
) -> None:
    """One classical RK4 step of length h in place.

    ``kwc`` (6, 6) holds the kernel rows kw, cw at the start, middle and end of the step;
    ``work`` (8, 6) is scratch space.
    """
    kwa, cwa, kwm, cwm, kwb, cwb = kwc[0], kwc[1], kwc[2], kwc[3], kwc[4], kwc[5]
    a1, a2, a3, a4, qt, vt, v2, v3 = (
        work[0],
        work[1],
        work[2],
        work[3],
        work[4],
        work[5],
        work[6],
        work[7],
    )
    _accel(q, v, kwa, cwa, minv, ks, cs, p, a1)
    for j in range(6):
        qt[j] = q[j] + 0.5 * h * v[j]
        vt[j] = v[j] + 0.5 * h * a1[j]
        v2[j] = vt[j]
    _accel(qt, vt, kwm, cwm, minv, ks, cs, p, a2)
    for j in range(6):
        qt[j] = q[j] + 0.5 * h * v2[j]
        vt[j] = v[j] + 0.5 * h * a2[j]
        v3[j] = vt[j]
    _accel(qt, vt, kwm, cwm, minv, ks, cs, p, a3)
    for j in range(6):
        qt[j] = q[j] + h * v3[j]
        vt[j] = v[j] + h * a3[j]
    _accel(qt, vt, kwb, cwb, minv, ks, cs, p, a4)
    for j in range(6):
        q[j] += (h / 6.0) * (v[j] + 2.0 * v2[j] + 2.0 * v3[j] + vt[j])
        v[j] += (h / 6.0) * (a1[j] + 2.0 * a2[j] + 2.0 * a3[j] + a4[j])


_EDGE = 1e-9  # one-sided evaluation offset at a kernel discontinuity (mesh cycles)


@njit(cache=True)
def _next_jump(phase0: float, phase1: float, jumps: FloatArray) -> float:
    """The first discontinuity phase strictly inside (phase0, phase1), or -1."""
    best = -1.0
    for i in range(jumps.shape[0]):
        c = math.floor(phase0 - jumps[i]) + 1.0 + jumps[i]
        if c <= phase0 + _EDGE:
            c += 1.0
        if c < phase1 - _EDGE and (best < 0.0 or c < best):
            best = c
    return best


@njit(cache=True)
def _rk4_run(
    par: FloatArray,
    mass: FloatArray,
    ks: FloatArray,
    cs: FloatArray,
    p: FloatArray,
    f_m: float,
    dt: float,
    n_sub: int,
    n_out: int,
    q0: FloatArray,
    v0: FloatArray,
    jumps: FloatArray,
) -> tuple[
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    NDArray[np.int64],
    FloatArray,
    FloatArray,
    float,
]:
    """RK4 with step ``dt``; every ``n_sub`` steps one output sample (``n_out`` in all).

    A step that contains a discontinuity of the mesh kernel (pair entry/exit, pitch-point
    crossing; phases ``jumps``) is split there and each side uses one-sided kernel values,
    which keeps the fourth order of the scheme for the piecewise-smooth coefficients.

    Returns q, v, a (n_out, 6), F_p, F_f (n_out,), pairs (n_out,), at every internal step the
    mass-weighted rigid rotation z and its rate (for removing the rigid drift), and the least
    F_p over all internal steps and both sides of every kernel jump (the contact-loss test,
    which the output samples alone can miss).
    """
    minv = 1.0 / mass
    n_steps = n_sub * (n_out - 1)
    oq = np.empty((n_out, 6))
    ov = np.empty((n_out, 6))
    oa = np.empty((n_out, 6))
    ofp = np.empty(n_out)
    off = np.empty(n_out)
    opairs = np.empty(n_out, dtype=np.int64)
    zf = np.empty(n_steps + 1)
    zdf = np.empty(n_steps + 1)
    jw = mass[2] + mass[5]
    q = q0.copy()
    v = v0.copy()
    # kernel rows at the start (kwa, cwa), middle (kwm, cwm) and end (kwb, cwb) of a substep
    kwc = np.zeros((6, 6))
    kwa, cwa, kwm, cwm, kwb, cwb = kwc[0], kwc[1], kwc[2], kwc[3], kwc[4], kwc[5]
    work = np.zeros((8, 6))
    acc = np.zeros(6)
    n_act = mesh_coefficients(_EDGE, par, kwa, cwa)
    fp_min = kwa[1] * (q[1] + q[2] - q[4] - q[5]) + cwa[1] * (v[1] + v[2] - v[4] - v[5])
    k = 0
    for step in range(n_steps + 1):
        if step > 0:
            t1 = step * dt
            ta = (step - 1) * dt
            while True:
                # substeps up to each kernel jump inside the step, one-sided values at it
                pj = _next_jump(f_m * ta, f_m * t1, jumps)
                last = pj < 0.0
                tb = t1 if last else pj / f_m
                mesh_coefficients(0.5 * f_m * (ta + tb), par, kwm, cwm)
                if last:
                    n_act = mesh_coefficients(f_m * t1, par, kwb, cwb)
                else:
                    mesh_coefficients(pj - _EDGE, par, kwb, cwb)
                _rk4_substep(q, v, tb - ta, kwc, minv, ks, cs, p, work)
                dl = q[1] + q[2] - q[4] - q[5]
                dd = v[1] + v[2] - v[4] - v[5]
                fp_min = min(fp_min, kwb[1] * dl + cwb[1] * dd)
                if last:
                    break
                mesh_coefficients(pj + _EDGE, par, kwa, cwa)
                fp_min = min(fp_min, kwa[1] * dl + cwa[1] * dd)
                ta = tb
            for j in range(6):
                kwa[j] = kwb[j]
                cwa[j] = cwb[j]
        zf[step] = (mass[2] * q[2] + mass[5] * q[5]) / jw
        zdf[step] = (mass[2] * v[2] + mass[5] * v[5]) / jw
        if step % n_sub == 0:
            _accel(q, v, kwa, cwa, minv, ks, cs, p, acc)
            for j in range(6):
                oq[k, j] = q[j]
                ov[k, j] = v[j]
                oa[k, j] = acc[j]
            dl = q[1] + q[2] - q[4] - q[5]
            dd = v[1] + v[2] - v[4] - v[5]
            ofp[k] = kwa[1] * dl + cwa[1] * dd
            off[k] = kwa[0] * dl + cwa[0] * dd
            opairs[k] = n_act
            k += 1
    return oq, ov, oa, ofp, off, opairs, zf, zdf, fp_min


def kernel_discontinuities(sys_: LumpedSystem) -> FloatArray:
    """Mesh phases (cycles, in [0, 1)) where the kernel jumps: pair entry and exit, the
    pitch-point crossing and, for the single-contact friction mode, the contact wrap."""
    pair = sys_.pair
    eps = pair.contact_ratio
    sc = 0.5 * (pair.path_start_m + pair.path_end_m)
    ph = [0.5 - eps / 2.0, 0.5 + eps / 2.0, 0.5 + (pair.pitch_point_m - sc) / pair.base_pitch_m]
    if sys_.params.friction_mode == "single":
        ph.append(0.0)
    return np.unique(np.mod(np.array(ph), 1.0))


def _rigid_drift(
    t_out: FloatArray, t_fine: FloatArray, z: FloatArray, z_dot: FloatArray, period: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One-period moving mean of z and of its two derivatives at the times ``t_out``.

    zbar(t) = (1/T) int_{t-T}^{t} z, zbar' = (z(t) - z(t-T))/T, zbar'' = (z'(t) - z'(t-T))/T
    for t >= T; before that zbar continues linearly (C^1) from t = T.
    """
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (z[1:] + z[:-1]) * np.diff(t_fine))])
    tt = np.maximum(t_out, period)
    mean = (np.interp(tt, t_fine, cum) - np.interp(tt - period, t_fine, cum)) / period
    slope = (np.interp(tt, t_fine, z) - np.interp(tt - period, t_fine, z)) / period
    curv = (np.interp(tt, t_fine, z_dot) - np.interp(tt - period, t_fine, z_dot)) / period
    early = t_out < period
    mean[early] += (t_out[early] - period) * slope[early]
    curv[early] = 0.0
    return mean, slope, curv


MAX_RK4_STEPS = 30_000_000
"""Most RK4 steps one :func:`simulate` run may take (its fine-step drift record alone is
16 bytes a step, and the numba kernel makes about 1.5e6 steps/s on one core)."""


def simulate(
    pair: GearPair,
    op: OperatingPoint,
    params: LumpedParams | None = None,
    *,
    duration_s: float = 1.0,
    out_step_s: float = 1e-4,
    steps_per_period: int = 64,
    initial_displacement: FloatArray | None = None,
    initial_velocity: FloatArray | None = None,
) -> Response:
    """Time response of the lumped model by compiled fixed-step RK4.

    The run starts at rest in the mean deflected state (the harmonic-balance mean) with the
    balanced input torque T_p and the load torque T_g applied. The internal step is
    ``out_step_s / n`` with the smallest n that makes it <= 1/(f_m steps_per_period) and
    <= 0.5/omega_max (omega_max: highest natural frequency); outputs are every ``out_step_s``.

    Angles are the vibratory part: when the rigid rotation is free (k_t = 0) the one-period
    moving mean of the mass-weighted rotation z = (J_p u_p + J_g u_g)/(J_p + J_g), i.e. the
    rigid drift, is removed from both angles (and its rate and acceleration from theirs).

    Parameters
    ----------
    pair, op, params
        As for :func:`steady_state`.
    duration_s : float
        Simulated time (s), > 0; the response has round(duration_s / out_step_s) samples.
        At most :data:`MAX_RK4_STEPS` integration steps (a :class:`ParameterError` names the
        longest allowed duration).
    out_step_s : float
        Output sample interval (s), > 0.
    steps_per_period : int
        Minimum RK4 steps per mesh period (>= 8).
    initial_displacement, initial_velocity : ndarray (6,), optional
        Initial state in DOF units (m, rad; m/s, rad/s). Default: the harmonic-balance mean
        displacement and zero velocity.

    Returns
    -------
    models.response.Response
        With ``info`` = integrator, dt_s, n_steps, input_torque_nm; ``contact_loss`` where
        F_p <= 0 anywhere, ``unstable`` from the Floquet multipliers.
    """
    _check_op(op)
    require(math.isfinite(duration_s) and duration_s > 0, "duration_s", duration_s, "> 0 (seconds)")
    require(
        math.isfinite(out_step_s) and 0 < out_step_s <= duration_s / 2,
        "out_step_s",
        out_step_s,
        f"in (0, duration_s/2 = {duration_s / 2:g}] (seconds)",
    )
    require(
        isinstance(steps_per_period, int) and steps_per_period >= 8,
        "steps_per_period",
        steps_per_period,
        "an integer >= 8",
    )
    n_out = round(duration_s / out_step_s)
    require(n_out <= 50_000_000, "duration_s / out_step_s", n_out, "<= 5e7 output samples")
    sys_ = assemble(pair, params)
    ss = _steady_state(sys_, op, 32, True)
    f_m = ss.mesh_frequency_hz
    omega_max = max_natural_frequency_rad_s(sys_)
    dt_max = min(1.0 / (f_m * steps_per_period), 0.5 / omega_max)
    n_sub = max(1, math.ceil(out_step_s / dt_max * (1.0 - 1e-12)))
    dt = out_step_s / n_sub
    n_steps = n_sub * (n_out - 1)
    require(
        n_steps <= MAX_RK4_STEPS,
        "duration_s",
        duration_s,
        f"<= {MAX_RK4_STEPS * dt:.3g} s at {op.speed_rpm:g} rpm (at most {MAX_RK4_STEPS:.0e} RK4 "
        f"steps of {dt:.3g} s; this run needs {n_steps:.3g})",
    )
    rbp, rbg = sys_.base_radii_m
    p_vec = np.array([0.0, 0.0, ss.input_torque_nm / rbp, 0.0, 0.0, -op.load_torque_nm / rbg])
    r = np.array([1.0, 1.0, rbp, 1.0, 1.0, rbg])
    q0 = ss.harmonics[:, 0].real * r
    v0 = np.zeros(6)
    for name, given, target in (
        ("initial_displacement", initial_displacement, q0),
        ("initial_velocity", initial_velocity, v0),
    ):
        if given is not None:
            g0 = np.asarray(given, dtype=np.float64)
            require(
                g0.shape == (6,) and bool(np.all(np.isfinite(g0))),
                name,
                g0.tolist() if g0.size <= 12 else g0.shape,
                "6 finite values in the DOF order x_p, y_p, theta_p, x_g, y_g, theta_g",
            )
            target[:] = g0 * r
    q, v, a, fp, ff, pairs, zf, zdf, fp_min = _rk4_run(
        sys_.kernel,
        sys_.mass,
        sys_.stiffness,
        sys_.damping,
        p_vec,
        f_m,
        dt,
        n_sub,
        n_out,
        q0,
        v0,
        kernel_discontinuities(sys_),
    )
    t: FloatArray = np.arange(n_out, dtype=np.float64) * out_step_s
    q, v, a = q.T.copy(), v.T.copy(), a.T.copy()
    delta = D_VEC @ q
    if sys_.rigid_mode_free:
        t_fine: FloatArray = np.arange(zf.shape[0], dtype=np.float64) * dt
        period = 1.0 / f_m
        z_mean, zd_mean, zdd_mean = _rigid_drift(t, t_fine, zf, zdf, period)
        for j in (2, 5):
            q[j] -= z_mean
            v[j] -= zd_mean
            a[j] -= zdd_mean
    disp, vel, acc = q / r[:, None], v / r[:, None], a / r[:, None]
    ft, fr, ftot = _pitch_frame_forces(fp, ff, pair.pressure_angle_rad)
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
        pairs_in_contact=np.where(fp > 0, pairs, 0).astype(np.int64),
        speed_rpm=op.speed_rpm,
        load_torque_nm=op.load_torque_nm,
        mesh_frequency_hz=f_m,
        contact_loss=bool(min(fp_min, float(np.min(fp))) <= 0.0),
        unstable=ss.unstable,
        info={
            "integrator": "RK4 fixed step (numba)",
            "dt_s": dt,
            "n_steps": n_steps,
            "input_torque_nm": ss.input_torque_nm,
            "floquet_multiplier": ss.floquet_multiplier,
            "stiffness_model": sys_.params.stiffness_model,
            "friction_coefficient": sys_.params.friction_coefficient,
            "friction_mode": sys_.params.friction_mode,
        },
    )


# --------------------------------------------------------------------------------------------
# Modal analysis
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ModalResult:
    """Undamped natural frequencies and mode shapes of the period-averaged system.

    Attributes
    ----------
    natural_frequencies_hz : ndarray (6,)
        Ascending (Hz); the rigid rotation is 0 Hz when k_t = 0. With friction the averaged
        stiffness matrix is not symmetric; the frequencies are sqrt(Re lambda)/(2 pi) and
        ``max_imag_ratio`` says how far from real the eigenvalues lambda were.
    mode_shapes : ndarray (6, 6)
        Column i is mode i in the DOF order of ``DOF_NAMES`` (m, rad), scaled so that the
        largest component in line-of-action units (u = r_b theta) is +1.
    energy_fractions : ndarray (6, 6)
        Column i: the share of each DOF in the modal kinetic energy (sums to 1).
    dominant_dof : tuple of str
        Per mode, the DOF with the largest energy share; ``"rigid"`` for the rigid rotation.
    friction : bool
        Whether the friction terms were kept in the averaged stiffness matrix.
    max_imag_ratio : float
        max |Im lambda| / |lambda| over the elastic modes (0 without friction).
    """

    natural_frequencies_hz: FloatArray
    mode_shapes: FloatArray
    energy_fractions: FloatArray
    dominant_dof: tuple[str, ...]
    friction: bool
    max_imag_ratio: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: ``natural_frequencies_hz`` and ``modes`` (one entry per mode)."""
        from models.response import DOF_NAMES

        modes = []
        for i, f in enumerate(self.natural_frequencies_hz):
            modes.append(
                {
                    "index": i + 1,
                    "frequency_hz": float(f),
                    "dominant_dof": self.dominant_dof[i],
                    "shape": {n: float(self.mode_shapes[j, i]) for j, n in enumerate(DOF_NAMES)},
                    "energy_fraction": {
                        n: float(self.energy_fractions[j, i]) for j, n in enumerate(DOF_NAMES)
                    },
                }
            )
        return {
            "natural_frequencies_hz": [float(f) for f in self.natural_frequencies_hz],
            "friction": self.friction,
            "max_imag_ratio": self.max_imag_ratio,
            "modes": modes,
        }

    def to_pandas(self) -> Any:
        """One row per mode: frequency, dominant DOF, and the shape and energy per DOF."""
        import pandas as pd

        from models.response import DOF_NAMES

        rows = []
        for i, f in enumerate(self.natural_frequencies_hz):
            row: dict[str, Any] = {
                "mode": i + 1,
                "frequency_hz": float(f),
                "dominant_dof": self.dominant_dof[i],
            }
            for j, n in enumerate(DOF_NAMES):
                row[f"shape_{n}"] = float(self.mode_shapes[j, i])
                row[f"energy_{n}"] = float(self.energy_fractions[j, i])
            rows.append(row)
        return pd.DataFrame(rows).set_index("mode")


def modal_matrices(sys_: LumpedSystem, *, friction: bool) -> tuple[FloatArray, FloatArray]:
    """(M, K_bar) (6, 6) in q coordinates; without friction the mesh term is k_bar d d^T."""
    mass = np.diag(sys_.mass)
    if friction:
        return mass, sys_.mean_stiffness_matrix()
    w0, _ = sys_.fourier(0)
    k_bar = float(w0[0, 1].real)  # period mean of k_m(t)
    return mass, np.diag(sys_.stiffness) + k_bar * np.outer(D_VEC, D_VEC)


def _modes_from(mass: FloatArray, k: FloatArray, rigid_free: bool, friction: bool) -> ModalResult:
    from scipy.linalg import eig, eigh

    from models.response import DOF_NAMES

    m = np.diag(mass)
    if friction:
        lam_c, vec_c = eig(k, mass)
        order = np.argsort(lam_c.real)
        lam_c, vec_c = lam_c[order], vec_c[:, order]
        scale = np.maximum(np.abs(lam_c), 1e-300)
        elastic = np.abs(lam_c.real) > 1e-6 * float(np.max(np.abs(lam_c.real)))
        imag = float(np.max(np.abs(lam_c.imag[elastic]) / scale[elastic])) if elastic.any() else 0.0
        lam = lam_c.real
        # real representative of each (nearly real) eigenvector
        vec = np.empty((6, 6))
        for i in range(6):
            v = vec_c[:, i]
            v = v * np.exp(-1j * np.angle(v[np.argmax(np.abs(v))]))
            vec[:, i] = v.real
    else:
        lam, vec = eigh(k, mass)
        imag = 0.0
    lam = np.where(np.abs(lam) < 1e-9 * float(np.max(np.abs(lam))), 0.0, lam)
    freqs = np.sqrt(np.maximum(lam, 0.0)) / (2.0 * math.pi)
    shapes = vec / vec[np.argmax(np.abs(vec), axis=0), np.arange(6)]
    energy = m[:, None] * shapes**2
    energy /= energy.sum(axis=0, keepdims=True)
    dominant = []
    for i in range(6):
        if rigid_free and freqs[i] == 0.0:
            dominant.append("rigid")
        else:
            dominant.append(DOF_NAMES[int(np.argmax(energy[:, i]))])
    return ModalResult(
        natural_frequencies_hz=freqs,
        mode_shapes=shapes,
        energy_fractions=energy,
        dominant_dof=tuple(dominant),
        friction=friction,
        max_imag_ratio=imag,
    )


def modes(
    pair: GearPair, params: LumpedParams | None = None, *, friction: bool = False
) -> ModalResult:
    """Undamped natural frequencies and mode shapes (seed Table 2's eigenproblem).

    The time-varying mesh stiffness is replaced by its period mean, so K_bar = K_s +
    <kw> d^T. ``friction=False`` drops the friction terms (K_bar symmetric, M^-1 K_bar has
    real eigenvalues); ``friction=True`` keeps their period average (non-symmetric; the x
    frequencies do not change because x does not feed back into delta).

    Mode shapes are returned in DOF units (m, rad); see :class:`ModalResult`.
    """
    sys_ = assemble(pair, params)
    mass, k = modal_matrices(sys_, friction=friction)
    res = _modes_from(mass, k, sys_.rigid_mode_free, friction)
    rbp, rbg = sys_.base_radii_m
    r = np.array([1.0, 1.0, rbp, 1.0, 1.0, rbg])
    return ModalResult(
        natural_frequencies_hz=res.natural_frequencies_hz,
        mode_shapes=res.mode_shapes / r[:, None],
        energy_fractions=res.energy_fractions,
        dominant_dof=res.dominant_dof,
        friction=friction,
        max_imag_ratio=res.max_imag_ratio,
    )
