"""Mesh-line detection: sub-bin line fits, noise floor, tachometer-free speed, sidebands.

Line model. In an averaged amplitude spectrum (``processing.spectra.Spectrum``) a steady tone
of peak amplitude ``A`` at ``f0`` gives, in bin ``k``, the mean power
``P_k = A^2 K(k - f0/df)^2 + N`` with ``K`` the window's exact kernel
(:func:`processing.spectra.window_kernel`) and ``N`` the local noise power per bin. For a given
``f0`` the least-squares ``A^2 = sum (P_k - N) K_k^2 / sum K_k^4`` over the main-lobe bins;
:func:`fit_line` minimises the residual over ``f0`` (scipy's bounded Brent search, compiled in
:mod:`processing.line_fit_kernel`), which
locates a flat-top line to better than 0.01 bin and corrects the scalloping of any window.

Noise floor: the median of ``P`` over bins near the line that lie outside every expected line's
main lobe, divided by the median/mean ratio of the averaged-periodogram distribution
(Gamma with shape = number of averages), so it estimates the mean noise power per bin.
Significance: ``snr_db = 10 log10(A^2 / N)``.

Speed: a comb search over candidate mesh frequencies scores, for each candidate, the clipped
SNR (dB) at harmonics ``h f_m`` (weight 1/h) and at their first shaft-rate sidebands; the best
candidate is refined by line fits of every significant harmonic, combined as
``f_m = sum(w_h f_h / h) / sum(w_h)`` with ``w_h = h^2 A_h^2 / N_h`` (inverse variance).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.ndimage
import scipy.optimize
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from processing.errors import ProcessingError
from processing.spectra import (
    MAIN_LOBE_HALF_WIDTH_BINS,
    WindowName,
    _check_signal,
    _check_window,
    get_window,
    window_kernel,
)

Shaft = str  # "pinion" | "gear"


@dataclass(frozen=True)
class LineFit:
    """A fitted spectral line: frequency (Hz), peak amplitude (unit), noise power, SNR."""

    frequency_hz: float
    amplitude: float
    noise_power: float
    snr_db: float
    residual: float  # relative rms misfit of the kernel model over the fitted bins


#: Bins either side of the centre's nearest bin that a line fit uses, per window.
_FIT_HALF = {"boxcar": 1, "hann": 1, "flattop": 2}


def _fit_bins(window: str, centre_bin: float) -> NDArray[np.int64]:
    half = _FIT_HALF[window]
    k0 = round(centre_bin)
    return np.arange(k0 - half, k0 + half + 1)


def _ls_amplitude2(
    p: NDArray[np.float64], kern: NDArray[np.float64], noise: float
) -> tuple[float, float]:
    k2 = kern * kern
    excess = p - noise  # computed once: the same array both sums used to compute
    a2 = float((excess * k2).sum() / max((k2 * k2).sum(), 1e-300))
    a2 = max(a2, 0.0)
    res = float(((excess - a2 * k2) ** 2).sum())
    return a2, res


def fit_line(
    power: NDArray[np.float64],
    df: float,
    nperseg: int,
    window: WindowName,
    f_guess: float,
    *,
    noise_power: float = 0.0,
    fit_frequency: bool = True,
    search_bins: float = 0.75,
) -> LineFit:
    """Fit one line to an averaged power spectrum (see the module notes).

    Parameters
    ----------
    power : ndarray, shape (n_bins,)
        Mean squared peak-amplitude spectrum (``Spectrum.power`` of one channel).
    df : float
        Bin spacing (Hz).
    nperseg : int
        Segment length the spectrum was computed with (sets the kernel).
    window : str
    f_guess : float
        Expected line frequency (Hz).
    noise_power : float
        Noise power per bin to subtract (same unit as ``power``).
    fit_frequency : bool
        If False the frequency stays at ``f_guess`` and only the amplitude is fitted.
    search_bins : float
        Half-width of the frequency search around ``f_guess`` (bins).
    """
    n_bins = power.shape[-1]
    centre = f_guess / df
    if fit_frequency:
        search = _centre_search(power, window, nperseg, noise_power)
        lo, hi = centre - search_bins, centre + search_bins
        for _ in range(4):  # re-centre while the optimum sits on a bound (guess off by > 1 bin)
            centre = search(lo, hi)
            if min(centre - lo, hi - centre) > 1e-3:
                break
            lo, hi = centre - search_bins, centre + search_bins
    bins = _fit_bins(window, centre)
    bins = bins[(bins >= 0) & (bins < n_bins)]
    a2, res = _ls_amplitude2(
        power[bins], window_kernel(window, nperseg, bins - centre), noise_power
    )
    scale = float(np.sqrt(np.mean(power[bins] ** 2))) if bins.size else 1.0
    snr = 10 * math.log10(a2 / noise_power) if noise_power > 0 and a2 > 0 else math.inf
    if a2 <= 0:
        snr = -math.inf
    return LineFit(
        frequency_hz=centre * df,
        amplitude=math.sqrt(a2),
        noise_power=noise_power,
        snr_db=snr,
        residual=math.sqrt(res / max(len(bins), 1)) / scale if scale > 0 else 0.0,
    )


#: The frequency search's tolerance (bins): scipy's ``xatol`` of the bounded Brent search.
CENTRE_XATOL = 1e-5


def _centre_search(
    power: NDArray[np.float64], window: WindowName, nperseg: int, noise_power: float
) -> Callable[[float, float], float]:
    """``(lo, hi) -> centre`` (bins) minimising the kernel misfit in that interval.

    The compiled bounded Brent search of :mod:`processing.line_fit_kernel`, or scipy's (the
    reference) when the power is not a float64 vector or ``GEARBENCH_LINE_FIT=scipy``.
    """
    p = np.ascontiguousarray(power)
    if p.dtype != np.float64 or p.ndim != 1 or os.environ.get("GEARBENCH_LINE_FIT") == "scipy":
        return functools.partial(_scipy_centre, power, window, nperseg, noise_power)
    from processing.line_fit_kernel import bounded_centre

    coeffs = np.asarray(_check_window(window), dtype=np.float64)
    half = _FIT_HALF[window]
    n = int(nperseg)
    noise = float(noise_power)
    scratch = np.empty((2, 2 * half + 1))
    return lambda lo, hi: float(
        bounded_centre(p, coeffs, n, half, noise, lo, hi, CENTRE_XATOL, scratch)
    )


def _scipy_centre(
    power: NDArray[np.float64],
    window: WindowName,
    nperseg: int,
    noise_power: float,
    lo: float,
    hi: float,
) -> float:
    """The reference search: ``scipy.optimize.minimize_scalar`` on the numpy misfit."""
    n_bins = power.shape[-1]

    def misfit(c: float) -> float:
        bins = _fit_bins(window, c)
        bins = bins[(bins >= 0) & (bins < n_bins)]
        kern = window_kernel(window, nperseg, bins - c)
        return _ls_amplitude2(power[bins], kern, noise_power)[1]

    opt = scipy.optimize.minimize_scalar(
        misfit, bounds=(lo, hi), method="bounded", options={"xatol": CENTRE_XATOL}
    )
    return float(opt.x)


def fit_lines_fixed(
    power: NDArray[np.float64],
    df: float,
    nperseg: int,
    window: WindowName,
    freqs_hz: Sequence[float],
    *,
    noise_power: float = 0.0,
) -> list[LineFit]:
    """:func:`fit_line` with ``fit_frequency=False`` for many lines at once (same numbers).

    The kernels of every line come from one :func:`window_kernel` call; a line whose fit bins
    leave the spectrum is fitted on its own.
    """
    n_bins = power.shape[-1]
    half = {"boxcar": 1, "hann": 1, "flattop": 2}[window]
    centres = [f / df for f in freqs_hz]
    k0 = np.array([round(c) for c in centres], dtype=np.int64)
    bins = k0[:, None] + np.arange(-half, half + 1)[None, :]
    inside = (bins[:, 0] >= 0) & (bins[:, -1] < n_bins) if bins.size else np.zeros(0, bool)
    out: list[LineFit | None] = [None] * len(centres)
    rows = np.flatnonzero(inside)
    if rows.size:
        b = bins[rows]
        c = np.array(centres)[rows]
        kern = window_kernel(window, nperseg, b - c[:, None])
        p = power[b]
        k2 = kern * kern
        a2s = np.sum((p - noise_power) * k2, axis=-1) / np.maximum(np.sum(k2 * k2, axis=-1), 1e-300)
        a2s = np.maximum(a2s, 0.0)
        ress = np.sum((p - noise_power - a2s[:, None] * k2) ** 2, axis=-1)
        scales = np.sqrt(np.mean(p**2, axis=-1))
        for j, r in enumerate(rows):
            out[r] = _line_fit(
                c[j] * df, float(a2s[j]), float(ress[j]), float(scales[j]), b.shape[1], noise_power
            )
    for r in np.flatnonzero(~inside):
        out[r] = fit_line(
            power,
            df,
            nperseg,
            window,
            freqs_hz[int(r)],
            noise_power=noise_power,
            fit_frequency=False,
        )
    return [o for o in out if o is not None]


def _line_fit(
    f_hz: float, a2: float, res: float, scale: float, n_fit: int, noise_power: float
) -> LineFit:
    snr = 10 * math.log10(a2 / noise_power) if noise_power > 0 and a2 > 0 else math.inf
    if a2 <= 0:
        snr = -math.inf
    return LineFit(
        frequency_hz=f_hz,
        amplitude=math.sqrt(a2),
        noise_power=noise_power,
        snr_db=snr,
        residual=math.sqrt(res / max(n_fit, 1)) / scale if scale > 0 else 0.0,
    )


def noise_power_floor(
    power: NDArray[np.float64],
    df: float,
    centre_hz: float,
    *,
    half_width_hz: float,
    exclude_hz: Sequence[float] = (),
    window: WindowName = "flattop",
    averages: int = 1,
) -> float:
    """Mean noise power per bin near ``centre_hz``, from the median of line-free bins.

    Bins within the main lobe (plus one bin) of any frequency in ``exclude_hz`` are left out.
    The median of an average of ``averages`` periodogram bins is below its mean; the result is
    divided by ``gamma(averages).median() / averages`` to estimate the mean.
    """
    n_bins = power.shape[-1]
    lo = max(1, int((centre_hz - half_width_hz) / df))
    hi = min(n_bins, int((centre_hz + half_width_hz) / df) + 1)
    idx = np.arange(lo, hi)
    guard = MAIN_LOBE_HALF_WIDTH_BINS[window] + 1
    # every excluded line at once: the same bin offsets as one pass per line
    ex_bins = np.asarray(exclude_hz, dtype=np.float64).reshape(-1) / df
    mask = (np.abs(idx[None, :] - ex_bins[:, None]) > guard).all(axis=0)
    vals = power[idx[mask]] if mask.sum() >= 8 else power[idx]
    if vals.size == 0:
        return 0.0
    return float(np.median(vals)) / _median_over_mean(max(averages, 1))


@functools.lru_cache(maxsize=256)
def _median_over_mean(averages: int) -> float:
    """Median over mean of a mean of ``averages`` exponential variables (Gamma(averages))."""
    return float(scipy.stats.gamma(averages).median()) / averages


def snr_spectrum_db(
    power: NDArray[np.float64], *, floor_bins: int = 257, only: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """Power over its running median (dB, clipped at 0), for comb searches.

    With ``only`` (a mask of bins, e.g. :func:`comb_read_bins`) the median runs over those
    bins' neighbourhoods alone and every other bin reads 0; the masked bins hold the same
    numbers as without it (each median sees the same ``floor_bins`` bins, the spectrum's
    ends repeated as before).
    """
    if only is None:
        floor = scipy.ndimage.median_filter(power, size=floor_bins, mode="nearest")
        snr = 10 * np.log10(np.maximum(power, 1e-300) / np.maximum(floor, 1e-300))
        return np.maximum(snr, 0.0)
    out = np.zeros(power.shape[-1])
    reach = floor_bins // 2
    for a, b in _runs(only, gap=2 * reach):
        lo, hi = max(0, a - reach), min(power.shape[-1], b + reach)
        out[a:b] = snr_spectrum_db(power[lo:hi], floor_bins=floor_bins)[a - lo : b - lo]
    return out


def _runs(mask: NDArray[np.bool_], *, gap: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of the runs of True in ``mask``, runs closer than ``gap`` merged."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) > gap)
    starts = np.concatenate(([idx[0]], idx[cut + 1]))
    stops = np.concatenate((idx[cut], [idx[-1]])) + 1
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _comb_candidates(f_lo: float, f_hi: float, df: float, n_harmonics: int) -> NDArray[np.float64]:
    if not 0 < f_lo < f_hi:
        raise ProcessingError(f"comb search range must satisfy 0 < f_lo < f_hi, got {f_lo}, {f_hi}")
    return np.arange(f_lo, f_hi, df / n_harmonics)


def _comb_lines(
    cands: NDArray[np.float64], teeth: tuple[int, int], n_harmonics: int
) -> Iterator[tuple[int, NDArray[np.float64], list[tuple[NDArray[np.float64], ...]]]]:
    """Per harmonic ``h``: ``(h, h f, [(h f + f / z, h f - f / z) per teeth number z])``."""
    for h in range(1, n_harmonics + 1):
        line = h * cands
        yield h, line, [(line + cands / z, line - cands / z) for z in teeth]


def _comb_bin(
    freqs: NDArray[np.float64], df: float, f_max: float, n_bins: int
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """The bin nearest each frequency and whether it is read (in the spectrum, <= f_max)."""
    k = np.rint(freqs / df).astype(np.int64)
    return k, (freqs <= f_max) & (k >= 0) & (k < n_bins)


def comb_read_bins(
    n_bins: int,
    df: float,
    *,
    f_lo: float,
    f_hi: float,
    f_max: float,
    teeth_pinion: int,
    teeth_gear: int,
    n_harmonics: int = 3,
) -> NDArray[np.bool_]:
    """The bins whose SNR :func:`comb_search` with these arguments reads (a mask).

    Each line's bin and its two neighbours (the search takes the largest of the three).
    """
    cands = _comb_candidates(f_lo, f_hi, df, n_harmonics)
    need = np.zeros(n_bins + 2, dtype=bool)  # one spare bin each side for the neighbours
    for _, line, pairs in _comb_lines(cands, (teeth_pinion, teeth_gear), n_harmonics):
        for f in (line, *(g for pair in pairs for g in pair)):
            k, ok = _comb_bin(f, df, f_max, n_bins)
            for d in (0, 1, 2):
                need[k[ok] + d] = True
    return need[1:-1]


def comb_search(
    snr_db: NDArray[np.float64],
    df: float,
    *,
    f_lo: float,
    f_hi: float,
    f_max: float,
    teeth_pinion: int,
    teeth_gear: int,
    n_harmonics: int = 3,
) -> float:
    """Mesh frequency (Hz, bin accuracy) maximising the harmonic + sideband comb score.

    ``snr_db`` is a clipped SNR spectrum (sum over channels allowed). Candidates run from
    ``f_lo`` to ``f_hi`` in steps of ``df / n_harmonics``; lines above ``f_max`` score 0.
    """
    cands = _comb_candidates(f_lo, f_hi, df, n_harmonics)
    n_bins = snr_db.shape[-1]
    local = scipy.ndimage.maximum_filter1d(snr_db, size=3, mode="nearest")
    score = np.zeros_like(cands)

    def gather(freqs: NDArray[np.float64]) -> NDArray[np.float64]:
        k, ok = _comb_bin(freqs, df, f_max, n_bins)
        out = np.zeros_like(freqs)
        out[ok] = local[k[ok]]
        return out

    for h, line, pairs in _comb_lines(cands, (teeth_pinion, teeth_gear), n_harmonics):
        score += gather(line) / h
        for up, down in pairs:
            score += 0.5 * (gather(up) + gather(down)) / h
    if not np.any(score > 0):
        raise ProcessingError(
            f"no mesh line found between {f_lo:.4g} and {f_hi:.4g} Hz: the spectrum has no "
            "line above its noise floor there (dead channel or wrong speed range?)"
        )
    return float(cands[int(np.argmax(score))])


def refine_tone(
    x: ArrayLike,
    fs: float,
    f_guess: float,
    *,
    window: WindowName = "hann",
    search_hz: float | None = None,
) -> tuple[float, float]:
    """Frequency (Hz) and peak amplitude of a tone by maximising the windowed DTFT magnitude.

    ``|sum w[n] x[n] exp(-2j pi f n / fs)|`` is maximised over ``f`` within ``search_hz``
    (default one bin, fs/len(x)) of ``f_guess``; amplitude ``2 |X(f)| / sum(w)``.

    The DTFT near ``f_guess`` comes from :class:`_ZoomedDTFT` (the signal mixed down once,
    then per-block Taylor moments): each evaluation of the bounded search costs microseconds
    instead of a full-length complex exponential, and agrees with the direct sum to rounding.
    """
    arr = np.asarray(x, dtype=np.float64)
    _check_signal(arr)
    if arr.ndim != 1:
        raise ProcessingError(f"x must be 1-D, got shape {arr.shape}")
    n = arr.size
    w = get_window(window, n)
    xw = arr * w
    width = search_hz if search_hz is not None else fs / n
    dtft = _ZoomedDTFT(xw, fs, f_guess, width)

    def neg_mag(f: float) -> float:
        return -abs(dtft(f))

    opt = scipy.optimize.minimize_scalar(
        neg_mag,
        bounds=(f_guess - width, f_guess + width),
        method="bounded",
        options={"xatol": 1e-9 * max(f_guess, 1.0)},
    )
    f0 = float(opt.x)
    return f0, 2.0 * -neg_mag(f0) / float(np.sum(w))


class _ZoomedDTFT:
    """``X(f) = sum_n x[n] exp(-2j pi f n / fs)`` for ``|f - f_c| <= width``, evaluated cheaply.

    ``x`` is cut into ``B`` blocks of ``L`` samples, short enough that over one block the
    residual phase ``2 pi (f - f_c) tau`` (``tau`` the time from the block's centre) stays below
    ``_MAX_PHASE`` rad; then ``exp(-2j pi d tau) = sum_k (-2j pi d tau)^k / k!`` converges to
    double precision in ``_ORDER + 1`` terms, and ``X(f_c + d) = sum_b exp(-2j pi d T_b)
    sum_k mu_bk (-2j pi d tau_max)^k / k!`` with the block moments ``mu_bk = exp(-2j pi f_c
    b L / fs) sum_m x_bm exp(-2j pi f_c m / fs) (tau_m / tau_max)^k``: two real matrix
    products and ``B + L`` complex exponentials, instead of ``n`` per evaluation. A short
    signal (blocks under 16 samples) is summed directly.
    """

    _MAX_PHASE = 0.05
    _ORDER = 9  # 0.05^10 / 10! = 3e-20

    def __init__(self, x: NDArray[np.float64], fs: float, f_c: float, width: float) -> None:
        n = x.size
        self.fs, self.f_c = fs, f_c
        blocks = max(1, math.ceil(math.pi * abs(width) * n / fs / self._MAX_PHASE))
        length = -(-n // blocks)
        self.direct = length < 16
        if self.direct:
            self.x, self.t = x, np.arange(n) / fs
            return
        blocks = -(-n // length)
        flat = np.zeros(blocks * length)
        flat[:n] = x
        xb = flat.reshape(blocks, length)
        half = (length - 1) / 2
        m = np.arange(length)
        tau = (m - half) / half  # tau / tau_max
        powers = tau[:, None] ** np.arange(self._ORDER + 1)[None, :]
        g = np.exp(-2j * np.pi * f_c * m / fs)[:, None] * powers  # (length, order + 1)
        start = np.exp(-2j * np.pi * f_c * (np.arange(blocks) * length) / fs)
        self.mu = start[:, None] * (xb @ g.real + 1j * (xb @ g.imag))  # (blocks, order + 1)
        self.centres = (np.arange(blocks) * length + half) / fs
        self.tau_max = half / fs
        self.fact = np.array([1.0 / math.factorial(k) for k in range(self._ORDER + 1)])

    def __call__(self, f: float) -> complex:
        """X(f)."""
        if self.direct:
            return complex(np.dot(self.x, np.exp(-2j * np.pi * f * self.t)))
        d = f - self.f_c
        eps = -2j * np.pi * d * self.tau_max
        series = self.mu @ (self.fact * eps ** np.arange(self._ORDER + 1))
        return complex(np.dot(np.exp(-2j * np.pi * d * self.centres), series))
