"""Speed from the mesh line: comb search, sub-bin refinement, steadiness, TSA refinement.

With a nominal speed the mesh line is searched within +-``speed_tolerance``; without one a
harmonic + sideband comb search (:func:`processing.mesh.comb_search`) runs over ``rpm_range``.
The candidate is refined by sub-bin line fits of every significant harmonic on every live
channel (weights ``h^2 A^2 / noise``). The per-segment ridge of the search band (the speed
track) tells whether the speed was steady.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gearbench_core.notices import Notice
from processing.analysis.lines import MeshPlan
from processing.errors import ProcessingError
from processing.mesh import comb_read_bins, comb_search, fit_line, refine_tone, snr_spectrum_db
from processing.spectra import Spectrum


def search_band(plan: MeshPlan, nominal_rpm: float | None) -> tuple[float, float]:
    """The mesh-frequency band searched (Hz), clipped to the alias-free band."""
    s = plan.settings
    zp = plan.teeth_pinion
    if nominal_rpm is not None:
        f_nom = zp * nominal_rpm / 60.0
        band = (f_nom * (1 - s.speed_tolerance), f_nom * (1 + s.speed_tolerance))
    else:
        band = (zp * s.rpm_range[0] / 60, zp * s.rpm_range[1] / 60)
    return band[0], min(band[1], plan.f_max_hz)


def estimate_mesh_frequency(
    plan: MeshPlan,
    spec: Spectrum,
    live: list[int],
    band: tuple[float, float],
    nominal_rpm: float | None,
    notices: list[Notice],
) -> tuple[float, str]:
    """Mesh frequency (Hz) and its source (``estimated`` or ``nominal``).

    Raises
    ------
    ProcessingError
        When the band lies above Nyquist, or no line is found and no nominal speed is known.
    """
    s = plan.settings
    fs2 = plan.fs_hz / 2
    lo, hi = band
    if lo >= fs2:
        raise ProcessingError(
            f"mesh frequency search band starts at {lo:.6g} Hz, above Nyquist ({fs2:g} Hz): "
            f"lower rpm_range ({s.rpm_range}) or record at a higher rate"
        )
    if lo >= hi:
        raise ProcessingError(
            f"mesh frequency search band {lo:.6g}-{hi:.6g} Hz is above the alias-free band "
            f"({s.alias_free_fraction:g} fs = {plan.f_max_hz:g} Hz)"
        )
    df = spec.resolution_hz
    comb: dict[str, Any] = {  # comb_search's arguments
        "f_lo": lo,
        "f_hi": hi,
        "f_max": plan.f_max_hz,
        "teeth_pinion": plan.teeth_pinion,
        "teeth_gear": plan.teeth_gear,
        "n_harmonics": s.n_harmonics,
    }
    try:
        # the SNR of the bins the search reads alone (the same numbers there, 5x less median
        # work); both raise ProcessingError for a band comb_search refuses
        need = comb_read_bins(spec.power.shape[-1], df, **comb)
        snr = sum(snr_spectrum_db(spec.power[i], only=need) for i in live)
        f0 = comb_search(np.asarray(snr), df, **comb)
    except ProcessingError:
        return _fallback(
            plan, nominal_rpm, "no line above the noise floor in the search band", notices
        )
    rates0 = plan.rates(f0)
    expected = plan.expected_lines(f0, rates0)
    num = den = 0.0
    for i in live:
        for h in range(1, s.n_harmonics + 1):
            if h * f0 > plan.f_max_hz:
                break
            noise = plan.noise(spec, i, h * f0, rates0, expected)
            fit = fit_line(
                spec.power[i], df, spec.nperseg, spec.window, h * f0,
                noise_power=noise, search_bins=1.5,
            )  # fmt: skip
            if fit.snr_db >= s.significance_db and noise > 0:
                w = h * h * fit.amplitude**2 / noise
                num += w * fit.frequency_hz / h
                den += w
    if den == 0:
        return _fallback(
            plan,
            nominal_rpm,
            f"the comb candidate {f0:.6g} Hz has no harmonic {s.significance_db:g} dB above "
            "the noise floor",
            notices,
        )
    return num / den, "estimated"


def _fallback(
    plan: MeshPlan, nominal_rpm: float | None, why: str, notices: list[Notice]
) -> tuple[float, str]:
    if nominal_rpm is None:
        raise ProcessingError(
            f"no mesh line found ({why}) and no nominal speed given: pass the speed (--rpm) "
            "or check the channels and teeth numbers"
        )
    f_nom = plan.teeth_pinion * nominal_rpm / 60.0
    notices.append(
        Notice(
            "mesh_line_not_found",
            f"mesh line not found ({why}); using the NOMINAL speed {nominal_rpm:g} rpm "
            f"(mesh {f_nom:.6g} Hz) for the line positions",
        )
    )
    return f_nom, "nominal"


def track_change(
    plan: MeshPlan, f_m: float, f_track: NDArray[np.float64], nperseg: int
) -> tuple[float, float, float] | None:
    """``(peak-to-peak, rms, fraction away)`` relative change of the speed track, or None.

    None when the speed is steady or the track is too short. Peak-picking jitter is well under
    a bin; a spread of several bins is a speed change. A track that leaves the +-3 % window
    around the mesh line in most segments (a run-up whose line sweeps away, issue 15) is a
    change too: its full range is returned and ``fraction away`` says how often it left.
    """
    if f_track.shape[-1] < 3:
        return None
    near = np.abs(f_track - f_m) < 0.03 * f_m
    if near.mean() < 0.5:
        vals = np.median(f_track, axis=0) if f_track.ndim > 1 else f_track
        return float(np.ptp(vals) / f_m), float(np.std(vals) / f_m), float(1 - near.mean())
    vals = f_track[near]
    rel = float(np.std(vals) / f_m)
    if np.ptp(vals) > 4 * plan.fs_hz / nperseg and rel > 1e-4:
        return float(np.ptp(vals) / f_m), rel, float(1 - near.mean())
    return None


def tsa_frequency(
    plan: MeshPlan,
    data: NDArray[np.float64],
    spec: Spectrum,
    live: list[int],
    f_m: float,
    notices: list[Notice],
) -> float:
    """Mesh frequency (Hz) refined on the TSA span (Hann DTFT maximum); NaN if no TSA."""
    s = plan.settings
    fs = plan.fs_hz
    if data.shape[1] == 0 or s.tsa_s == 0:
        return math.nan
    n = data.shape[1]
    slow_rev = n / fs * f_m / max(plan.teeth_pinion, plan.teeth_gear)
    if slow_rev < 2 * s.tsa_records:
        notices.append(
            Notice(
                "tsa_too_short",
                f"TSA span {n / fs:.3g} s holds too few revolutions for "
                f"{s.tsa_records} records: TSA indicators not computed",
            )
        )
        return math.nan
    k = round(f_m / spec.resolution_hz)
    best = max(live, key=lambda i: spec.power[i, k])
    f, _ = refine_tone(data[best], fs, f_m, window="hann", search_hz=fs / n)
    return f
