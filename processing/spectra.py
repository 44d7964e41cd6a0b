"""Spectra: amplitude spectra, Welch PSD, block-wise ensemble averaging, spectrogram, envelope.

Conventions
-----------
- One-sided spectra of real signals; ``fs`` in Hz; the last axis is time unless ``axis`` says.
- *Amplitude spectrum* values are PEAK amplitudes in the signal's unit: a tone
  ``A cos(2 pi f t)`` exactly on a bin reads ``A``. The scaling is ``2 |X_k| / sum(w)`` (DC and
  Nyquist not doubled). The flat-top window keeps this within 0.01 dB for a tone anywhere
  between bins; Hann loses up to 1.42 dB (scalloping) but separates close lines better.
- Averaged amplitude spectra average POWER (``|S_k|^2``) over segments and take the square root
  (RMS averaging), so a steady tone keeps its amplitude and noise converges to its mean level.
- PSD values are in unit^2/Hz, one-sided (``scipy.signal.welch`` scaling ``"density"``).
- Windows are periodic (DFT-even) cosine sums from ``scipy.signal.windows.general_cosine``; their
  spectral kernel is known in closed form (:func:`window_kernel`), which the line fits of
  :mod:`processing.mesh` use for sub-bin frequency and amplitude.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.fft
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from processing.errors import ProcessingError

WindowName = Literal["hann", "flattop", "boxcar"]

#: Cosine-sum coefficients a_k of w[n] = sum_k (-1)^k a_k cos(2 pi k n / N) (periodic windows).
#: The flat-top set is scipy.signal.windows.flattop's (D'Antona & Ferrero).
COSINE_COEFFICIENTS: dict[str, tuple[float, ...]] = {
    "boxcar": (1.0,),
    "hann": (0.5, 0.5),
    "flattop": (0.21557895, 0.41663158, 0.277263158, 0.083578947, 0.006947368),
}

#: Half-width of the window's main lobe in bins (first zero of the kernel).
MAIN_LOBE_HALF_WIDTH_BINS: dict[str, int] = {"boxcar": 1, "hann": 2, "flattop": 5}


def _check_window(window: str) -> tuple[float, ...]:
    if window not in COSINE_COEFFICIENTS:
        raise ProcessingError(
            f"window must be one of {', '.join(sorted(COSINE_COEFFICIENTS))}, got {window!r}"
        )
    return COSINE_COEFFICIENTS[window]


def get_window(window: WindowName, n: int) -> NDArray[np.float64]:
    """The periodic window of length ``n`` (``scipy.signal.windows.general_cosine``)."""
    _check_window(window)
    if n < 1:
        raise ProcessingError(f"window length must be >= 1, got {n}")
    return _cached_window(window, int(n)).copy()


@functools.lru_cache(maxsize=16)
def _cached_window(window: WindowName, n: int) -> NDArray[np.float64]:
    """The window, computed once per (name, length) in a process (read-only).

    A long window costs milliseconds of cosines, and a batch worker asks for the same few
    lengths in every run.
    """
    coeffs = COSINE_COEFFICIENTS[window]
    w = np.asarray(scipy.signal.windows.general_cosine(n, coeffs, sym=False), dtype=np.float64)
    w.flags.writeable = False
    return w


def enbw_bins(window: WindowName, n: int) -> float:
    """Equivalent noise bandwidth of the window in bins: N sum(w^2) / sum(w)^2."""
    w = get_window(window, n)
    return float(n * np.sum(w * w) / np.sum(w) ** 2)


def _dirichlet(u: NDArray[np.float64], n: int) -> NDArray[np.complex128]:
    """sum_{m<n} exp(-2j pi u m / n) for real (fractional) bin offsets ``u``."""
    s_small = np.sin(np.pi * u / n)
    at_zero = np.abs(s_small) < 1e-14
    safe = np.where(at_zero, 1.0, s_small)
    ratio = np.where(at_zero, float(n), np.sin(np.pi * u) / safe)
    return np.exp(-1j * np.pi * u * (n - 1) / n) * ratio


def window_kernel(window: WindowName, n: int, offset_bins: ArrayLike) -> NDArray[np.float64]:
    """Normalised amplitude response |W(u)| / W(0) of the window at ``offset_bins`` from a tone.

    A tone of peak amplitude ``A`` at frequency ``f0`` reads ``A * window_kernel(k - f0/df)`` in
    bin ``k`` of the amplitude spectrum (image at ``-f0`` neglected). Exact closed form for the
    periodic cosine-sum windows: ``W(u) = a0 D(u) + sum_k (-1)^k a_k/2 (D(u-k) + D(u+k))``, with
    ``D`` the Dirichlet kernel of length ``n``.
    """
    coeffs = _check_window(window)
    u = np.asarray(offset_bins, dtype=np.float64)
    # every shifted Dirichlet kernel in one call (u, u - 1, u + 1, u - 2, ...): the same
    # arithmetic per element as one call per shift, summed in the same order
    d = _dirichlet(u[..., None] + _SHIFTS[len(coeffs)], n)
    total = coeffs[0] * d[..., 0]
    for k, a in enumerate(coeffs[1:], start=1):
        total = total + ((-1) ** k) * a / 2.0 * (d[..., 2 * k - 1] + d[..., 2 * k])
    return np.asarray(np.abs(total) / (n * coeffs[0]), dtype=np.float64)


#: Bin shifts 0, -1, +1, -2, +2, ... of the Dirichlet kernels of a window with n coefficients.
_SHIFTS: dict[int, NDArray[np.float64]] = {
    m: np.array([0.0] + [s * k for k in range(1, m) for s in (-1.0, 1.0)])
    for m in {len(c) for c in COSINE_COEFFICIENTS.values()}
}


@dataclass(frozen=True)
class Spectrum:
    """A one-sided spectrum with its provenance.

    Attributes
    ----------
    freqs_hz : ndarray, shape (n_bins,)
    amplitude : ndarray, shape (..., n_bins)
        Peak amplitude per bin in the signal's unit (RMS-averaged over ``averages`` segments).
    power : ndarray, shape (..., n_bins)
        Mean of the squared peak-amplitude spectrum (unit^2); ``amplitude = sqrt(power)``.
    window : str
    nperseg : int
        Segment length (samples).
    overlap : float
        Fraction of a segment shared with the next (0 <= overlap < 1).
    averages : int
        Number of averaged segments.
    resolution_hz : float
        Bin spacing fs / nperseg (Hz).
    enbw_hz : float
        Equivalent noise bandwidth (Hz); PSD = power / 2 / enbw_hz.
    """

    freqs_hz: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    power: NDArray[np.float64]
    window: WindowName
    nperseg: int
    overlap: float
    averages: int
    resolution_hz: float
    enbw_hz: float
    fs_hz: float

    @property
    def psd(self) -> NDArray[np.float64]:
        """One-sided power spectral density (unit^2/Hz) from the averaged power."""
        return self.power / 2.0 / self.enbw_hz


def _amplitude_scale(w: NDArray[np.float64], nperseg: int) -> NDArray[np.float64]:
    """Per-bin factor turning |rfft| into peak amplitude: 2/sum(w), DC (and Nyquist) 1/sum(w)."""
    scale = np.full(nperseg // 2 + 1, 2.0 / np.sum(w))
    scale[0] /= 2.0
    if nperseg % 2 == 0:
        scale[-1] /= 2.0
    return scale


def _check_signal(x: NDArray[np.floating], name: str = "x") -> None:
    if x.size == 0:
        raise ProcessingError(f"{name} is empty")
    if not np.all(np.isfinite(x)):
        bad = np.argwhere(~np.isfinite(x))[0]
        raise ProcessingError(
            f"{name} contains NaN or infinite samples (first at index {tuple(int(i) for i in bad)})"
        )


def amplitude_spectrum(
    x: ArrayLike,
    fs: float,
    *,
    window: WindowName = "flattop",
    nperseg: int | None = None,
    overlap: float = 0.5,
    axis: int = -1,
) -> Spectrum:
    """Peak-amplitude spectrum, ensemble-averaged over segments of ``nperseg`` samples.

    Parameters
    ----------
    x : array_like
        Signal (any unit), time along ``axis``.
    fs : float
        Sample rate (Hz).
    window : {"flattop", "hann", "boxcar"}
        Flat-top for amplitudes (default), Hann for resolving close lines.
    nperseg : int, optional
        Segment length; default the whole record (one segment, no averaging).
    overlap : float
        Fraction of overlap between segments, in [0, 1).
    axis : int
        Time axis.

    Returns
    -------
    Spectrum
        ``amplitude`` has the time axis replaced by frequency (moved last).

    Examples
    --------
    A 2 m/s^2 tone at 100 Hz, 4 s at 1024 Hz (one segment, 0.25 Hz bins):

    >>> import numpy as np
    >>> fs = 1024.0
    >>> t = np.arange(4096) / fs
    >>> s = amplitude_spectrum(2.0 * np.sin(2 * np.pi * 100.0 * t), fs)
    >>> k = int(np.argmax(s.amplitude))
    >>> float(s.freqs_hz[k]), round(float(s.amplitude[k]), 3), s.resolution_hz
    (100.0, 2.0, 0.25)
    """
    arr = np.moveaxis(np.asarray(x, dtype=np.float64), axis, -1)
    _check_signal(arr)
    acc = SpectrumAccumulator(
        arr.shape[:-1], fs, nperseg=nperseg or arr.shape[-1], overlap=overlap, window=window
    )
    acc.update(arr)
    return acc.result()


class SpectrumAccumulator:
    """Block-wise ensemble averaging of amplitude spectra (bounded memory).

    Feed consecutive blocks with :meth:`update` (any block lengths); complete segments of
    ``nperseg`` samples advancing by ``nperseg - round(overlap * nperseg)`` are windowed,
    transformed (``scipy.fft.rfft``, single precision for float32 input) and their squared
    amplitudes summed in float64. Memory is about ``batch`` segments, whatever the record length,
    and a transform never takes more than :data:`BATCH_BYTES` of windowed segments at once
    (fewer segments per call for float64 blocks or many channels).

    Parameters
    ----------
    shape : tuple of int
        Leading shape of the blocks, e.g. ``(n_channels,)``.
    fs : float
        Sample rate (Hz).
    nperseg : int
        Segment length (samples).
    overlap : float
        Overlap fraction in [0, 1).
    window : {"flattop", "hann", "boxcar"}
    track_band_hz : (float, float), optional
        If given, the frequency of the largest bin inside this band is recorded per segment and
        channel (parabolic interpolation on log power): a cheap speed track.
    batch : int
        Segments transformed per FFT call (at most; see :data:`BATCH_BYTES`).
    """

    #: Windowed segments per transform, in bytes (all channels): 4 channels of 4 s at 8192 Hz
    #: take 4 segments a call in float32, 2 in float64. The transform's own copies (windowed
    #: segments, spectrum, squared magnitudes) are ~2.5x this, about 5 MiB; per segment the
    #: transform is the same, only the float64 power sums are added in smaller groups
    #: (rounding, ~1e-16), and it is no slower than 16 segments a call (21.0 against 21.9 ms
    #: for 60 s of 4 channels).
    BATCH_BYTES = 2 << 20

    def __init__(
        self,
        shape: int | Sequence[int],
        fs: float,
        *,
        nperseg: int,
        overlap: float = 0.5,
        window: WindowName = "flattop",
        track_band_hz: tuple[float, float] | None = None,
        batch: int = 16,
    ) -> None:
        if not (math.isfinite(fs) and fs > 0):
            raise ProcessingError(f"fs must be > 0 (Hz), got {fs!r}")
        if int(nperseg) < 8:
            raise ProcessingError(f"nperseg must be >= 8 samples, got {nperseg!r}")
        if not 0.0 <= overlap < 1.0:
            raise ProcessingError(f"overlap must be in [0, 1), got {overlap!r}")
        self.shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.fs = float(fs)
        self.nperseg = int(nperseg)
        self.overlap = float(overlap)
        self.hop = max(1, self.nperseg - round(overlap * self.nperseg))
        self.window: WindowName = window
        self._w64 = get_window(window, self.nperseg)
        self._w32 = self._w64.astype(np.float32)
        self._scale2 = _amplitude_scale(self._w64, self.nperseg) ** 2
        self._power = np.zeros((*self.shape, self.nperseg // 2 + 1))
        self._count = 0
        self._pending: list[NDArray[np.floating]] = []
        self._pending_len = 0
        self._consumed = 0  # samples before the first pending sample
        self._segments_end = 0  # sample after the last complete segment
        self._batch = max(1, int(batch))
        self.freqs_hz = np.asarray(np.fft.rfftfreq(self.nperseg, 1.0 / self.fs), dtype=np.float64)
        self._track_band = track_band_hz
        self._track_t: list[NDArray[np.float64]] = []
        self._track_f: list[NDArray[np.float64]] = []
        if track_band_hz is not None:
            lo, hi = track_band_hz
            self._track_lo = int(np.searchsorted(self.freqs_hz, lo))
            self._track_hi = int(np.searchsorted(self.freqs_hz, hi, side="right"))
            if self._track_hi - self._track_lo < 3:
                self._track_band = None

    @property
    def averages(self) -> int:
        """Number of blocks averaged so far."""
        return self._count

    def update(self, x: NDArray[np.floating]) -> None:
        """Add the next block (``shape + (n_samples,)``)."""
        if x.shape[:-1] != self.shape:
            raise ProcessingError(f"block must have shape {(*self.shape, 'n')}, got {x.shape}")
        if x.shape[-1] == 0:
            return
        self._pending.append(x)
        self._pending_len += x.shape[-1]
        need = self.nperseg + (self._batch - 1) * self.hop
        if self._pending_len >= need:
            self._flush()

    def _flush(self) -> None:
        if self._pending_len < self.nperseg:
            return
        buf = self._pending[0] if len(self._pending) == 1 else np.concatenate(self._pending, -1)
        n_seg = (buf.shape[-1] - self.nperseg) // self.hop + 1
        single = buf.dtype == np.float32
        w = self._w32 if single else self._w64
        rows = math.prod(self.shape)
        batch = min(self._batch, max(1, self.BATCH_BYTES // (rows * self.nperseg * w.itemsize)))
        for s0 in range(0, n_seg, batch):
            s1 = min(n_seg, s0 + batch)
            start = s0 * self.hop
            stop = (s1 - 1) * self.hop + self.nperseg
            segs = np.lib.stride_tricks.sliding_window_view(
                buf[..., start:stop], self.nperseg, axis=-1
            )[..., :: self.hop, :]
            spec = scipy.fft.rfft(segs * w, axis=-1)
            p = spec.real * spec.real
            p += spec.imag * spec.imag  # |X|^2 in the FFT's precision, summed in float64
            self._power += p.sum(axis=-2, dtype=np.float64)
            if self._track_band is not None:
                self._track(p, s0)
            self._count += s1 - s0
        self._segments_end = self._consumed + (n_seg - 1) * self.hop + self.nperseg
        keep_from = n_seg * self.hop
        tail = buf[..., keep_from:]
        self._consumed += keep_from
        self._pending = [tail] if tail.shape[-1] else []
        self._pending_len = tail.shape[-1]

    @property
    def segments_end(self) -> int:
        """Sample index (skipped samples counted) after the last complete segment."""
        self._flush()
        return self._segments_end

    @property
    def samples_seen(self) -> int:
        """Samples fed plus samples skipped by :meth:`restart`."""
        return self._consumed + self._pending_len

    def restart(self, skipped_samples: int = 0) -> None:
        """Start a new run of segments: no segment straddles the point of the call.

        The samples still pending (less than one segment past the last complete one) are
        dropped; ``skipped_samples`` (a gap in the stream) advance the track's time axis.
        """
        self._flush()
        self._consumed += self._pending_len + int(skipped_samples)
        self._pending, self._pending_len = [], 0

    def _track(self, p: NDArray[np.floating], s0: int) -> None:
        band = p[..., self._track_lo : self._track_hi]
        k = np.argmax(band, axis=-1)
        k = np.clip(k, 1, band.shape[-1] - 2)
        a, b, c = (
            np.log(np.maximum(np.take_along_axis(band, (k + j)[..., None], -1)[..., 0], 1e-30))
            for j in (-1, 0, 1)
        )
        den = a - 2 * b + c
        delta = np.where(den < 0, 0.5 * (a - c) / np.where(den < 0, den, -1.0), 0.0)
        df = self.fs / self.nperseg
        freqs = (self._track_lo + k + delta) * df  # shape (*shape, n_seg)
        # one array per update, not one per segment (a day holds ~65,000 segments)
        j = np.arange(freqs.shape[-1])
        self._track_t.append((self._consumed + (s0 + j) * self.hop + self.nperseg / 2) / self.fs)
        self._track_f.append(np.asarray(freqs, dtype=np.float64))

    def track(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(segment centre times (s), peak frequency per segment ``shape + (n_seg,)`` (Hz))."""
        self._flush()
        if not self._track_f:
            return np.zeros(0), np.zeros((*self.shape, 0))
        return np.concatenate(self._track_t), np.concatenate(self._track_f, axis=-1)

    def result(self) -> Spectrum:
        """The averaged spectrum so far; raises ProcessingError before the first full segment."""
        self._flush()
        if self._count == 0:
            seen = self._consumed + self._pending_len
            raise ProcessingError(
                f"record too short for the requested resolution: {seen} samples "
                f"({seen / self.fs:.3g} s) < one segment of {self.nperseg} samples "
                f"({self.nperseg / self.fs:.3g} s, resolution {self.fs / self.nperseg:.4g} Hz)"
            )
        power = self._power * (self._scale2 / self._count)
        df = self.fs / self.nperseg
        return Spectrum(
            freqs_hz=self.freqs_hz,
            amplitude=np.sqrt(power),
            power=power,
            window=self.window,
            nperseg=self.nperseg,
            overlap=self.overlap,
            averages=self._count,
            resolution_hz=df,
            enbw_hz=enbw_bins(self.window, self.nperseg) * df,
            fs_hz=self.fs,
        )


def welch_psd(
    x: ArrayLike,
    fs: float,
    *,
    nperseg: int,
    overlap: float = 0.5,
    window: WindowName = "hann",
    axis: int = -1,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Welch PSD (unit^2/Hz, one-sided): ``scipy.signal.welch`` with our window conventions."""
    arr = np.asarray(x, dtype=np.float64)
    _check_signal(arr)
    if arr.shape[axis] < nperseg:
        raise ProcessingError(
            f"record too short for the requested resolution: {arr.shape[axis]} samples "
            f"< nperseg {nperseg}"
        )
    f, p = scipy.signal.welch(
        arr,
        fs=fs,
        window=get_window(window, nperseg),
        nperseg=nperseg,
        noverlap=round(overlap * nperseg),
        detrend=False,
        scaling="density",
        axis=axis,
    )
    return np.asarray(f), np.asarray(p)


@dataclass(frozen=True)
class Spectrogram:
    """Short-time amplitude spectra: ``amplitude[..., freq, time]`` (peak amplitude, unit)."""

    freqs_hz: NDArray[np.float64]
    times_s: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    window: str
    nperseg: int
    hop: int
    resolution_hz: float = field(default=0.0)


def spectrogram(
    x: ArrayLike,
    fs: float,
    *,
    nperseg: int,
    overlap: float = 0.5,
    window: WindowName = "hann",
    axis: int = -1,
) -> Spectrogram:
    """Amplitude spectrogram via ``scipy.signal.ShortTimeFFT``; frames fully inside the record.

    ``times_s`` are frame centres from the first sample. Values are peak amplitudes (same
    scaling as :func:`amplitude_spectrum`, no averaging).
    """
    arr = np.moveaxis(np.asarray(x, dtype=np.float64), axis, -1)
    _check_signal(arr)
    n = arr.shape[-1]
    if n < nperseg:
        raise ProcessingError(
            f"record too short for the requested resolution: {n} samples < nperseg {nperseg}"
        )
    hop = max(1, nperseg - round(overlap * nperseg))
    w = get_window(window, nperseg)
    stft = scipy.signal.ShortTimeFFT(w, hop=hop, fs=fs, fft_mode="onesided", scale_to=None)
    # Frames whose window lies fully inside the signal (no zero padding at the ends).
    p0 = stft.lower_border_end[1]
    p1 = stft.upper_border_begin(n)[1]
    z = stft.stft(arr, p0=p0, p1=p1, axis=-1)
    amp = np.abs(z) * _amplitude_scale(w, nperseg)[:, None]
    times = stft.t(n, p0=p0, p1=p1)
    return Spectrogram(
        freqs_hz=stft.f,
        times_s=np.asarray(times),
        amplitude=amp,
        window=window,
        nperseg=nperseg,
        hop=hop,
        resolution_hz=fs / nperseg,
    )


def envelope_spectrum(
    x: ArrayLike,
    fs: float,
    *,
    band_hz: tuple[float, float],
    window: WindowName = "hann",
    nperseg: int | None = None,
    overlap: float = 0.5,
    filter_order: int = 8,
    axis: int = -1,
) -> Spectrum:
    """Envelope spectrum: |FFT(|hilbert(BP(x))| - mean)|, averaged like :func:`amplitude_spectrum`.

    The band-pass is a zero-phase Butterworth (``sosfiltfilt``) of ``filter_order`` over
    ``band_hz``; the envelope is the magnitude of the analytic signal (``scipy.signal.hilbert``).
    Amplitudes are peak amplitudes of the envelope's modulation (unit of ``x``): an AM signal
    ``A (1 + m cos(2 pi f_s t)) cos(2 pi f_c t)`` shows ``m A`` at ``f_s``.
    """
    lo, hi = band_hz
    if not 0 < lo < hi < fs / 2:
        raise ProcessingError(f"band_hz must satisfy 0 < lo < hi < fs/2 = {fs / 2}, got {band_hz}")
    arr = np.moveaxis(np.asarray(x, dtype=np.float64), axis, -1)
    _check_signal(arr)
    sos = scipy.signal.butter(filter_order // 2, [lo, hi], btype="bandpass", fs=fs, output="sos")
    bp = scipy.signal.sosfiltfilt(sos, arr, axis=-1)
    env = np.abs(scipy.signal.hilbert(bp, axis=-1))
    env -= env.mean(axis=-1, keepdims=True)
    return amplitude_spectrum(env, fs, window=window, nperseg=nperseg, overlap=overlap)
