"""Waveform metrics, ISO zones, TSA and the gear condition indicators, order tracking."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from processing.condition import condition_indicators, fm4, normalized_moment, tsa
from processing.errors import ProcessingError
from processing.metrics import (
    MomentAccumulator,
    band_velocity_rms,
    iso_zone,
    waveform_metrics,
)
from processing.orders import order_spectrum, track_speed
from processing.spectra import amplitude_spectrum

FS = 8192.0


def test_block_wise_moments_equal_numpy(rng: np.random.Generator) -> None:
    x = rng.gamma(2.0, size=(2, 30_001)) + 5.0  # skewed, with a mean, to exercise merging
    acc = MomentAccumulator(2)
    for part in np.array_split(x, 13, axis=1):
        acc.update(part)
    for i in range(2):
        m = acc.metrics(i)
        # Pebay merges are exact algebra: agreement to float rounding (1e-10).
        assert m.rms == pytest.approx(np.sqrt(np.mean(x[i] ** 2)), rel=1e-10)
        assert m.kurtosis == pytest.approx(scipy.stats.kurtosis(x[i], fisher=False), rel=1e-10)
        assert m.peak_to_peak == pytest.approx(np.ptp(x[i]), rel=1e-12)
        assert m.peak == pytest.approx(np.abs(x[i]).max(), rel=1e-12)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n", [1, 1023, 1025, 200_003])
def test_compiled_block_moments_equal_numpy(rng: np.random.Generator, dtype: type, n: int) -> None:
    """processing.moments_kernel against numpy's two-pass sums (the form it replaced) on a
    non-contiguous view: the mean to 1e-13 relative, the deviations' power sums to 1e-13 of
    their scale (chunked sums round to ~(1024 + n / 1024) ulp at worst) plus the effect of the
    two means' own rounding."""
    from processing.moments_kernel import block_moments

    x = (rng.gamma(2.0, size=(3, n + 7)) * 1e-3 + 0.5).astype(dtype)[:, 7:]  # a view
    out = np.empty((4, 3))
    block_moments(x, True, out)
    mb = x.mean(axis=-1, dtype=np.float64)
    c = x - mb[:, None]
    np.testing.assert_allclose(out[0], mb, rtol=1e-13)
    for k in (2, 3, 4):
        ref = np.sum(c**k, axis=-1)
        # rounding relative to the sum of |c|^k, plus what a mean off by 1e-15 relative (both
        # means round) moves it by: k |dmean| sum |c|^(k-1) (the odd moment is the sensitive one)
        bound = 1e-13 * np.sum(np.abs(c) ** k, axis=-1)
        bound += k * 1e-15 * np.abs(mb) * np.sum(np.abs(c) ** (k - 1), axis=-1)
        assert np.all(np.abs(out[k - 1] - ref) <= bound), k
    block_moments(x, False, out)
    xd = x.astype(np.float64)
    raw = np.maximum(np.einsum("ij,ij->i", xd, xd) - n * mb * mb, 0.0)
    # the raw form cancels sum x^2 against n mean^2 (a mean 350 x the spread here): both round
    # to ~1e-13 of sum x^2 over 2e5 samples
    assert np.all(np.abs(out[1] - raw) <= 1e-12 * np.sum(xd * xd, axis=-1))
    assert np.all(out[2:] == 0.0)


def test_sine_metrics_are_analytic() -> None:
    t = np.arange(int(FS)) / FS
    m = waveform_metrics(2.0 * np.sin(2 * np.pi * 64 * t))
    # Whole periods sampled 128 per cycle: rms A/sqrt2, crest sqrt2, kurtosis 1.5 exactly.
    assert m.rms == pytest.approx(2 / math.sqrt(2), rel=1e-12)
    assert m.crest_factor == pytest.approx(math.sqrt(2), rel=1e-12)
    assert m.kurtosis == pytest.approx(1.5, rel=1e-12)
    assert m.peak_to_peak == pytest.approx(4.0, rel=1e-12)


def test_band_velocity_rms_of_a_tone() -> None:
    n = int(8 * FS)
    t = np.arange(n) / FS
    a, f = 5.0, 200.3
    spec = amplitude_spectrum(a * np.cos(2 * np.pi * f * t), FS, window="hann", nperseg=32768)
    v = band_velocity_rms(spec.freqs_hz, spec.psd, (10.0, 1000.0))
    # v_rms = a / (w sqrt 2); the PSD sum over the Hann main lobe keeps the power (0.1 %),
    # the 1/w^2 weighting across the 4-bin lobe adds < 0.01 %.
    assert float(v) == pytest.approx(a / (2 * np.pi * f) / math.sqrt(2), rel=1e-3)
    # A tone outside the band contributes nothing.
    spec2 = amplitude_spectrum(np.cos(2 * np.pi * 2000.0 * t), FS, window="hann", nperseg=32768)
    assert float(band_velocity_rms(spec2.freqs_hz, spec2.psd, (10.0, 1000.0))) < 1e-9


def test_iso_zones_follow_the_class_limits() -> None:
    assert [iso_zone(v, "I") for v in (0.5, 0.71, 1.0, 2.0, 5.0)] == ["A", "A", "B", "C", "D"]
    assert [iso_zone(v, "IV") for v in (2.8, 7.0, 17.9, 18.1)] == ["A", "B", "C", "D"]
    with pytest.raises(ProcessingError, match="machine_class"):
        iso_zone(1.0, "V")  # type: ignore[arg-type]


def test_fm4_of_gaussian_noise_is_3(rng: np.random.Generator) -> None:
    n = 2**16
    d = rng.standard_normal(n)
    # Sample kurtosis of Gaussian data: mean 3 (bias 6/(n+1) ~ 1e-4), standard error
    # sqrt(24/n) = 0.019; allow 4 standard errors (0.077).
    assert fm4(d) == pytest.approx(3.0, abs=4 * math.sqrt(24 / n))
    # Sixth and eighth normalised moments of a Gaussian: 15 and 105 (SE ~ 0.5 and ~7 here).
    assert normalized_moment(d, 6) == pytest.approx(15.0, abs=2.0)
    assert normalized_moment(d, 8) == pytest.approx(105.0, abs=30.0)


def test_tsa_indicators_of_gaussian_noise(rng: np.random.Generator) -> None:
    # FM4 and NA4 through the full TSA chain (resampling, averaging, order removal) on pure
    # noise: the difference/residual signals stay Gaussian, so both are 3 within sampling
    # error. Per realisation SE = sqrt(24/P) = 0.217 with P = 512; the mean of 12
    # realisations has SE 0.063; allow 4 SE (0.25).
    shaft_hz, p = 16.0, 512
    fm4s, na4s = [], []
    for _ in range(12):
        x = rng.standard_normal(int(4 * FS))
        res = tsa(x, FS, shaft_hz, samples_per_rev=p, n_records=4)
        ci = condition_indicators(res, teeth=20)
        fm4s.append(ci["fm4"])
        na4s.append(ci["na4"])
    se = math.sqrt(24 / p) / math.sqrt(12)
    assert np.mean(fm4s) == pytest.approx(3.0, abs=4 * se)
    # NA4 normalises by the run-average variance of 4 records (each 1/4 of the revolutions):
    # the last record's residual variance is an estimate too, adding ~sqrt(2/P) relative
    # scatter per realisation; 6 SE (0.38) covers it.
    assert np.mean(na4s) == pytest.approx(3.0, abs=6 * se)


def test_tsa_keeps_synchronous_lines_and_averages_out_the_rest(rng: np.random.Generator) -> None:
    shaft_hz = 800 / 60
    n = int(10 * FS)
    t = np.arange(n) / FS
    sync = 1.0 * np.cos(2 * np.pi * 55 * shaft_hz * t)  # mesh order 55
    other = 1.0 * np.cos(2 * np.pi * 9.7777 * 7.3 * t)  # not an integer order
    res = tsa(sync + other + 0.5 * rng.standard_normal(n), FS, shaft_hz, samples_per_rev=1024)
    spec = np.abs(np.fft.rfft(res.signal)) * 2 / 1024
    # Order 55 at 11 samples per cycle: cubic-spline attenuation ~ 0.04 %; noise after 133
    # revolutions ~0.5/sqrt(133 * 512) per order bin: 0.5 % covers both.
    assert spec[55] == pytest.approx(1.0, rel=0.005)
    assert res.n_revolutions == int(10 * shaft_hz)
    # The non-synchronous tone averages down to < 2 % (Dirichlet over 133 revolutions).
    assert spec.max() == pytest.approx(spec[55])
    assert np.sort(spec)[-2] < 0.02


def test_fm0_and_er_of_a_pure_mesh_tsa() -> None:
    shaft_hz, p, z = 10.0, 1024, 30
    t = np.arange(int(4 * FS)) / FS
    x = 2.0 * np.cos(2 * np.pi * z * shaft_hz * t) + 1.0 * np.cos(2 * np.pi * 2 * z * shaft_hz * t)
    res = tsa(x, FS, shaft_hz, samples_per_rev=p)
    ci = condition_indicators(res, teeth=z, n_mesh_harmonics=2)
    # y = 2c + (2c^2 - 1) with c = cos(30 a): max 3 at c = 1, min -1.5 at c = -1/2, so
    # PP = 4.5; the mesh amplitudes sum to 3 (0.1 %: the grid catches the extrema closely).
    assert ci["fm0"] == pytest.approx(4.5 / 3.0, rel=1e-3)
    # Nothing but regular components: the difference signal is numerically zero.
    assert ci["er"] < 1e-3


def test_order_spectrum_of_a_run_up_with_a_tracked_speed() -> None:
    n = int(8 * FS)
    t = np.arange(n) / FS
    f_r = 10.0 + 1.25 * t  # shaft 10 -> 20 Hz (600 -> 1200 rpm) in 8 s
    theta = 2 * np.pi * (10.0 * t + 0.625 * t * t)
    x = 0.7 * np.cos(20 * theta)  # order 20 sweeps 200 -> 400 Hz
    # A plain spectrum smears the line over 200 Hz:
    assert amplitude_spectrum(x, FS).amplitude.max() < 0.2
    track = track_speed(x, FS, teeth=20, rpm_range=(500.0, 1300.0), nperseg=2048)
    inner = (track.times_s > 0.5) & (track.times_s < 7.5)
    # Ridge frequency of a 0.25 s Hann frame of a chirp: within 0.5 % of the true rate.
    np.testing.assert_allclose(track.shaft_hz[inner], 10 + 1.25 * track.times_s[inner], rtol=5e-3)
    spec = order_spectrum(x, FS, f_r, samples_per_rev=128)
    k = int(np.argmax(spec.amplitude))
    assert spec.orders[k] == pytest.approx(20.0)
    # True speed: the order line is sharp again; flat-top amplitude within 0.5 %.
    assert spec.amplitude[k] == pytest.approx(0.7, rel=0.005)
    est = order_spectrum(x, FS, track.at(n, FS), samples_per_rev=128)
    # Tracked speed (0.5 % jitter, held at the ends): the line stays within 5 %.
    assert est.amplitude.max() == pytest.approx(0.7, rel=0.05)
