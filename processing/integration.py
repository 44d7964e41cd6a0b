"""Acceleration -> velocity -> displacement, in the time domain and in the frequency domain.

Time domain (the seed bench's method): the trapezoidal rule, with drift removed by a
Butterworth high-pass after each integration,

    v = HP(I(a)),  d = HP(I(v)),   I: y[n] = y[n-1] + (x[n] + x[n-1]) / (2 fs)

run as one ``scipy.signal.sosfilt`` cascade per quantity (the trapezoid is the first-order
section ``[1/2fs, 1/2fs, 0, 1, -1, 0]``), causal and stateful, so arbitrarily long records
are integrated block by block with identical results. A DC offset in ``a`` integrates to a
ramp that the (order >= 2) high-pass removes, so no high-pass is needed before the first
integration.

Accuracy: the causal Butterworth of order N attenuates by 1/sqrt(1 + (f_c/f)^(2N)), i.e.
0.2 % per high-pass at f = 2 f_c for N = 4 (0.4 % for displacement, which passes two). The
trapezoid's own gain is (w T/2) / tan(w T/2): 1 % low at f = 0.055 fs (450 Hz at 8192 Hz),
2.7 % low at 736 Hz. Use :func:`integrate_frequency` (exact omega arithmetic) for amplitudes of
lines near Nyquist; the analysis computes band RMS values that way. The high-pass also shifts
phase (about 0.4 rad at 2 f_c), which changes peak-to-peak values of multi-tone signals near
f_c slightly.

Frequency domain: ``V(f) = A(f) / (j 2 pi f)`` and ``D(f) = -A(f) / (2 pi f)^2`` inside
``band_hz``, zero outside, over the whole record (periodic extension: use records with an
integer number of periods or accept leakage at the ends).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from gearbench_core.errors import require
from processing.errors import ProcessingError
from processing.spectra import _check_signal


@dataclass(frozen=True)
class IntegrationResult:
    """Velocity and displacement with their units and the band that was kept.

    Attributes
    ----------
    velocity : ndarray
        Velocity (m/s if the input was m/s^2).
    displacement : ndarray
        Displacement (m).
    band_hz : (float, float)
        Lower and upper band edge (Hz). Time domain: (high-pass corner, fs/2).
    method : str
        How it was computed, for the feature table's ``method`` column.
    velocity_unit, displacement_unit : str
    """

    velocity: NDArray[np.float64]
    displacement: NDArray[np.float64]
    band_hz: tuple[float, float]
    method: str
    velocity_unit: str = "m/s"
    displacement_unit: str = "m"


@functools.lru_cache(maxsize=32)
def _integrator_sos(fs: float, highpass_hz: float, order: int) -> NDArray[np.float64]:
    """The trapezoid and the Butterworth high-pass as one SOS cascade (cached; copy to use).

    The design is the same for every analysis at one (fs, corner, order); designing it costs
    about 1 ms, so it is made once per process.
    """
    hp = scipy.signal.butter(order, highpass_hz, btype="highpass", fs=fs, output="sos")
    # The trapezoid y[n] = y[n-1] + (x[n] + x[n-1]) / (2 fs) as a first-order section:
    # one sosfilt call per quantity (its cost hardly depends on the number of sections).
    trap = np.array([[0.5 / fs, 0.5 / fs, 0.0, 1.0, -1.0, 0.0]])
    sos = np.vstack([trap, hp])
    sos.setflags(write=False)
    return sos


def _check_corner(fs: float, highpass_hz: float, order: int) -> None:
    require(math.isfinite(fs) and fs > 0, "fs", fs, "> 0 (Hz)", error=ProcessingError)
    require(
        0 < highpass_hz < fs / 2,
        "highpass_hz",
        highpass_hz,
        f"in (0, fs/2 = {fs / 2:g}) Hz",
        error=ProcessingError,
    )
    require(
        order >= 2 and order % 2 == 0, "order", order, "an even integer >= 2", error=ProcessingError
    )


class TimeIntegrator:
    """Stateful trapezoidal integration with high-pass drift removal, for block-wise use.

    Parameters
    ----------
    n_channels : int
    fs : float
        Sample rate (Hz).
    highpass_hz : float
        Corner of the Butterworth high-pass applied after each integration (Hz).
    order : int
        High-pass order (even; 4 keeps the loss at 2 f_c to 0.2 % per stage).
    """

    def __init__(self, n_channels: int, fs: float, *, highpass_hz: float, order: int = 4) -> None:
        _check_corner(fs, highpass_hz, order)
        self.fs = float(fs)
        self.highpass_hz = float(highpass_hz)
        self.order = int(order)
        self._sos = _integrator_sos(
            self.fs, self.highpass_hz, self.order
        ).copy()  # sosfilt: writable
        self._zi_v = np.zeros((self._sos.shape[0], n_channels, 2))
        self._zi_d = np.zeros_like(self._zi_v)
        self.n_channels = n_channels

    @property
    def method(self) -> str:
        """How the integration is done, in words (for reports)."""
        return (
            f"trapezoidal rule + causal Butterworth high-pass order {self.order} at "
            f"{self.highpass_hz:g} Hz after each integration"
        )

    def process(self, acc: NDArray[np.floating]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Integrate the next block ``(n_channels, n)``; returns (velocity, displacement)."""
        from processing.integration_kernel import integrate_pair, integrate_pair3

        a = np.asarray(acc)
        if a.dtype not in (np.float32, np.float64) or a.ndim != 2:
            a = np.atleast_2d(np.asarray(acc, dtype=np.float64))
        if a.shape[0] != self.n_channels:
            raise ProcessingError(
                f"block has {a.shape[0]} channels, the integrator was made for {self.n_channels}"
            )
        a = np.ascontiguousarray(a)
        v = np.empty(a.shape, dtype=np.float64)
        d = np.empty(a.shape, dtype=np.float64)
        # bit-identical to two scipy.signal.sosfilt calls (see processing.integration_kernel)
        kernel = integrate_pair3 if self._sos.shape[0] == 3 else integrate_pair
        kernel(self._sos, a, self._zi_v, self._zi_d, v, d)
        return v, d

    def process_sums(self, acc: NDArray[np.floating], skip: int) -> NDArray[np.float64] | None:
        """Integrate the next block keeping only the power sums of its samples from ``skip``.

        ``out[q, :, c]``: (sum, sum of squares, min, max) of velocity (``q = 0``) and
        displacement (``q = 1``) of channel ``c`` (see
        :func:`processing.integration_kernel.integrate_pair3_sums`), for the analysis' moments;
        the filter states advance as in :meth:`process`. None when the cascade is not the
        three-section one that kernel is for (then call :meth:`process`) or the block is not a
        float array of this integrator's channels.
        """
        a = np.asarray(acc)
        if (
            self._sos.shape[0] != 3
            or a.dtype not in (np.float32, np.float64)
            or a.ndim != 2
            or a.shape[0] != self.n_channels
        ):
            return None
        from processing.integration_kernel import LANES, integrate_pair3_sums, sums4_kernel

        a = np.ascontiguousarray(a)
        out = np.empty((2, 4, self.n_channels))
        kernel4 = sums4_kernel()
        if kernel4 is None:
            integrate_pair3_sums(self._sos, a, self._zi_v, self._zi_d, skip, out)
            return out
        # four channels side by side (the last group padded with copies of its last channel,
        # whose results are dropped): the same doubles as the channel-by-channel kernel, which
        # widens each float32 sample to float64 exactly as this copy does
        a = a.astype(np.float64, copy=False)
        nch = self.n_channels
        for c0 in range(0, nch, LANES):
            lanes = [min(c, nch - 1) for c in range(c0, c0 + LANES)]
            real = min(LANES, nch - c0)
            z = np.empty((2, 6, LANES))
            for q, zi in enumerate((self._zi_v, self._zi_d)):
                z[q] = zi[:, lanes, :].transpose(0, 2, 1).reshape(6, LANES)
            o = np.empty((2, 4, LANES))
            kernel4(self._sos, a[lanes[0]], a[lanes[1]], a[lanes[2]], a[lanes[3]], z, skip, o)
            out[:, :, c0 : c0 + real] = o[:, :, :real]
            for q, zi in enumerate((self._zi_v, self._zi_d)):
                zi[:, c0 : c0 + real, :] = z[q].reshape(3, 2, LANES).transpose(0, 2, 1)[:, :real]
        return out

    def settle_samples(self) -> int:
        """Samples after which the start transient has decayed below 1e-3 (rule of thumb)."""
        # Butterworth high-pass impulse responses decay with time constant ~ order/(2 pi f_c);
        # two cascaded stages: about 2 * 7 time constants.
        return math.ceil(14 * self.order / (2 * math.pi * self.highpass_hz) * self.fs)


def integrate_time(
    acc: ArrayLike, fs: float, *, highpass_hz: float = 5.0, order: int = 4, axis: int = -1
) -> IntegrationResult:
    """Velocity and displacement by the trapezoidal rule with high-pass drift removal.

    Parameters
    ----------
    acc : array_like
        Acceleration (m/s^2), time along ``axis``.
    fs : float
        Sample rate (Hz).
    highpass_hz : float
        Butterworth corner (Hz); amplitudes are within 1 % above ``2 * highpass_hz`` (see the
        module notes for the trapezoid's own error near Nyquist).
    order : int
        High-pass order (even).
    axis : int
        Time axis.

    Returns
    -------
    IntegrationResult
        Same shape as ``acc``; the first :meth:`TimeIntegrator.settle_samples` samples carry the
        filters' start transient.

    Examples
    --------
    10 m/s^2 at 80 Hz: the velocity amplitude is ``a / (2 pi f)`` (m/s) once the high-pass
    has settled (the second of two seconds):

    >>> import numpy as np
    >>> fs = 10240.0
    >>> t = np.arange(20480) / fs
    >>> r = integrate_time(10.0 * np.sin(2 * np.pi * 80.0 * t), fs)
    >>> v_peak = float(np.max(np.abs(r.velocity[10240:])))
    >>> round(v_peak / (10.0 / (2 * np.pi * 80.0)), 2)
    1.0
    """
    a = np.moveaxis(np.asarray(acc, dtype=np.float64), axis, -1)
    _check_signal(a, "acc")
    lead = a.shape[:-1]
    flat = a.reshape(-1, a.shape[-1])
    integ = TimeIntegrator(flat.shape[0], fs, highpass_hz=highpass_hz, order=order)
    v, d = integ.process(flat)
    v = np.moveaxis(v.reshape(*lead, -1), -1, axis)
    d = np.moveaxis(d.reshape(*lead, -1), -1, axis)
    return IntegrationResult(v, d, (float(highpass_hz), fs / 2.0), integ.method)


def integrate_frequency(
    acc: ArrayLike, fs: float, *, band_hz: tuple[float, float] = (10.0, 1000.0), axis: int = -1
) -> IntegrationResult:
    """Velocity and displacement by omega arithmetic on the FFT of the whole record.

    ``V = A / (j w)``, ``D = -A / w^2`` for ``band_hz[0] <= f <= band_hz[1]``, zero elsewhere
    (the mean is removed). Exact for periodic records; the band is recorded in the result.
    """
    lo, hi = band_hz
    if not 0 < lo < hi <= fs / 2:
        raise ProcessingError(
            f"band_hz must satisfy 0 < lo < hi <= fs/2 = {fs / 2:g}, got {band_hz}"
        )
    a = np.moveaxis(np.asarray(acc, dtype=np.float64), axis, -1)
    _check_signal(a, "acc")
    n = a.shape[-1]
    if n < 2 * fs / lo:
        raise ProcessingError(
            f"record too short for the requested band: {n} samples ({n / fs:.3g} s) resolve "
            f"{fs / n:.3g} Hz, need at least 2 / band_hz[0] = {2 / lo:.3g} s"
        )
    spec = scipy.fft.rfft(a, axis=-1)
    f = scipy.fft.rfftfreq(n, 1.0 / fs)
    w = 2 * np.pi * f
    keep = (f >= lo) & (f <= hi)
    inv_jw = np.zeros_like(f, dtype=np.complex128)
    inv_jw[keep] = 1.0 / (1j * w[keep])
    v = scipy.fft.irfft(spec * inv_jw, n=n, axis=-1)
    d = scipy.fft.irfft(spec * inv_jw * inv_jw, n=n, axis=-1)
    method = f"frequency-domain omega arithmetic, band {lo:g}-{hi:g} Hz (rectangular)"
    return IntegrationResult(
        np.moveaxis(v, -1, axis), np.moveaxis(d, -1, axis), (float(lo), float(hi)), method
    )
