"""Spectra: amplitude correction, sub-bin line fits, block-wise averaging, Welch, envelope."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft
import scipy.signal

from processing.errors import ProcessingError
from processing.mesh import fit_line, refine_tone
from processing.spectra import (
    SpectrumAccumulator,
    amplitude_spectrum,
    enbw_bins,
    envelope_spectrum,
    get_window,
    spectrogram,
    welch_psd,
    window_kernel,
)

FS = 8192.0


@pytest.mark.parametrize("window", ["hann", "flattop"])
def test_window_kernel_matches_a_direct_dtft(window: str) -> None:
    n = 512
    w = get_window(window, n)  # type: ignore[arg-type]
    u = np.array([0.0, 0.13, 0.5, 1.0, 2.7, 4.4, 7.3])
    direct = np.abs(np.exp(-2j * np.pi * np.outer(u, np.arange(n)) / n) @ w) / w.sum()
    # Closed form vs brute-force sum: equal to float rounding.
    np.testing.assert_allclose(window_kernel(window, n, u), direct, rtol=1e-9, atol=1e-12)  # type: ignore[arg-type]


def test_windows_are_scipys() -> None:
    n = 1000
    np.testing.assert_allclose(
        get_window("flattop", n), scipy.signal.get_window("flattop", n), atol=1e-12
    )
    np.testing.assert_allclose(
        get_window("hann", n), scipy.signal.get_window("hann", n), atol=1e-12
    )
    # Hann ENBW is exactly 1.5 bins (periodic window).
    assert enbw_bins("hann", n) == pytest.approx(1.5, rel=1e-12)


@pytest.mark.parametrize("offset", [0.0, 0.25, 0.37, 0.5, 0.81])
def test_tone_between_bins_located_within_0_01_bin_amplitude_within_0_5_percent(
    offset: float,
) -> None:
    n = 8192
    df = FS / n
    f0, amp = (300 + offset) * df, 2.5
    t = np.arange(n) / FS
    spec = amplitude_spectrum(amp * np.cos(2 * np.pi * f0 * t + 0.7), FS, window="flattop")
    # Flat-top: the raw peak bin already reads the amplitude within 0.5 % (scallop < 0.01 dB).
    assert spec.amplitude.max() == pytest.approx(amp, rel=0.005)
    fit = fit_line(spec.power, df, n, "flattop", 300 * df)
    # Acceptance: location within 0.01 bin, amplitude within 0.5 %.
    assert abs(fit.frequency_hz - f0) / df < 0.01
    assert fit.amplitude == pytest.approx(amp, rel=0.005)


def test_hann_scalloping_is_corrected_by_the_kernel_fit() -> None:
    n = 8192
    df = FS / n
    f0 = 400.5 * df
    t = np.arange(n) / FS
    spec = amplitude_spectrum(np.cos(2 * np.pi * f0 * t), FS, window="hann")
    # Raw Hann peak at half a bin: 20 log10(0.8488) = -1.42 dB (analytic scalloping loss).
    assert 20 * np.log10(spec.amplitude.max()) == pytest.approx(-1.42, abs=0.01)
    fit = fit_line(spec.power, df, n, "hann", 400 * df)
    assert abs(fit.frequency_hz - f0) / df < 0.01
    assert fit.amplitude == pytest.approx(1.0, rel=0.005)


def test_dtft_maximisation_locates_a_tone(rng: np.random.Generator) -> None:
    n = 16384
    f0 = 733.3333
    t = np.arange(n) / FS
    x = 0.8 * np.cos(2 * np.pi * f0 * t + 1.0) + 0.01 * rng.standard_normal(n)
    f, a = refine_tone(x, FS, 733.0)
    # SNR 70 dB over 2 s: Cramer-Rao sigma ~ 1e-5 Hz; 1e-3 bin (0.5 mHz) is a loose bound.
    assert abs(f - f0) < 1e-3 * FS / n
    assert a == pytest.approx(0.8, rel=1e-3)


def test_block_wise_accumulation_equals_one_pass(rng: np.random.Generator) -> None:
    x = rng.standard_normal((3, 40_000))
    whole = SpectrumAccumulator(3, FS, nperseg=4096, overlap=0.5)
    whole.update(x)
    parts = SpectrumAccumulator(3, FS, nperseg=4096, overlap=0.5, batch=3)
    for p in np.split(x, [1, 999, 5000, 5001, 17_000, 33_333], axis=1):
        parts.update(p)
    a, b = whole.result(), parts.result()
    assert a.averages == b.averages == (40_000 - 4096) // 2048 + 1
    # Same segments, float64 throughout: equal to summation rounding.
    np.testing.assert_allclose(b.power, a.power, rtol=1e-10)


def test_transform_batches_are_capped_in_bytes_and_change_nothing_but_rounding(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Float64 blocks of many channels are transformed a few segments at a time: the windowed
    segments of one call stay within BATCH_BYTES, and the spectrum is scipy.signal.welch's."""
    x = rng.standard_normal((8, 16 * 4096))
    seen: list[int] = []
    real_rfft = scipy.fft.rfft

    def rfft(a: np.ndarray, *args: object, **kw: object) -> np.ndarray:
        seen.append(a.nbytes)
        return real_rfft(a, *args, **kw)

    monkeypatch.setattr(scipy.fft, "rfft", rfft)
    monkeypatch.setattr(SpectrumAccumulator, "BATCH_BYTES", 1 << 20)
    acc = SpectrumAccumulator(8, FS, nperseg=4096, overlap=0.5, window="hann", batch=16)
    acc.update(x)
    spec = acc.result()
    # 8 channels x 4096 x 8 bytes = 256 KiB a segment: 4 segments a call, not 16
    assert seen and max(seen) <= 1 << 20 and len(seen) == -(-spec.averages // 4)
    _, p_ref = scipy.signal.welch(x, fs=FS, window="hann", nperseg=4096, detrend=False)
    np.testing.assert_allclose(spec.psd[:, 1:-1], p_ref[:, 1:-1], rtol=1e-9)


def test_psd_matches_scipy_welch(rng: np.random.Generator) -> None:
    x = rng.standard_normal(2**16)
    f, p = welch_psd(x, FS, nperseg=2048, window="hann")
    f_ref, p_ref = scipy.signal.welch(x, fs=FS, window="hann", nperseg=2048, detrend=False)
    np.testing.assert_allclose(f, f_ref)
    np.testing.assert_allclose(p, p_ref, rtol=1e-12)
    # The accumulator's PSD (power / 2 / ENBW) is the same estimate (independent code path).
    spec = amplitude_spectrum(x, FS, window="hann", nperseg=2048, overlap=0.5)
    np.testing.assert_allclose(spec.psd[1:-1], p_ref[1:-1], rtol=1e-9)
    # White noise of unit variance: one-sided density 2 / fs; 63 averages of 1024 bins -> the
    # mean over bins has a relative standard error ~ 1/sqrt(63*1024/1.5) ~ 0.5 %; allow 3 %.
    assert p[1:-1].mean() == pytest.approx(2 / FS, rel=0.03)


def test_spectrogram_frames_read_the_tone_amplitude() -> None:
    n = int(4 * FS)
    t = np.arange(n) / FS
    sg = spectrogram(1.5 * np.cos(2 * np.pi * 1000 * t), FS, nperseg=1024, window="flattop")
    assert sg.amplitude.shape == (513, sg.times_s.size)
    # Frames lie fully inside: first centre at nperseg/2, hop 512.
    assert sg.times_s[0] == pytest.approx(512 / FS)
    np.testing.assert_allclose(np.diff(sg.times_s), 512 / FS)
    # 1000 Hz is bin 125 exactly; flat-top peak amplitude 1.5 within 0.1 %.
    np.testing.assert_allclose(sg.amplitude[125], 1.5, rtol=1e-3)


def test_envelope_spectrum_shows_the_modulation(rng: np.random.Generator) -> None:
    n = int(8 * FS)
    t = np.arange(n) / FS
    m, fmod, fc = 0.3, 13.0, 2000.0
    x = (1 + m * np.cos(2 * np.pi * fmod * t)) * np.cos(2 * np.pi * fc * t)
    x += 0.01 * rng.standard_normal(n)
    env = envelope_spectrum(x, FS, band_hz=(1500.0, 2500.0), window="flattop", nperseg=int(2 * FS))
    k = int(np.argmin(np.abs(env.freqs_hz - fmod)))
    # The envelope of A(1 + m cos) cos is A(1 + m cos): line of m A at f_mod; 2 % covers the
    # band-pass ripple and end effects of the zero-phase filter.
    assert env.amplitude[k] == pytest.approx(m, rel=0.02)


def test_too_short_and_bad_samples_raise() -> None:
    acc = SpectrumAccumulator(1, FS, nperseg=4096)
    acc.update(np.zeros((1, 1000)))
    with pytest.raises(ProcessingError, match="too short for the requested resolution"):
        acc.result()
    with pytest.raises(ProcessingError, match="NaN"):
        amplitude_spectrum(np.array([1.0, np.inf] * 8), FS)
    with pytest.raises(ProcessingError, match="window must be one of"):
        get_window("kaiser", 16)  # type: ignore[arg-type]
