"""Waveform metrics (block-wise), band RMS from spectra, ISO 20816-style zones, SER.

- RMS ``sqrt(mean x^2)``, peak ``max |x|``, peak-to-peak ``max x - min x``, crest factor
  ``peak / rms``, kurtosis ``n sum (x - xbar)^4 / [sum (x - xbar)^2]^2`` (Pearson: 3 for
  Gaussian). :class:`MomentAccumulator` merges per-block central moments (Pebay 2008), so an
  hour of samples gives the same numbers as one array, in bounded memory.
- Band RMS of velocity from an acceleration spectrum by omega arithmetic:
  ``v_rms^2 = sum_{lo <= f_k <= hi} PSD_a(f_k) / (2 pi f_k)^2 df``.
- Zones: ISO 10816-1 / 20816-1 broadband velocity RMS (10-1000 Hz) boundaries A/B, B/C, C/D
  in mm/s per machine class (I: small machines up to 15 kW; II: medium 15-75 kW or up to
  300 kW on special foundations; III: large, rigid foundations; IV: large, soft foundations):
  I 0.71/1.8/4.5, II 1.12/2.8/7.1, III 1.8/4.5/11.2, IV 2.8/7.1/18. These are the commonly
  quoted values (secondary sources; check the standard before an acceptance decision).
- SER (sideband energy ratio) of harmonic h and one shaft:
  ``sum_{n=1..N_sb} (A(h f_m + n f_s) + A(h f_m - n f_s)) / A(h f_m)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from processing.errors import ProcessingError

MachineClass = Literal["I", "II", "III", "IV"]

ISO_ZONE_LIMITS_MM_S: dict[str, tuple[float, float, float]] = {
    "I": (0.71, 1.8, 4.5),
    "II": (1.12, 2.8, 7.1),
    "III": (1.8, 4.5, 11.2),
    "IV": (2.8, 7.1, 18.0),
}


@dataclass(frozen=True)
class WaveformMetrics:
    """RMS, peak, peak-to-peak, crest factor, kurtosis, mean of one signal (signal unit)."""

    rms: float
    peak: float
    peak_to_peak: float
    crest_factor: float
    kurtosis: float
    mean: float
    n_samples: int


class MomentAccumulator:
    """Running count, mean, central moments 2..4, min, max and max |x| per channel."""

    def __init__(self, n_channels: int) -> None:
        self.n = 0
        self.mean = np.zeros(n_channels)
        self.m2 = np.zeros(n_channels)
        self.m3 = np.zeros(n_channels)
        self.m4 = np.zeros(n_channels)
        self.min = np.full(n_channels, np.inf)
        self.max = np.full(n_channels, -np.inf)

    def update(
        self,
        x: NDArray[np.floating],
        *,
        higher: bool = True,
        extremes: tuple[NDArray[np.floating], NDArray[np.floating]] | None = None,
    ) -> None:
        """Merge the block ``(n_channels, n)``.

        ``higher=False`` skips the 3rd/4th moments (and computes the 2nd from raw power sums,
        fine for zero-mean signals such as high-passed velocity); ``extremes`` passes the
        block's (min, max) per channel when the caller has them already.
        """
        nb = x.shape[-1]
        if nb == 0:
            return
        from processing.moments_kernel import block_moments

        xb = x if x.dtype in (np.float32, np.float64) else np.asarray(x, dtype=np.float64)
        sums = np.empty((4, xb.shape[0]))
        block_moments(xb, higher, sums)  # two passes, no temporaries (processing.moments_kernel)
        lo_b, hi_b = extremes if extremes is not None else (x.min(axis=-1), x.max(axis=-1))
        mb, m2b, m3b, m4b = sums
        self.merge(nb, mb, m2b, m3b, m4b, lo_b, hi_b)

    def merge_power_sums(
        self,
        nb: int,
        total: NDArray[np.float64],
        total_sq: NDArray[np.float64],
        lo_b: NDArray[np.floating],
        hi_b: NDArray[np.floating],
    ) -> None:
        """Merge a block given by its per-channel sum, sum of squares, min and max.

        The same as :meth:`update` with ``higher=False`` on the block whose
        :func:`~processing.moments_kernel.block_moments` sums these are (the compiled
        integration's moments, :meth:`processing.integration.TimeIntegrator.process_sums`).
        """
        mb = total / nb
        m2b = np.maximum(total_sq - nb * mb * mb, 0.0)
        zero = np.zeros_like(m2b)
        self.merge(nb, mb, m2b, zero, zero, lo_b, hi_b)

    def merge(
        self,
        nb: int,
        mb: NDArray[np.float64],
        m2b: NDArray[np.float64],
        m3b: NDArray[np.float64],
        m4b: NDArray[np.float64],
        lo_b: NDArray[np.floating],
        hi_b: NDArray[np.floating],
    ) -> None:
        """Merge a block of ``nb`` samples given by its mean, central moment sums and extremes."""
        if nb == 0:
            return
        self.min = np.minimum(self.min, lo_b)
        self.max = np.maximum(self.max, hi_b)
        na = self.n
        if na == 0:
            self.n, self.mean, self.m2, self.m3, self.m4 = nb, mb, m2b, m3b, m4b
            return
        n = na + nb
        delta = mb - self.mean
        d_n = delta / n
        m2 = self.m2 + m2b + delta * d_n * na * nb
        m3 = (
            self.m3
            + m3b
            + delta * d_n * d_n * na * nb * (na - nb)
            + 3 * d_n * (na * m2b - nb * self.m2)
        )
        m4 = (
            self.m4
            + m4b
            + delta * d_n**3 * na * nb * (na * na - na * nb + nb * nb)
            + 6 * d_n * d_n * (na * na * m2b + nb * nb * self.m2)
            + 4 * d_n * (na * m3b - nb * self.m3)
        )
        self.n, self.mean, self.m2, self.m3, self.m4 = n, self.mean + d_n * nb, m2, m3, m4

    def metrics(self, channel: int) -> WaveformMetrics:
        """The metrics of channel ``channel`` so far."""
        if self.n == 0:
            raise ProcessingError("no samples accumulated")
        n = self.n
        mean = float(self.mean[channel])
        var = float(self.m2[channel]) / n
        rms = math.sqrt(mean * mean + var)
        peak = max(abs(float(self.min[channel])), abs(float(self.max[channel])))
        m2 = float(self.m2[channel])
        return WaveformMetrics(
            rms=rms,
            peak=peak,
            peak_to_peak=float(self.max[channel] - self.min[channel]),
            crest_factor=peak / rms if rms > 0 else math.nan,
            kurtosis=n * float(self.m4[channel]) / (m2 * m2) if m2 > 0 else math.nan,
            mean=mean,
            n_samples=n,
        )


def waveform_metrics(x: ArrayLike) -> WaveformMetrics:
    """Metrics of a 1-D array (same definitions as :class:`MomentAccumulator`).

    Examples
    --------
    A sine (ten whole periods): RMS = peak / sqrt(2), crest factor sqrt(2), kurtosis 1.5.

    >>> import numpy as np
    >>> m = waveform_metrics(np.sin(2 * np.pi * np.arange(1000) / 100))
    >>> round(m.rms, 4), round(m.crest_factor, 4), round(m.kurtosis, 2)
    (0.7071, 1.4142, 1.5)
    """
    arr = np.asarray(x, dtype=np.float64).reshape(1, -1)
    acc = MomentAccumulator(1)
    acc.update(arr)
    return acc.metrics(0)


def band_velocity_rms(
    freqs_hz: NDArray[np.float64],
    psd_acc: NDArray[np.float64],
    band_hz: tuple[float, float] = (10.0, 1000.0),
) -> NDArray[np.float64]:
    """Velocity RMS (m/s) in ``band_hz`` from a one-sided acceleration PSD ((m/s^2)^2/Hz)."""
    lo, hi = band_hz
    if not 0 < lo < hi:
        raise ProcessingError(f"band_hz must satisfy 0 < lo < hi, got {band_hz}")
    if hi > freqs_hz[-1]:
        raise ProcessingError(
            f"band_hz upper edge {hi:g} Hz is above the spectrum's Nyquist {freqs_hz[-1]:g} Hz"
        )
    df = float(freqs_hz[1] - freqs_hz[0])
    if lo < 2 * df:
        raise ProcessingError(
            f"band_hz lower edge {lo:g} Hz is below two bins ({2 * df:g} Hz): resolution too coarse"
        )
    keep = (freqs_hz >= lo) & (freqs_hz <= hi)
    w = 2 * np.pi * freqs_hz[keep]
    return np.asarray(np.sqrt(np.sum(psd_acc[..., keep] / (w * w), axis=-1) * df))


def iso_zone(velocity_rms_mm_s: float, machine_class: MachineClass = "I") -> str:
    """ISO 10816-1/20816-style zone ``A``..``D`` of a broadband velocity RMS (mm/s).

    Examples
    --------
    >>> iso_zone(0.5), iso_zone(2.0), iso_zone(5.0)
    ('A', 'C', 'D')
    """
    if machine_class not in ISO_ZONE_LIMITS_MM_S:
        raise ProcessingError(f"machine_class must be one of I, II, III, IV, got {machine_class!r}")
    if not math.isfinite(velocity_rms_mm_s) or velocity_rms_mm_s < 0:
        raise ProcessingError(f"velocity_rms_mm_s must be finite and >= 0, got {velocity_rms_mm_s}")
    ab, bc, cd = ISO_ZONE_LIMITS_MM_S[machine_class]
    if velocity_rms_mm_s <= ab:
        return "A"
    if velocity_rms_mm_s <= bc:
        return "B"
    if velocity_rms_mm_s <= cd:
        return "C"
    return "D"


def sideband_energy_ratio(carrier_amplitude: float, sideband_amplitudes: Sequence[float]) -> float:
    """SER: sum of the sideband amplitudes (both sides, N_sb pairs) over the carrier amplitude."""
    if not carrier_amplitude > 0:
        return math.nan
    return float(sum(sideband_amplitudes) / carrier_amplitude)
