"""Speed over the whole record: from a tachometer pulse train, or tacho-less from the mesh line.

- **Tacho**: rising crossings of the trigger level (default: half-way between the signal's low
  and high levels) are located between samples by linear interpolation (about 1 % of a sample
  period for a clean edge at 8192 Hz, so a 13 Hz pulse train gives the speed of one revolution
  to ~1e-5). The speed between two edges is ``60 / (pulses_per_rev * dt)`` rpm; the shaft angle
  is ``2 pi k / pulses_per_rev`` at edge ``k``, interpolated between edges (PCHIP, monotone).
- **Tacho-less** (after MATLAB ``rpmtrack``): the mesh line's ridge gives its frequency; the
  harmonic is then isolated by a band-pass of half-width ``bandwidth_hz`` around it (default:
  0.45 x the slower shaft rate, so no shaft-rate sideband leaks in) and phase-demodulated
  (analytic signal, unwrapped phase). A second pass demodulates by the first pass's phase and
  filters again, so the band follows a drifting line. The phase over the teeth is the shaft
  angle; its slope the speed.

- **Tacho-less, swept** (a run-up, :func:`tracked_harmonic_phases`): each mesh harmonic is
  followed along a reference phase (the ridge's) by a tracking heterodyne: mixed down to
  0 Hz, decimated in chunks, band-passed by a zero-phase FIR whose ends are continued by the
  line's fitted phasor (no wrap-around of a circular filter), two passes.

The uncertainty stated per profile is the scatter of successive speed values (1.4826 x median
absolute difference / sqrt(2)): the noise of one value, not a bias bound.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.interpolate
from numpy.typing import ArrayLike, NDArray

from processing.errors import ProcessingError


@dataclass(frozen=True)
class SpeedProfile:
    """Pinion speed over time.

    Parameters
    ----------
    times_s : ndarray
        Times from the start of the record (s).
    rpm : ndarray
        Pinion speed at those times (rpm).
    uncertainty_rpm : float
        Scatter of one value (rpm), see the module notes.
    mean_rpm : float
        Mean speed over the span the profile covers (revolutions / time), rpm.
    span_s : (float, float)
        The time span the profile covers (s).
    source : {"tacho", "mesh phase", "spectrogram ridge"}
        Where it comes from.
    method : str
        How it was computed, in words.
    """

    times_s: NDArray[np.float64]
    rpm: NDArray[np.float64]
    uncertainty_rpm: float
    mean_rpm: float
    span_s: tuple[float, float]
    source: str
    method: str


def _scatter(v: NDArray[np.float64]) -> float:
    if v.size < 3:
        return math.nan
    return float(1.4826 * np.median(np.abs(np.diff(v))) / math.sqrt(2))


class TachoEdges:
    """Streaming rising-edge detector of a tacho pulse train (edge times between samples).

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    trigger_level_v : float or None
        Crossing level (V); None: half-way between the first block's min and max.
    """

    def __init__(self, fs_hz: float, trigger_level_v: float | None = None) -> None:
        self.fs_hz = float(fs_hz)
        self.level = trigger_level_v
        self._last: float | None = None
        self._last_index = -1
        self._edges: list[NDArray[np.float64]] = []

    def feed(self, tacho_v: NDArray[np.floating], first_sample: int) -> None:
        """Add the tacho samples (V) of a block starting at sample ``first_sample``."""
        x = np.asarray(tacho_v, dtype=np.float64)
        if x.size == 0:
            return
        if not np.all(np.isfinite(x)):
            raise ProcessingError(
                f"the tacho has a NaN or infinite sample in the block at sample {first_sample}"
            )
        if self.level is None:
            lo, hi = float(x.min()), float(x.max())
            if hi <= lo:
                return  # no pulse yet to set the level from
            self.level = 0.5 * (lo + hi)
        if self._last is not None and self._last_index == first_sample - 1:
            x = np.concatenate(([self._last], x))
            i0 = first_sample - 1
        else:
            i0 = first_sample  # a gap: no edge across it
        lv = self.level
        k = np.flatnonzero((x[:-1] < lv) & (x[1:] >= lv))
        if k.size:
            frac = (lv - x[k]) / (x[k + 1] - x[k])
            self._edges.append((i0 + k + frac) / self.fs_hz)
        self._last = float(x[-1])
        self._last_index = i0 + x.size - 1

    def times_s(self) -> NDArray[np.float64]:
        """Edge times so far (s from sample 0)."""
        return np.concatenate(self._edges) if self._edges else np.zeros(0)


def profile_from_edges(
    edge_times_s: ArrayLike, pulses_per_rev: int, *, shaft_ratio: float = 1.0
) -> SpeedProfile:
    """Pinion speed profile from tacho edge times.

    Parameters
    ----------
    edge_times_s : array_like
        Rising-edge times (s), increasing.
    pulses_per_rev : int
        Pulses per revolution of the tacho's shaft.
    shaft_ratio : float
        Pinion revolutions per revolution of the tacho's shaft (1 for a pinion tacho,
        ``teeth_gear / teeth_pinion`` for a gear tacho).

    Returns
    -------
    SpeedProfile
    """
    t = np.asarray(edge_times_s, dtype=np.float64)
    if t.size < 3:
        raise ProcessingError(
            f"the tacho gave {t.size} pulse(s): at least 3 are needed for a speed profile"
        )
    dt = np.diff(t)
    rpm = 60.0 * shaft_ratio / (pulses_per_rev * dt)
    mean = 60.0 * shaft_ratio * (t.size - 1) / pulses_per_rev / (t[-1] - t[0])
    return SpeedProfile(
        times_s=0.5 * (t[1:] + t[:-1]),
        rpm=rpm,
        uncertainty_rpm=_scatter(rpm),
        mean_rpm=float(mean),
        span_s=(float(t[0]), float(t[-1])),
        source="tacho",
        method=f"tacho rising edges (linear interpolation between samples), {pulses_per_rev} "
        "pulse(s) per revolution",
    )


def angle_from_edges(
    edge_times_s: ArrayLike, pulses_per_rev: int, n_samples: int, fs_hz: float
) -> NDArray[np.float64]:
    """Tacho-shaft angle (rad) at samples ``0..n_samples-1`` from edge times (PCHIP).

    Outside the first and last edge the angle is extrapolated at the end speeds.
    """
    t = np.asarray(edge_times_s, dtype=np.float64)
    theta = 2 * np.pi * np.arange(t.size) / pulses_per_rev
    f = scipy.interpolate.PchipInterpolator(t, theta, extrapolate=True)
    return np.asarray(f(np.arange(n_samples) / fs_hz), dtype=np.float64)


def mesh_phase(
    x: ArrayLike,
    fs_hz: float,
    mesh_hz: float,
    *,
    bandwidth_hz: float,
    passes: int = 2,
) -> NDArray[np.float64]:
    """Unwrapped phase (rad) of the mesh line at every sample, by phase demodulation.

    Parameters
    ----------
    x : array_like, shape (n,)
        Acceleration (any unit), or a complex baseband of it (:class:`MeshBaseband`).
    fs_hz : float
        Sample rate (Hz).
    mesh_hz : float
        Mesh frequency (Hz) the first pass is centred on (for a baseband: its offset from the
        mixing frequency, of either sign).
    bandwidth_hz : float
        Half-width (Hz) of the band kept around the line.
    passes : int
        Demodulation passes; each later pass follows the previous phase.

    Returns
    -------
    ndarray, shape (n,)
    """
    arr = np.asarray(x)
    arr = arr.astype(np.complex128 if np.iscomplexobj(arr) else np.float64)
    n = arr.size
    if n < 16:
        raise ProcessingError(f"the signal must hold >= 16 samples, got {n}")
    lo = -fs_hz / 2 if np.iscomplexobj(arr) else bandwidth_hz  # a complex baseband: any offset
    if not (bandwidth_hz > 0 and lo <= mesh_hz < fs_hz / 2):
        raise ProcessingError(
            f"mesh_hz {mesh_hz:.6g} and bandwidth_hz {bandwidth_hz:.4g} must satisfy "
            f"0 < bandwidth < mesh < Nyquist ({fs_hz / 2:g} Hz)"
        )
    f, t = _grids(n, float(fs_hz))
    ref = 2 * np.pi * mesh_hz * t
    band = np.abs(f - mesh_hz) <= bandwidth_hz
    if np.iscomplexobj(arr):
        spec = scipy.fft.fft(arr)
    else:  # a real signal: its one-sided spectrum holds every bin of the (positive) band
        spec = np.zeros(n, dtype=np.complex128)
        half = scipy.fft.rfft(arr)
        spec[: half.size] = half
    z = scipy.fft.ifft(np.where(band, spec, 0.0))
    phase = _unwrap(np.angle(z * _unit_phasors(-2 * np.pi * mesh_hz / fs_hz, n))) + ref
    low = np.abs(f) <= bandwidth_hz
    for _ in range(passes - 1):
        base = arr * np.exp(-1j * phase)  # the line now sits near 0 Hz
        zb = scipy.fft.ifft(np.where(low, scipy.fft.fft(base), 0.0))
        phase = phase + _unwrap(np.angle(zb))
    return np.asarray(phase, dtype=np.float64)


@functools.lru_cache(maxsize=8)
def _grids(n: int, fs_hz: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(fftfreq(n, 1 / fs_hz), arange(n) / fs_hz)``, read-only, once per (n, fs) in a process.

    A batch worker demodulates the same TSA span length in every run.
    """
    f = scipy.fft.fftfreq(n, 1.0 / fs_hz)
    t = np.arange(n) / fs_hz
    f.flags.writeable = False
    t.flags.writeable = False
    return f, t


def _unit_phasors(step_rad: float, n: int, block: int = 512) -> NDArray[np.complex128]:
    """``exp(1j step_rad k)`` for ``k = 0..n-1`` as a product of two short tables.

    Block starts times offsets in a block: ``n / block + block`` complex exponentials instead
    of ``n``, each factor exact to rounding (no argument of 1e5 rad loses its last digits).
    """
    m = np.arange(block)
    starts = np.exp(1j * step_rad * (np.arange(-(-n // block)) * block))
    return (starts[:, None] * np.exp(1j * step_rad * m)[None, :]).ravel()[:n]


def _unwrap(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.unwrap(p)``: steps beyond +-pi between samples corrected by whole turns.

    Only the samples after a jump are corrected (a demodulated phase jumps at its few
    wrap-arounds), which saves most of ``np.unwrap``'s full-length passes.
    """
    dd = np.diff(p)
    jumps = np.flatnonzero(np.abs(dd) > np.pi)
    if jumps.size == 0:
        return p
    corr = np.zeros(p.size)
    corr[jumps + 1] = -2 * np.pi * np.round(dd[jumps] / (2 * np.pi))
    return p + np.cumsum(corr)


def edge_samples(n_samples: int, fs_hz: float, bandwidth_hz: float) -> int:
    """Samples at each end of a demodulated phase disturbed by the band-pass (2 / bandwidth)."""
    return min(n_samples // 4, math.ceil(2.0 * fs_hz / bandwidth_hz))


def mend_ends(phase_rad: NDArray[np.float64], edge: int) -> NDArray[np.float64]:
    """The phase with ``edge`` samples at each end replaced by a straight-line continuation.

    The band-pass of :func:`mesh_phase` is circular, so the first and last ``edge`` samples
    mix the two ends of the record; a line fitted to the next ``edge`` samples inside
    continues the phase there (the speed changes little within ``2 / bandwidth`` seconds).
    """
    n = phase_rad.size
    if edge <= 0 or 3 * edge > n:
        return phase_rad
    out = phase_rad.copy()
    i = np.arange(edge, 2 * edge)
    b, a = np.polyfit(i, phase_rad[i], 1)
    out[:edge] = a + b * np.arange(edge)
    j = np.arange(n - 2 * edge, n - edge)
    b, a = np.polyfit(j, phase_rad[j], 1)
    out[n - edge :] = a + b * np.arange(n - edge, n)
    return out


def profile_from_phase(
    phase_rad: NDArray[np.float64],
    fs_hz: float,
    teeth: int,
    *,
    step_s: float = 0.1,
    edge: int = 0,
    t0_s: float = 0.0,
) -> SpeedProfile:
    """Pinion speed profile from the mesh phase: mean speed over windows of ``step_s``.

    ``edge`` samples at each end (see :func:`edge_samples`) are left out of the profile and
    of the mean; sample ``i`` of the phase is at ``t0_s + i / fs_hz`` (s).
    """
    n = phase_rad.size
    lo, hi = edge, n - 1 - edge
    step = max(1, round(step_s * fs_hz))
    idx = np.arange(lo, hi + 1, step)
    if idx[-1] != hi:
        idx = np.append(idx, hi)
    dphi = np.diff(phase_rad[idx])
    dt = np.diff(idx) / fs_hz
    rpm = 60.0 * dphi / (2 * np.pi * teeth * dt)
    duration = (hi - lo) / fs_hz
    mean = 60.0 * (phase_rad[hi] - phase_rad[lo]) / (2 * np.pi * teeth * duration)
    return SpeedProfile(
        times_s=np.asarray(t0_s + 0.5 * (idx[1:] + idx[:-1]) / fs_hz, dtype=np.float64),
        rpm=rpm,
        uncertainty_rpm=_scatter(rpm),
        mean_rpm=float(mean),
        span_s=(t0_s + lo / fs_hz, t0_s + hi / fs_hz),
        source="mesh phase",
        method="spectral ridge of the mesh line refined by phase demodulation of harmonic 1 "
        f"(2 passes), mean speed over {step / fs_hz:.3g} s windows",
    )


class MeshBaseband:
    """Streaming complex baseband of the mesh band: the whole record's mesh line, decimated.

    Each block is mixed down by ``exp(-2 pi j f_c n / fs)`` (``n`` the absolute sample index,
    so the phase stays continuous), low-pass filtered by a linear-phase FIR (Kaiser, 60 dB
    stop band from ``fs / D - half_band_hz``) and kept every ``D``-th sample, ``D = fs // (4
    half_band_hz)``: about 180 complex samples per second and channel for the +-5 % band at
    800 rpm (6 MB per channel-hour). :func:`mesh_phase` on the result gives the mesh phase
    over the whole record, in bounded memory.

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    n_channels : int
    centre_hz : float
        Mixing frequency f_c (Hz): the nominal mesh frequency.
    half_band_hz : float
        Half-width of the band kept around ``centre_hz`` (Hz).
    """

    def __init__(self, fs_hz: float, n_channels: int, centre_hz: float, half_band_hz: float):
        import scipy.signal

        self.fs_hz = float(fs_hz)
        self.centre_hz = float(centre_hz)
        self.decimation = max(1, int(fs_hz // (4 * half_band_hz)))
        rate = fs_hz / self.decimation
        width = max(rate - 2 * half_band_hz, 1e-3 * fs_hz)
        n_taps, beta = scipy.signal.kaiserord(60.0, width / (fs_hz / 2))
        n_taps |= 1  # odd: an integer group delay
        self.taps = scipy.signal.firwin(
            n_taps, half_band_hz + width / 2, window=("kaiser", beta), fs=fs_hz
        ).astype(np.float32)
        # the reversed taps as polyphase rows of D (see _decimate), zero-padded at the end
        q = -(-n_taps // self.decimation)
        phases = np.zeros(q * self.decimation, dtype=np.float32)
        phases[:n_taps] = self.taps[::-1]
        self._phases = phases.reshape(q, self.decimation)
        self._hist = np.zeros((n_channels, 0), dtype=np.complex64)
        self._hist_start = 0
        self._mix = np.zeros(0, dtype=np.complex128)
        self._next: int | None = None
        self._out: list[NDArray[np.complex64]] = []
        self._first_out: int | None = None
        self.broken = False  # a gap: the phase cannot be followed across it

    def feed(self, x: NDArray[np.floating], first_sample: int) -> None:
        """Add a block ``(n_channels, n)`` starting at sample ``first_sample``."""
        n = x.shape[1]
        if n == 0 or self.broken:
            return
        if self._next is not None and first_sample != self._next:
            self.broken = True
            self._hist = self._hist[:, :0]
            return
        if self._next is None:
            self._hist_start = first_sample
        self._next = first_sample + n
        if self._mix.size < n:
            k = np.arange(max(n, 65536), dtype=np.float64)
            self._mix = np.exp(-2j * np.pi * np.mod(self.centre_hz / self.fs_hz * k, 1.0))
        turns = math.fmod(self.centre_hz / self.fs_hz * first_sample, 1.0)
        mix = (np.exp(-2j * np.pi * turns) * self._mix[:n]).astype(np.complex64)
        buf = np.concatenate([self._hist, x.astype(np.float32) * mix], axis=1)
        k, d = self.taps.size, self.decimation
        start = self._hist_start
        n0 = -(-(start + k - 1) // d) * d  # first output index with a full window
        last = start + buf.shape[1] - 1
        if n0 <= last:
            ns = np.arange(n0, last + 1, d)
            first_win = int(ns[0]) - start - k + 1
            self._out.append(self._decimate(buf, first_win, ns.size))
            if self._first_out is None:
                self._first_out = int(ns[0])
            keep_from = int(ns[-1]) + d - k + 1 - start
        else:
            keep_from = 0
        self._hist = buf[:, keep_from:]
        self._hist_start = start + keep_from

    def _decimate(self, buf: NDArray[np.complex64], first: int, m: int) -> NDArray[np.complex64]:
        """The FIR outputs of the ``m`` windows of ``buf`` starting at ``first``, ``first + D``..

        Polyphase: with the taps reversed and cut into ``Q = ceil(k / D)`` rows of ``D``
        (zero-padded), output ``j`` is ``sum_q B[j + q] . h_q`` where row ``i`` of ``B`` is the
        ``D`` samples from ``first + i D``: ``B`` is a reshaped view of the buffer, so each
        part (real, imaginary) costs ``Q`` matrix-vector products and no gathered windows (the
        windows of ``k`` taps at a stride of ``D`` hold every sample ``k / D`` times over).
        """
        d = self.decimation
        h = self._phases
        q = h.shape[0]
        rows = m + q - 1
        seg = buf[:, first : first + rows * d]
        if seg.shape[1] < rows * d:  # the last window ends inside the last row: zero-pad it
            seg = np.concatenate(
                [seg, np.zeros((seg.shape[0], rows * d - seg.shape[1]), seg.dtype)], axis=1
            )
        out = np.empty((buf.shape[0], m), dtype=np.complex64)
        for part, dst in ((seg.real, out.real), (seg.imag, out.imag)):
            b = np.ascontiguousarray(part).reshape(buf.shape[0], rows, d)
            acc = b[:, 0:m] @ h[0]
            for i in range(1, q):
                acc += b[:, i : i + m] @ h[i]
            dst[...] = acc
        return out

    @property
    def stored(self) -> int:
        """Output samples held (per channel)."""
        return sum(int(o.shape[1]) for o in self._out)

    def head(self, m: int) -> tuple[float, NDArray[np.complex128]]:
        """``(t0_s, z)``: the first ``m`` held outputs ``(ch, m)`` and the time of the first."""
        if len(self._out) > 1:
            self._out = [np.concatenate(self._out, axis=1)]
        z = self._out[0][:, :m].astype(np.complex128) if self._out else np.zeros((1, 0), complex)
        delay = (self.taps.size - 1) / 2
        first = self._first_out if self._first_out is not None else 0
        return (first - delay) / self.fs_hz, z

    def drop(self, m: int) -> None:
        """Forget the first ``m`` held outputs (their time is kept: later ones stay placed)."""
        if m <= 0 or not self._out:
            return
        if len(self._out) > 1:
            self._out = [np.concatenate(self._out, axis=1)]
        self._out = [np.array(self._out[0][:, m:], copy=True)]
        if self._first_out is not None:
            self._first_out += m * self.decimation

    def result(self) -> tuple[float, float, NDArray[np.complex128]]:
        """``(t0_s, rate_hz, z)``: time of the first output (s), output rate, ``(ch, m)``."""
        if not self._out or self._first_out is None:
            return 0.0, self.fs_hz / self.decimation, np.zeros((self._hist.shape[0], 0), complex)
        z = np.concatenate(self._out, axis=1).astype(np.complex128)
        delay = (self.taps.size - 1) / 2
        return (self._first_out - delay) / self.fs_hz, self.fs_hz / self.decimation, z


@dataclass(frozen=True)
class HarmonicPhase:
    """The phase of one mesh harmonic followed along a ridge, on a decimated time grid.

    Attributes
    ----------
    index : ndarray of int
        Full-rate sample index of each decimated sample (multiples of the decimation).
    phase_rad : ndarray
        Unwrapped phase of harmonic ``k`` at those samples (rad): ``k`` times the mesh phase.
    amplitude : ndarray
        Amplitude of the band-passed line (unit of the signal, peak).
    noise : float
        Noise amplitude in the band-pass (same unit): the rest of the decimated baseband
        (everything but the line) scaled to the band-pass's width.
    """

    index: NDArray[np.int64]
    phase_rad: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    noise: float


def _end_phasor(z: NDArray[np.complex128], m: int, p: int) -> NDArray[np.complex128]:
    """Continue ``z`` by ``p`` samples before its first sample.

    The phasor fitted to its first ``m`` samples (mean amplitude, a quadratic in unwrapped
    phase, least squares) is run back.

    A sideband or noise near the end is averaged out by the fit instead of being copied
    into the padding (an odd reflection copies the end sample's error as a step).
    """
    seg = z[:m]
    ph = np.unwrap(np.angle(seg))
    coef = np.polyfit(np.arange(seg.size), ph, 2 if seg.size >= 8 else 1)
    j = -np.arange(p, 0, -1)
    return np.asarray(np.mean(np.abs(seg)) * np.exp(1j * np.polyval(coef, j)))


def _zero_phase_padded(
    z: NDArray[np.complex128], taps: NDArray[np.float64]
) -> NDArray[np.complex128]:
    """Filter ``z`` by the symmetric FIR ``taps`` (odd length: zero phase).

    Each end is padded by the line continued from it (:func:`_end_phasor` over the filter's
    half length): a slowly turning phasor keeps its value and slope across the end, instead of
    zeros or the other end of the record (what a circular band-pass mixes in).
    """
    import scipy.signal

    h = taps.size // 2
    m = max(min(h, z.size), 2)
    left = _end_phasor(z, m, h)
    right = _end_phasor(z[::-1], m, h)[::-1]
    ext = np.concatenate((left, z, right))
    y = scipy.signal.oaconvolve(ext, taps, mode="same")
    return np.asarray(y[h : h + z.size])


def _mix_decimate(
    xs: NDArray[np.floating],
    phase: NDArray[np.float64],
    harmonics: list[int],
    taps: NDArray[np.float64],
    d: int,
    chunk: int = 1 << 14,
) -> NDArray[np.complex128]:
    """``x exp(-i k phase)`` low-passed by ``taps`` (centred: zero phase), every ``d``-th.

    For every channel (rows of ``xs``) and harmonic ``k``: output ``j`` is at input ``j d``
    (as ``scipy.signal.resample_poly(.., 1, d, window=taps)``, zeros beyond the record),
    computed ``chunk`` outputs at a time so no full-rate complex copy of the record is made;
    one complex exponential per sample (harmonic k is its k-th power). ``taps`` has
    ``2 q d + 1`` coefficients. Returns ``(n_channels, len(harmonics), n_out)``.
    """
    import scipy.signal

    n_ch, n = xs.shape
    h = taps.size // 2
    q = h // d
    n_out = -(-n // d)
    out = np.empty((n_ch, len(harmonics), n_out), dtype=np.complex128)
    for j0 in range(0, n_out, chunk):
        j1 = min(j0 + chunk, n_out)
        a, b = j0 * d - h, (j1 - 1) * d + h + 1  # input span of outputs j0..j1-1
        lo, hi = max(a, 0), min(b, n)
        e1 = np.exp(-1j * phase[lo:hi])
        ek, k_now = e1, 1
        for i, k in enumerate(harmonics):
            while k_now < k:
                ek, k_now = ek * e1, k_now + 1
            for c in range(n_ch):
                seg = np.zeros(b - a, dtype=np.complex128)
                seg[lo - a : hi - a] = xs[c, lo:hi] * ek
                y = scipy.signal.upfirdn(taps, seg, 1, d)
                out[c, i, j0:j1] = y[2 * q : 2 * q + (j1 - j0)]
    return out


def decimation_for(fs_hz: float, bandwidth_hz: float) -> int:
    """Decimation of the tracked baseband: about 40 samples a second per hertz of band.

    A wide transition band keeps the decimating filter short (its zero padding disturbs
    half its length at each end of the record: about 25 ms at 400 rpm).
    """
    return max(1, int(fs_hz // (40.0 * bandwidth_hz)))


def tracked_harmonic_phases(
    xs: NDArray[np.floating],
    fs_hz: float,
    ref_phase_rad: NDArray[np.float64],
    harmonics: list[int],
    *,
    bandwidth_hz: float,
    passes: int = 2,
) -> list[list[HarmonicPhase]]:
    """Phase of mesh harmonics followed along a reference phase (tracking heterodyne).

    Each channel is mixed down by ``k`` times the reference phase (the ridge's mesh phase),
    so harmonic ``k`` sits within a few hertz of 0 Hz, decimated to about 40 samples a second
    per hertz of ``bandwidth_hz`` (linear-phase Kaiser FIR, 60 dB, alias-free within +-1.6
    bandwidth, in chunks: no full-rate complex copy), and low-passed by a zero-phase FIR
    (Kaiser, 60 dB: pass band to 0.7 bandwidth, stop band from 1.6 bandwidth; each end padded
    by the line's phasor fitted over the filter's half length and continued, so the phase
    continues smoothly at the record's ends instead of mixing them, as a circular band-pass
    does). ``passes - 1`` more passes mix by the phase
    found and filter again, so the band follows the line's residual drift.

    Parameters
    ----------
    xs : ndarray, shape (n_channels, n)
        The channels.
    fs_hz : float
        Sample rate (Hz).
    ref_phase_rad : ndarray, shape (n,)
        Reference mesh phase (rad) at every sample (the ridge's, ``2 pi cumsum(f) / fs``).
    harmonics : list of int
        Mesh harmonics ``k`` (1, 2, ...), increasing.
    bandwidth_hz : float
        Half-width of the band kept around the line (Hz): below the shaft-rate sideband
        spacing.
    passes : int
        Demodulation passes.

    Returns
    -------
    list of list of HarmonicPhase
        ``[channel][i]`` for ``harmonics[i]``.
    """
    import scipy.signal

    xs = np.atleast_2d(xs)
    n = xs.shape[1]
    if ref_phase_rad.shape != (n,):
        raise ProcessingError("the reference phase must have one value per sample")
    if list(harmonics) != sorted(harmonics) or min(harmonics) < 1:
        raise ProcessingError(f"harmonics must be increasing and >= 1, got {harmonics}")
    d = decimation_for(fs_hz, bandwidth_hz)
    rate = fs_hz / d
    pass_hz, stop_hz = 1.6 * bandwidth_hz, rate - 1.6 * bandwidth_hz
    if stop_hz <= pass_hz:  # no decimation possible
        d, rate = 1, fs_hz
    if d > 1:
        n_taps, beta = scipy.signal.kaiserord(60.0, (stop_hz - pass_hz) / (fs_hz / 2))
        q = -(-n_taps // (2 * d))  # half length a multiple of d: 2 q d + 1 taps
        taps = scipy.signal.firwin(
            2 * q * d + 1, 0.5 * (pass_hz + stop_hz), window=("kaiser", beta), fs=fs_hz
        )
        zs = _mix_decimate(xs, ref_phase_rad, list(harmonics), taps, d)
        cut = q  # the decimator's zero padding disturbs half its length at each end
    else:
        zs = xs[:, None, :] * np.exp(-1j * np.outer(harmonics, ref_phase_rad))[None]
        cut = 0
    n_lp, beta = scipy.signal.kaiserord(60.0, 0.9 * bandwidth_hz / (rate / 2))
    lp = scipy.signal.firwin(n_lp | 1, 1.15 * bandwidth_hz, window=("kaiser", beta), fs=rate)
    index = np.arange(zs.shape[2], dtype=np.int64) * d
    keep = slice(cut, index.size - cut) if index.size > 2 * cut + 16 else slice(0, index.size)
    index = index[keep]
    out: list[list[HarmonicPhase]] = []
    for c in range(xs.shape[0]):
        row = []
        for i, k in enumerate(harmonics):
            z = zs[c, i, keep]
            zf = _zero_phase_padded(z, lp)
            phase = np.unwrap(np.angle(zf))
            for _ in range(passes - 1):
                phase = phase + np.angle(_zero_phase_padded(z * np.exp(-1j * phase), lp))
            rest = z - zf  # everything in the decimated band but the line (sidebands too)
            noise = float(np.sqrt(np.mean(np.abs(rest) ** 2) * 2 * bandwidth_hz / rate))
            total = k * ref_phase_rad[index] + phase
            row.append(
                HarmonicPhase(index=index, phase_rad=total, amplitude=np.abs(zf), noise=noise)
            )
        out.append(row)
    return out


class SegmentedBasebandProfile:
    """The tacho-less speed profile of a long record, computed segment by segment as it streams.

    A long record's mesh baseband (:class:`MeshBaseband`) is not kept whole: each time it holds
    ``segment + 2 x overlap`` samples, that stretch is shifted to 0 Hz (by its own mesh line,
    the largest peak of its spectrum within ``half_band_hz``), decimated to >= 8 x the band
    (``q``), phase-demodulated (:func:`mesh_phase`) and turned into the speed of consecutive
    ``step_s`` windows of its interior (the ``overlap`` at each end, where the band-pass and
    the decimation filter are disturbed, is left to the neighbours); then ``segment`` samples
    are dropped. Interiors tile the record, so the pieces join without a seam, and the mean
    speed is the summed phase advance over the summed duration. Memory: one segment
    (``2^18`` samples by default, ~23 min at 186 Hz) plus the profile itself (two floats per
    ``step_s``: 14 MB per day at 0.1 s), instead of the whole record's baseband.

    Parameters
    ----------
    rate_hz : float
        Output rate of the baseband (Hz).
    bandwidth_hz : float
        Half-width of the band kept around the line in the demodulation (Hz).
    teeth : int
        Pinion teeth (phase over the teeth is the pinion angle).
    segment_samples : int
        Baseband samples per segment (rounded to whole windows).
    half_band_hz : float
        Half-width of the baseband (Hz): where the line is looked for.
    step_s : float
        Window of one speed value (s).
    """

    def __init__(
        self,
        rate_hz: float,
        bandwidth_hz: float,
        teeth: int,
        segment_samples: int,
        half_band_hz: float,
        step_s: float = 0.1,
    ) -> None:
        self.rate = float(rate_hz)
        self.bw = float(bandwidth_hz)
        self.teeth = int(teeth)
        self.half = float(half_band_hz)
        self.q = max(1, int(self.rate // (8 * self.bw)))
        rate2 = self.rate / self.q
        self.step = max(1, round(step_s * rate2))
        edge2 = math.ceil(2.0 * rate2 / self.bw)
        self.overlap = self.step * math.ceil(max(8 * edge2, 64) / self.step)  # decimated
        self.segment = self.step * max(1, segment_samples // self.q // self.step)  # decimated
        self.times: list[NDArray[np.float64]] = []
        self.rpm: list[NDArray[np.float64]] = []
        self.advance_rad = 0.0
        self.duration_s = 0.0
        self.span: tuple[float, float] | None = None
        self.pieces = 0  # segments turned into profile so far

    def _need(self) -> int:
        return (self.segment + 2 * self.overlap) * self.q

    def feed(self, bb: MeshBaseband) -> None:
        """Turn every complete segment ``bb`` holds into profile, and drop it from ``bb``."""
        while not bb.broken and bb.stored >= self._need():
            t0, z = bb.head(self._need())
            self._piece(z[0], t0, None, self.overlap + self.segment)
            bb.drop(self.segment * self.q)

    def finish(self, bb: MeshBaseband, offset_hz: float) -> bool:
        """The rest of ``bb`` (the line at ``offset_hz`` from the mixing frequency); any profile."""
        if bb.broken:
            return False
        t0, z = bb.head(bb.stored)
        n_dec = z.shape[1] // self.q
        hi = n_dec - 1 - self.overlap
        if hi - self.overlap >= self.step:
            self._piece(z[0], t0, offset_hz, hi)
        return bool(self.rpm)

    def _piece(
        self, z: NDArray[np.complex128], t0: float, offset_hz: float | None, hi: int
    ) -> None:
        import scipy.signal

        rate, q = self.rate, self.q
        if offset_hz is None:  # the stretch's own mesh line: its largest peak in the band
            spec = np.abs(scipy.fft.fft(z))
            f = scipy.fft.fftfreq(z.size, 1.0 / rate)
            k = int(np.argmax(np.where(np.abs(f) <= self.half, spec, -1.0)))
            a, b, c = spec[k - 1], spec[k], spec[(k + 1) % z.size]
            den = a - 2 * b + c
            offset_hz = float(f[k] + (0.5 * (a - c) / den if den else 0.0) * rate / z.size)
        x = z * np.exp(-2j * np.pi * offset_hz * (np.arange(z.size) / rate))
        if q > 1:
            x = scipy.signal.decimate(x, q, ftype="fir", zero_phase=True)
        rate2 = rate / q
        ph = mesh_phase(x, rate2, 0.0, bandwidth_hz=self.bw)
        # the line's phase: what the shift and the mixing took away (a constant aside)
        ph = ph + 2 * np.pi * offset_hz * (np.arange(x.size) / rate2)
        lo = self.overlap
        idx = np.arange(lo, hi + 1, self.step)
        if idx[-1] != hi:
            idx = np.append(idx, hi)
        dphi = np.diff(ph[idx])
        dt = np.diff(idx) / rate2
        self.rpm.append(60.0 * dphi / (2 * np.pi * self.teeth * dt))
        self.times.append(t0 + 0.5 * (idx[1:] + idx[:-1]) / rate2)
        self.pieces += 1
        self.advance_rad += float(ph[hi] - ph[lo])
        self.duration_s += (hi - lo) / rate2
        start = t0 + lo / rate2 if self.span is None else self.span[0]
        self.span = (start, t0 + hi / rate2)

    def profile(self, centre_hz: float) -> SpeedProfile:
        """The joined profile (``centre_hz``: the baseband's mixing frequency)."""
        if not self.rpm or self.span is None:
            raise ProcessingError("no segment of the baseband was long enough for a profile")
        rpm = np.concatenate(self.rpm)
        times = np.concatenate(self.times)
        self.rpm, self.times = [rpm], [times]  # the pieces joined once
        # the mixing frequency's turns are the same for every piece: added to the mean only
        mean = 60.0 * (self.advance_rad / (2 * np.pi * self.duration_s) + centre_hz) / self.teeth
        return SpeedProfile(
            times_s=times,
            rpm=rpm + 60.0 * centre_hz / self.teeth,
            uncertainty_rpm=_scatter(rpm),
            mean_rpm=float(mean),
            span_s=self.span,
            source="mesh phase",
            method="spectral ridge of the mesh line refined by phase demodulation of harmonic 1 "
            f"(2 passes), mean speed over {self.step * self.q / self.rate:.3g} s windows; "
            f"in {self.pieces} segments of {self.segment * self.q / self.rate:.4g} s "
            f"(decimated x{self.q}, each shifted to 0 Hz by its own mesh line)",
        )
