"""Computed order tracking: speed tracks, angular resampling, order spectra.

Shaft angle ``theta(t) = 2 pi * integral f_r dt`` (trapezoidal over the samples) from a speed
that is a constant or one value per sample. The signal is interpolated (cubic spline,
``scipy.interpolate.CubicSpline`` over the angle) at uniform angles, ``samples_per_rev`` per
revolution; an FFT over whole revolutions then has one bin per ``1 / n_revolutions`` orders.
At a constant rate the angle is proportional to time, so the samples sit at uniform angles and
the same not-a-knot spline is computed by :class:`UniformCubicSpline` (one tridiagonal solve
for every channel, no interval search): about 6x cheaper than ``CubicSpline``, equal to it to
rounding.
Cubic interpolation attenuates a component of ``q`` samples per cycle by about ``(2 pi / q)^4 /
360`` relative (0.04 % at 11 samples per cycle, the mesh line at 8192 Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.integrate
import scipy.interpolate
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from processing.errors import ProcessingError
from processing.spectra import WindowName, _check_signal, amplitude_spectrum, spectrogram


@dataclass(frozen=True)
class SpeedTrack:
    """Shaft rate over time, from a spectrogram ridge of the mesh line."""

    times_s: NDArray[np.float64]
    shaft_hz: NDArray[np.float64]
    method: str

    def at(self, n_samples: int, fs: float) -> NDArray[np.float64]:
        """Shaft rate (Hz) at every sample time ``n / fs`` (linear, held at the ends)."""
        t = np.arange(n_samples) / fs
        return np.interp(t, self.times_s, self.shaft_hz)


def track_speed(
    x: ArrayLike,
    fs: float,
    *,
    teeth: int,
    rpm_range: tuple[float, float],
    nperseg: int = 4096,
    overlap: float = 0.75,
    max_step_bins: int = 3,
) -> SpeedTrack:
    """Tachometer-free shaft-rate track from the mesh line (``teeth`` x shaft rate).

    Each Hann spectrogram frame's largest bin inside ``teeth * rpm_range / 60`` is taken (after
    the first frame, within ``max_step_bins`` of the previous ridge point, so the ridge cannot
    jump to another line), refined by a parabola through the log amplitudes, and divided by
    ``teeth``.
    """
    lo, hi = (teeth * r / 60.0 for r in rpm_range)
    if not 0 < lo < hi < fs / 2:
        raise ProcessingError(
            f"mesh band {lo:.4g}-{hi:.4g} Hz from rpm_range {rpm_range} and {teeth} teeth must "
            f"lie below Nyquist ({fs / 2:g} Hz)"
        )
    spec = spectrogram(np.asarray(x, dtype=np.float64), fs, nperseg=nperseg, overlap=overlap)
    amp = spec.amplitude
    if amp.ndim != 2:
        raise ProcessingError(f"x must be 1-D, got an array with {amp.ndim - 1} leading axes")
    df = spec.resolution_hz
    k_lo, k_hi = math.ceil(lo / df), math.floor(hi / df)
    la = np.log(np.maximum(amp, 1e-300))
    freqs = np.empty(amp.shape[1])
    prev: int | None = None
    for j in range(amp.shape[1]):
        a, b = (
            (k_lo, k_hi)
            if prev is None
            else (
                max(k_lo, prev - max_step_bins),
                min(k_hi, prev + max_step_bins),
            )
        )
        k = a + int(np.argmax(amp[a : b + 1, j]))
        k = min(max(k, 1), amp.shape[0] - 2)
        y0, y1, y2 = la[k - 1, j], la[k, j], la[k + 1, j]
        den = y0 - 2 * y1 + y2
        delta = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        freqs[j] = (k + delta) * df
        prev = k
    return SpeedTrack(
        spec.times_s,
        freqs / teeth,
        f"spectrogram ridge of the mesh line (hann, {nperseg} samples, overlap {overlap:g})",
    )


def shaft_angle(shaft_hz: float | ArrayLike, n_samples: int, fs: float) -> NDArray[np.float64]:
    """Shaft angle (rad) at each sample from a constant or per-sample shaft rate (Hz)."""
    f = np.asarray(shaft_hz, dtype=np.float64)
    if f.ndim == 0:
        if not f > 0:
            raise ProcessingError(f"shaft_hz must be > 0, got {float(f)!r}")
        return np.asarray(2 * np.pi * float(f) * np.arange(n_samples) / fs, dtype=np.float64)
    if f.shape != (n_samples,):
        raise ProcessingError(
            f"shaft_hz must be a scalar or one value per sample ({n_samples}), got {f.shape}"
        )
    if np.any(f <= 0):
        raise ProcessingError("shaft_hz must be > 0 everywhere")
    theta = scipy.integrate.cumulative_trapezoid(f, dx=1.0 / fs, initial=0.0)
    return np.asarray(2 * np.pi * theta, dtype=np.float64)


def angular_resample(
    x: ArrayLike,
    fs: float,
    shaft_hz: float | ArrayLike,
    *,
    samples_per_rev: int,
    phase_rad: float = 0.0,
) -> NDArray[np.float64]:
    """Resample ``x`` (1-D) to uniform shaft angle: returns ``(n_revolutions, samples_per_rev)``.

    Revolution ``r`` covers angles ``[2 pi r, 2 pi (r+1))`` from ``phase_rad``; only complete
    revolutions inside the record are returned.
    """
    arr = np.asarray(x, dtype=np.float64)
    _check_signal(arr)
    if arr.ndim != 1:
        raise ProcessingError(f"x must be 1-D, got shape {arr.shape}")
    if np.ndim(shaft_hz) == 0:
        return resample_constant_rate(
            arr,
            fs,
            float(np.asarray(shaft_hz)),
            samples_per_rev=samples_per_rev,
            phase_rad=phase_rad,
        )
    theta = shaft_angle(shaft_hz, arr.size, fs) - phase_rad
    return resample_uniform_angle(arr, theta, samples_per_rev, f"{arr.size / fs:.3g} s, ")


class UniformCubicSpline:
    """The not-a-knot cubic spline through samples at unit spacing, for several channels.

    The same spline as ``scipy.interpolate.CubicSpline(np.arange(n), y, axis=-1)`` (not-a-knot
    ends, extrapolated by the end pieces), in its second-derivative form: on ``[i, i + 1]`` with
    ``s = u - i``, ``S(u) = (1 - s) y_i + s y_{i+1} + ((1 - s)^3 - (1 - s)) M_i / 6 + (s^3 - s)
    M_{i+1} / 6``. Continuity of the slope gives ``M_{i-1} + 4 M_i + M_{i+1} = 6 d_i`` with
    ``d_i = y_{i+1} - 2 y_i + y_{i-1}``; not-a-knot (``M_0 - 2 M_1 + M_2 = 0``) turns the first
    row into ``M_1 = d_1`` (and the last into ``M_{n-2} = d_{n-2}``), so the interior is one
    symmetric (1, 4, 1) tridiagonal system, solved for every channel at once.

    Parameters
    ----------
    y : ndarray, shape (n,) or (n_channels, n)
        Samples at ``u = 0, 1, ..., n - 1`` (n >= 4).
    """

    def __init__(self, y: ArrayLike) -> None:
        arr = np.asarray(y, dtype=np.float64)
        self._one = arr.ndim == 1
        y2 = np.atleast_2d(arr)
        if y2.ndim != 2 or y2.shape[1] < 4:
            raise ProcessingError(
                f"a uniform cubic spline needs >= 4 samples per channel, got shape {arr.shape}"
            )
        n = y2.shape[1]
        # d_i = (y_{i+1} - 2 y_i) + y_{i-1} at column i - 1, i = 1..n-2, in one array
        d = 2.0 * y2[:, 1:-1]
        np.subtract(y2[:, 2:], d, out=d)
        d += y2[:, :-2]
        m = np.empty_like(y2)
        _solve_141(d, out=m[:, 1 : n - 1])  # M_1 = d_1, M_{n-2} = d_{n-2}, the rows between
        del d
        m[:, 0] = 2.0 * m[:, 1] - m[:, 2]
        m[:, n - 1] = 2.0 * m[:, n - 2] - m[:, n - 3]
        m /= 6.0  # M / 6, in place: the spline holds y and one array more
        self.y = y2
        self.m6 = m
        self.n = n

    def __call__(self, u: ArrayLike) -> NDArray[np.float64]:
        """The spline at ``u`` (sample units): shape ``u.shape`` or ``(n_channels, *u.shape)``."""
        uu = np.asarray(u, dtype=np.float64)
        flat = uu.ravel()
        i = np.clip(np.floor(flat).astype(np.intp), 0, self.n - 2)
        s = flat - i
        a = 1.0 - s
        ca = a * a * a - a
        cb = s * s * s - s
        i1 = i + 1
        out = np.take(self.y, i, axis=1)
        out *= a
        for arr, idx, w in ((self.y, i1, s), (self.m6, i, ca), (self.m6, i1, cb)):
            g = np.take(arr, idx, axis=1)
            g *= w
            out += g
        out = out.reshape(self.y.shape[0], *uu.shape)
        return out[0] if self._one else out


_LAMBDA = math.sqrt(3.0) - 2.0  # root of 1 + 4 l + l^2 with |l| < 1


def _solve_141(
    rhs: NDArray[np.float64], out: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """Solve ``M_{i-1} + 4 M_i + M_{i+1} = 6 rhs_i`` (rows 1..k-2), ``M_0, M_{k-1}`` given.

    The end values are ``M_0 = rhs_0`` and ``M_{k-1} = rhs_{k-1}`` (k >= 2).

    A particular solution ``P`` of the recursion comes from the cubic B-spline prefilter
    (``scipy.ndimage.spline_filter1d``: two first-order recursive filters in C, which solve
    ``(P_{i-1} + 4 P_i + P_{i+1}) / 6 = rhs_i`` with mirrored ends); the two end values are
    then met exactly by adding the homogeneous solutions ``alpha l^i + beta l^(k-1-i)``
    (``l = sqrt(3) - 2``), which fall below double precision 28 rows from their end.
    """
    import scipy.ndimage

    k = rhs.shape[-1]
    if out is None:
        out = np.empty(rhs.shape)
    scipy.ndimage.spline_filter1d(rhs, order=3, axis=-1, output=out, mode="mirror")
    p = out
    e = _LAMBDA ** (k - 1)
    # alpha + e beta = rhs_0 - P_0 ; e alpha + beta = rhs_{k-1} - P_{k-1}
    r0 = rhs[:, 0] - p[:, 0]
    r1 = rhs[:, k - 1] - p[:, k - 1]
    det = 1.0 - e * e
    alpha = (r0 - e * r1) / det
    beta = (r1 - e * r0) / det
    h = min(k, 40)
    decay = _LAMBDA ** np.arange(h)
    p[:, :h] += alpha[:, None] * decay
    p[:, k - h :] += beta[:, None] * decay[::-1]
    return p


def constant_rate_revolutions(
    n_samples: int, fs: float, shaft_hz: float, phase_rad: float = 0.0
) -> int:
    """Complete revolutions in ``n_samples`` at ``shaft_hz`` from the angle ``phase_rad``."""
    last = 2 * np.pi * shaft_hz * (n_samples - 1) / fs - phase_rad  # shaft_angle's last sample
    return math.floor(last / (2 * np.pi))


def tsa_constant_rate(
    spline: UniformCubicSpline,
    fs: float,
    shaft_hz: float,
    *,
    samples_per_rev: int,
    n_records: int,
    compiled: bool = True,
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """The time-synchronous average at a constant rate, without the resampled record.

    The same numbers as :func:`resample_constant_rate` followed by
    :func:`processing.condition.tsa_of_revolutions` (to summation rounding): the spline is
    evaluated a few revolutions at a time (a piece fits the CPU cache) and summed into the
    record sums at once.

    Parameters
    ----------
    spline : UniformCubicSpline
        The record's spline, ``(n_channels, n)``, sampled at ``fs``.
    fs : float
        Sample rate (Hz).
    shaft_hz : float
        The constant shaft rate (Hz).
    samples_per_rev : int
        Points per revolution.
    n_records : int
        Consecutive equal groups of revolutions (the remainder counts in the average only).
    compiled : bool
        Sum in the compiled kernel (:mod:`processing.tsa_kernel`, the default) or with numpy
        (the reference it is held to, bit for bit).

    Returns
    -------
    signal : ndarray, shape (n_channels, samples_per_rev)
        The average over every complete revolution.
    records : ndarray, shape (n_channels, n_records, samples_per_rev)
        The average of each group.
    n_revolutions : int
    """
    n = spline.n
    n_rev = constant_rate_revolutions(n, fs, shaft_hz)
    if not 1 <= n_records <= n_rev:
        raise ProcessingError(f"n_records must be in 1..{n_rev} (revolutions), got {n_records}")
    p = samples_per_rev
    per = n_rev // n_records
    nch = spline.y.shape[0]
    sums = np.zeros((nch, n_records + 1, p))  # the last row: the revolutions left over
    piece = max(1, (1 << 16) // (p * nch))  # revolutions per evaluation (~64 Ki values)
    step = 2 * np.pi * shaft_hz / fs
    if compiled:
        from processing.tsa_kernel import revolution_sums

    for g in range(n_records + 1):
        r0, r1 = (g * per, (g + 1) * per) if g < n_records else (n_records * per, n_rev)
        if compiled:  # the same arithmetic, without the resampled values stored
            row = np.zeros((nch, p))
            revolution_sums(spline.y, spline.m6, step, p, r0, r1, piece, row)
            sums[:, g] += row
            continue
        for a in range(r0, r1, piece):
            b = min(a + piece, r1)
            k = np.arange(a * p, b * p)
            u = 2 * np.pi * k / p / step
            sums[:, g] += spline(u).reshape(nch, b - a, p).sum(axis=1)
    signal = sums.sum(axis=1) / n_rev
    return signal, sums[:, :n_records] / per, n_rev


def resample_constant_rate(
    x: ArrayLike,
    fs: float,
    shaft_hz: float,
    *,
    samples_per_rev: int,
    phase_rad: float = 0.0,
    spline: UniformCubicSpline | None = None,
) -> NDArray[np.float64]:
    """Resample ``x`` at uniform angle of a shaft turning at a constant ``shaft_hz``.

    The result of :func:`angular_resample` with a constant rate: ``(n_revolutions,
    samples_per_rev)`` for 1-D ``x``, ``(n_channels, n_revolutions, samples_per_rev)`` for
    ``(n_channels, n)``; revolution ``r`` covers angles ``[2 pi r, 2 pi (r + 1))`` from
    ``phase_rad``.

    Parameters
    ----------
    x : array_like, shape (n,) or (n_channels, n)
        The signal (any unit), sampled at ``fs``.
    fs : float
        Sample rate (Hz).
    shaft_hz : float
        The constant shaft rate (Hz).
    samples_per_rev : int
        Points per revolution.
    phase_rad : float
        Shaft angle (rad) of the first revolution's start before the first sample.
    spline : UniformCubicSpline, optional
        The spline of ``x`` when the caller has it already (several shafts of one record).
    """
    if not shaft_hz > 0:
        raise ProcessingError(f"shaft_hz must be > 0, got {shaft_hz!r}")
    arr = np.asarray(x, dtype=np.float64)
    n = arr.shape[-1]
    n_rev = constant_rate_revolutions(n, fs, shaft_hz, phase_rad)
    if n_rev < 1:
        raise ProcessingError(
            f"record shorter than one shaft revolution ({n / fs:.3g} s, "
            f"{(2 * np.pi * shaft_hz * (n - 1) / fs - phase_rad) / (2 * np.pi):.3g} rev)"
        )
    if n < 4:  # too short for the uniform form: the general spline (linear, parabola)
        theta = shaft_angle(shaft_hz, n, fs) - phase_rad
        return resample_uniform_angle(arr, theta, samples_per_rev)
    sp = spline if spline is not None else UniformCubicSpline(arr)
    grid = 2 * np.pi * np.arange(n_rev * samples_per_rev) / samples_per_rev
    out = sp((grid + phase_rad) / (2 * np.pi * shaft_hz / fs))
    return out.reshape(*out.shape[:-1], n_rev, samples_per_rev)


def resample_uniform_angle(
    x: NDArray[np.float64], theta_rad: NDArray[np.float64], samples_per_rev: int, what: str = ""
) -> NDArray[np.float64]:
    """Cubic-spline ``x`` at uniform angle: ``(n_revolutions, samples_per_rev)``.

    Revolution ``r`` covers ``theta_rad`` in ``[2 pi r, 2 pi (r+1))``; only complete
    revolutions are returned. ``what`` prefixes the revolution count in the error message.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The signal (any unit).
    theta_rad : ndarray, shape (n,)
        Shaft angle at every sample (rad), increasing.
    samples_per_rev : int
        Points per revolution.
    what : str
        Context for the error message (e.g. the record's duration).
    """
    n_rev = math.floor(theta_rad[-1] / (2 * np.pi))
    if n_rev < 1:
        raise ProcessingError(
            f"record shorter than one shaft revolution ({what}"
            f"{theta_rad[-1] / (2 * np.pi):.3g} rev)"
        )
    grid = 2 * np.pi * np.arange(n_rev * samples_per_rev) / samples_per_rev
    out = scipy.interpolate.CubicSpline(theta_rad, x)(grid)
    return np.asarray(out, dtype=np.float64).reshape(n_rev, samples_per_rev)


@dataclass(frozen=True)
class OrderSpectrum:
    """Peak-amplitude spectrum over shaft orders (cycles per revolution)."""

    orders: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    resolution_orders: float
    n_revolutions: int
    samples_per_rev: int
    window: str


def order_spectrum(
    x: ArrayLike,
    fs: float,
    shaft_hz: float | ArrayLike,
    *,
    samples_per_rev: int = 256,
    window: WindowName = "flattop",
    revs_per_segment: int | None = None,
) -> OrderSpectrum:
    """Order spectrum by computed order tracking (angular resampling, then an FFT).

    ``revs_per_segment`` averages segments of that many revolutions (default: one segment of
    all complete revolutions). Orders up to ``samples_per_rev / 2``.
    """
    rev = angular_resample(x, fs, shaft_hz, samples_per_rev=samples_per_rev)
    per = revs_per_segment or rev.shape[0]
    if per > rev.shape[0]:
        raise ProcessingError(
            f"revs_per_segment {per} exceeds the {rev.shape[0]} complete revolutions recorded"
        )
    flat = rev.reshape(-1)
    spec = amplitude_spectrum(
        flat, float(samples_per_rev), window=window, nperseg=per * samples_per_rev
    )
    return OrderSpectrum(
        orders=spec.freqs_hz,
        amplitude=spec.amplitude,
        resolution_orders=1.0 / per,
        n_revolutions=rev.shape[0],
        samples_per_rev=samples_per_rev,
        window=window,
    )
