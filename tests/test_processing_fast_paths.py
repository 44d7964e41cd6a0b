"""The fast paths of the analysis against the direct computations they replace.

Each comparison is with an independent implementation (scipy's ``CubicSpline``, a full-length
DTFT sum, ``np.unwrap``, the one-line ``fit_line``, scipy's
bounded search), at tolerances set by double-precision
rounding of the quantities involved (stated per test).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import scipy.interpolate

from processing.condition import tsa_of_revolutions
from processing.mesh import (
    _centre_search,
    _scipy_centre,
    _ZoomedDTFT,
    comb_read_bins,
    comb_search,
    fit_line,
    fit_lines_fixed,
    refine_tone,
    snr_spectrum_db,
)
from processing.order_tracking import phase_deviation_cycles
from processing.orders import (
    UniformCubicSpline,
    angular_resample,
    resample_constant_rate,
    resample_uniform_angle,
    shaft_angle,
    tsa_constant_rate,
)
from processing.spectra import WindowName, amplitude_spectrum, get_window, window_kernel
from processing.speed_profile import _unit_phasors, _unwrap

FS = 8192.0


@pytest.mark.parametrize("n", [4, 5, 6, 9, 60, 20_000])
def test_uniform_spline_is_scipys_not_a_knot_spline(n: int, rng: np.random.Generator) -> None:
    y = rng.standard_normal((3, n))
    u = np.linspace(-0.7, n - 0.3, 4 * n + 3)  # inside, on knots and extrapolated at both ends
    ref = scipy.interpolate.CubicSpline(np.arange(n), y, axis=1)(u)
    got = UniformCubicSpline(y)(u)
    # unit-variance samples: rounding of a few operations per point, ~1e-15; 1e-12 is loose
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    assert UniformCubicSpline(y[0])(u).shape == u.shape  # 1-D in, 1-D out


def test_uniform_spline_reproduces_a_cubic_exactly() -> None:
    n = 50
    t = np.arange(n, dtype=np.float64)
    y = 0.3 * t**3 - 2 * t**2 + t - 4  # not-a-knot ends: a cubic is its own spline
    u = np.linspace(0, n - 1, 997)
    exact = 0.3 * u**3 - 2 * u**2 + u - 4
    np.testing.assert_allclose(UniformCubicSpline(y)(u), exact, rtol=1e-12, atol=1e-9)


def test_uniform_spline_refuses_too_few_samples() -> None:
    with pytest.raises(Exception, match=">= 4 samples"):
        UniformCubicSpline(np.ones(3))


def test_constant_rate_resampling_matches_the_angle_spline(rng: np.random.Generator) -> None:
    n, f_sh, p = 40_000, 733.3 / 55, 1024
    x = rng.standard_normal(n)
    fast = resample_constant_rate(x, FS, f_sh, samples_per_rev=p)
    theta = shaft_angle(f_sh, n, FS)
    slow = resample_uniform_angle(x, theta, p)
    assert fast.shape == slow.shape
    # the spline over theta (knots up to ~6e3 rad) rounds its local coordinate to ~1e-13 rad
    # (1e-11 of a knot spacing) and so differs from the same spline over sample index by up
    # to ~1e-10 for unit-variance samples (measured 1.3e-10): 1e-9 bounds that rounding
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(angular_resample(x, FS, f_sh, samples_per_rev=p), fast)


def test_constant_rate_tsa_equals_resampling_then_averaging(rng: np.random.Generator) -> None:
    n, f_sh, p = 30_000, 9.77, 1024
    x = rng.standard_normal((2, n))
    sig, recs, n_rev = tsa_constant_rate(
        UniformCubicSpline(x), FS, f_sh, samples_per_rev=p, n_records=4
    )
    rev = resample_constant_rate(x, FS, f_sh, samples_per_rev=p)
    for c in range(2):
        ref = tsa_of_revolutions(rev[c], 4, f_sh)
        assert n_rev == ref.n_revolutions
        # the same values summed in another order: rounding only
        np.testing.assert_allclose(sig[c], ref.signal, rtol=0, atol=1e-14)
        np.testing.assert_allclose(recs[c], ref.records, rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    ("n", "f_sh", "p", "nch"), [(30_000, 9.77, 1024, 2), (50_001, 3.1, 4096, 5)]
)
def test_compiled_constant_rate_tsa_is_bit_identical_to_numpy(
    rng: np.random.Generator, n: int, f_sh: float, p: int, nch: int
) -> None:
    """The compiled revolution sums (processing.tsa_kernel) are the numpy path's arithmetic in
    its order: averages and records equal to the last bit (pieces of one and of several
    revolutions, a remainder group, channels that do not fill a vector)."""
    x = 3.0 * rng.standard_normal((nch, n)) + 0.5
    spline = UniformCubicSpline(x)
    fast = tsa_constant_rate(spline, FS, f_sh, samples_per_rev=p, n_records=3)
    ref = tsa_constant_rate(spline, FS, f_sh, samples_per_rev=p, n_records=3, compiled=False)
    assert fast[2] == ref[2]
    assert np.array_equal(fast[0], ref[0]) and np.array_equal(fast[1], ref[1])


def test_zoomed_dtft_equals_the_direct_sum(rng: np.random.Generator) -> None:
    n = 40_000
    t = np.arange(n) / FS
    x = (np.cos(2 * np.pi * 733.3 * t) + rng.standard_normal(n)) * get_window("hann", n)
    width = FS / n
    dtft = _ZoomedDTFT(x, FS, 733.3, width)
    assert not dtft.direct
    for f in np.linspace(733.3 - width, 733.3 + width, 9):
        ref = np.dot(x, np.exp(-2j * np.pi * f * t))
        # the direct sum's own phase arguments (2 pi f t up to 2e4 rad) round to ~4e-12 rad:
        # agreement to 1e-10 relative is the limit of the reference, not of the series
        assert abs(dtft(f) - ref) <= 1e-10 * abs(ref)


def test_refine_tone_on_a_short_signal_uses_the_direct_sum(rng: np.random.Generator) -> None:
    n = 64
    t = np.arange(n) / FS
    x = np.cos(2 * np.pi * 1000.0 * t)
    assert _ZoomedDTFT(x, FS, 1000.0, 10 * FS / n).direct  # blocks under 16 samples
    f, a = refine_tone(x, FS, 1000.0 + 20.0)
    # 64 samples, one tone, no noise: the Hann DTFT peak sits within 1e-3 bin of the tone
    # (the image at -f pulls it by less than that)
    assert abs(f - 1000.0) < 1e-3 * FS / n
    assert a == pytest.approx(1.0, rel=1e-3)


def test_fixed_line_fits_at_once_equal_one_at_a_time(rng: np.random.Generator) -> None:
    n = 8192
    t = np.arange(4 * n) / FS
    x = np.cos(2 * np.pi * 733.3 * t) + 0.2 * np.cos(2 * np.pi * 746.6 * t)
    spec = amplitude_spectrum(x + 0.01 * rng.standard_normal(t.size), FS, nperseg=n)
    freqs = [0.3, 733.3, 746.6, 720.0, FS / 2 - 0.2]  # both ends of the spectrum included
    many = fit_lines_fixed(spec.power, spec.resolution_hz, n, "flattop", freqs, noise_power=1e-6)
    for f, got in zip(freqs, many, strict=True):
        one = fit_line(
            spec.power, spec.resolution_hz, n, "flattop", f, noise_power=1e-6, fit_frequency=False
        )
        assert got == one  # the same arithmetic: identical numbers


def test_unwrap_and_unit_phasors_match_numpy(rng: np.random.Generator) -> None:
    phase = np.cumsum(rng.uniform(-0.5, 0.5, 50_000)) + 3.0
    wrapped = np.angle(np.exp(1j * phase))
    np.testing.assert_allclose(_unwrap(wrapped), np.unwrap(wrapped), rtol=0, atol=1e-9)
    step = -2 * np.pi * 733.3 / FS
    k = np.arange(50_000)
    # the reference's argument step*k (up to 2.8e4 rad) rounds to ~4e-12 rad
    np.testing.assert_allclose(_unit_phasors(step, k.size), np.exp(1j * step * k), atol=1e-10)


def test_phase_deviation_is_the_least_squares_residual(rng: np.random.Generator) -> None:
    t = np.arange(20_000, dtype=np.float64)
    ph = 0.3 * t + 5.0 + 0.2 * np.sin(t / 900.0)
    b, a = np.polyfit(t, ph, 1)
    ref = np.max(np.abs(ph - (a + b * t))) / (2 * np.pi)
    # phases up to 6e3 rad: both fits round at ~1e-12 rad against a 0.03-cycle deviation
    assert phase_deviation_cycles(ph) == pytest.approx(ref, rel=1e-9)


def test_keep_freed_memory_can_be_switched_off(monkeypatch: pytest.MonkeyPatch) -> None:
    from gearbench.heap import keep_freed_memory

    monkeypatch.setenv("GEARBENCH_KEEP_FREED_MEMORY", "0")
    assert keep_freed_memory.__wrapped__() is False
    monkeypatch.delenv("GEARBENCH_KEEP_FREED_MEMORY")
    assert isinstance(keep_freed_memory.__wrapped__(), bool)  # True on glibc, False elsewhere


@pytest.mark.parametrize("window", ["flattop", "hann", "boxcar"])
def test_compiled_line_search_finds_scipys_centre(
    window: WindowName, rng: np.random.Generator
) -> None:
    """The compiled bounded Brent search against ``scipy.optimize.minimize_scalar``.

    Both run the same steps on the same misfit; the kernel's sines and exponentials may round
    differently in the last bit (C library against numpy's loops), so the centres may differ
    by rounding where two misfits tie: 1e-9 bin is 4 orders under the search's own tolerance
    (``CENTRE_XATOL``, 1e-5 bin), and far above the ~1e-13 bin seen.
    """
    for _ in range(40):
        n = int(rng.choice([1000, 4096, 32768]))
        n_bins = n // 2 + 1
        power = rng.exponential(1e-6, n_bins)
        f0 = rng.uniform(2.0, n_bins - 3.0)  # lines near both ends: bins leave the spectrum
        near = np.arange(max(0, int(f0) - 12), min(n_bins, int(f0) + 13))
        power[near] += rng.uniform(1e-4, 1.0) * window_kernel(window, n, near - f0) ** 2
        guess = f0 + rng.uniform(-0.3, 0.3)  # within the 3-bin fit of a Hann or a boxcar
        lo, hi = guess - 1.5, guess + 1.5
        got = _centre_search(power, window, n, 1e-6)(lo, hi)
        ref = _scipy_centre(power, window, n, 1e-6, lo, hi)
        assert abs(got - ref) < 1e-9
        if window != "boxcar":  # |sinc| over 3 bins has a mirror minimum: no truth test
            assert abs(got - f0) < 0.05  # it is the line (noise 1e-6 against >= 1e-4)


def test_fit_line_is_the_same_with_either_search(
    monkeypatch: pytest.MonkeyPatch, rng: np.random.Generator
) -> None:
    n = 8192
    t = np.arange(6 * n) / FS
    x = np.cos(2 * np.pi * 733.37 * t) + 0.01 * rng.standard_normal(t.size)
    spec = amplitude_spectrum(x, FS, nperseg=n)
    df = spec.resolution_hz
    fast = fit_line(spec.power, df, n, "flattop", 733.0, noise_power=1e-6, search_bins=1.5)
    monkeypatch.setenv("GEARBENCH_LINE_FIT", "scipy")
    ref = fit_line(spec.power, df, n, "flattop", 733.0, noise_power=1e-6, search_bins=1.5)
    # the centres agree to rounding (previous test); the fit at the centre is the same numpy
    assert fast.frequency_hz == pytest.approx(ref.frequency_hz, rel=1e-12)
    assert fast.amplitude == pytest.approx(ref.amplitude, rel=1e-9)
    assert abs(fast.frequency_hz - 733.37) < 1e-3  # the tone, to 1e-3 Hz (0.001 bin)


@pytest.mark.parametrize("band", [(700.0, 770.0), (40.0, 2000.0), (3000.0, 4090.0)])
def test_comb_search_on_the_bins_it_reads_equals_the_full_snr(
    band: tuple[float, float], rng: np.random.Generator
) -> None:
    """The median floor over the read bins' neighbourhoods alone: the same numbers there.

    A median is an exact selection, so the masked bins must be identical, and so must the
    search (its candidate and score) on the masked SNR; bands reaching both spectrum ends.
    """
    n_bins, df = 16385, 0.25
    power = rng.exponential(1.0, n_bins)
    power[rng.integers(0, n_bins, 60)] *= 1e3  # lines
    comb: dict[str, Any] = {"f_lo": band[0], "f_hi": band[1], "f_max": 4096.0, "teeth_pinion": 55}
    need = comb_read_bins(n_bins, df, teeth_gear=75, **comb)
    full = snr_spectrum_db(power)
    part = snr_spectrum_db(power, only=need)
    np.testing.assert_array_equal(part[need], full[need])
    assert np.all(part[~need] == 0.0)
    assert need.sum() < n_bins  # it is a subset
    assert comb_search(part, df, teeth_gear=75, **comb) == comb_search(
        full, df, teeth_gear=75, **comb
    )
