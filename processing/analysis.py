"""The analysis of a recording, block by block: spectra, mesh lines, metrics, feature table.

:func:`analyze` consumes an iterable of ``(n_channels, n_samples)`` blocks (SI units, m/s^2)
once, in bounded memory (one spectral batch, filter states, moment sums, and at most
``settings.tsa_s`` seconds buffered for the time-synchronous average), then

1. averages flat-top amplitude spectra (segments of ``segment_s``, ``overlap``),
2. finds the mesh frequency (a nominal speed narrows the search to +-``speed_tolerance``;
   without one a harmonic + sideband comb search over ``rpm_range``), refines it by sub-bin
   line fits of every significant harmonic on every channel, and gives the speed,
3. measures harmonics ``h f_m`` and sidebands ``h f_m + k f_s`` (``k = +-1..n_sidebands``,
   ``f_s`` the pinion or gear rate) with amplitude (PEAK, m/s^2) and SNR against the local
   noise floor; lines closer than the window allows are flagged ``resolved = False``,
4. integrates to velocity and displacement (trapezoid + high-pass, streaming) for waveform
   metrics, and computes band velocity RMS (10-1000 Hz) from the spectrum with its ISO zone,
5. computes SER and, from the buffered start of the record resampled to each shaft's angle,
   the TSA indicators FM0, FM4, NA4, M6A, M8A, ER.

Problems that make an answer untrustworthy raise :class:`ProcessingError` (too short for the
resolution, NaN/inf, every channel flat, mesh frequency above Nyquist, no mesh line found
without a nominal speed). Problems processing can go on with are reported in ``warnings``
(clipping, one flat channel, unresolved lines, unsteady speed, lines above the alias-free band).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from processing.condition import condition_indicators, synchronous_integration, tsa
from processing.errors import ProcessingError
from processing.features import Feature, feature_table
from processing.integration import TimeIntegrator
from processing.mesh import (
    LineFit,
    comb_search,
    fit_line,
    noise_power_floor,
    refine_tone,
    snr_spectrum_db,
)
from processing.metrics import (
    ISO_ZONE_LIMITS_MM_S,
    MachineClass,
    MomentAccumulator,
    band_velocity_rms,
    iso_zone,
    sideband_energy_ratio,
)
from processing.spectra import (
    MAIN_LOBE_HALF_WIDTH_BINS,
    Spectrum,
    SpectrumAccumulator,
    WindowName,
)

SHAFTS = ("pinion", "gear")


def _req(cond: bool, name: str, value: object, allowed: str) -> None:
    if not cond:
        raise ProcessingError(f"{name} must be {allowed}, got {value!r}")


@dataclass(frozen=True)
class AnalysisSettings:
    """How :func:`analyze` works; every field is recorded with the result.

    Parameters
    ----------
    segment_s : float
        Spectral segment length (s); resolution = 1 / segment_s. 4 s (0.25 Hz) separates the
        55/75-tooth pair's pinion and gear sidebands up to +-3 at 800 rpm (see docs).
    overlap : float
        Segment overlap fraction in [0, 0.95].
    window : {"flattop", "hann"}
        Window of the averaged spectra (flat-top: amplitudes; Hann: closer lines).
    n_harmonics : int
        Mesh harmonics reported (1..10).
    n_sidebands : int
        Sideband orders k = +-1..n_sidebands per shaft around every harmonic.
    ser_pairs : int
        Sideband pairs in the SER (<= n_sidebands).
    significance_db : float
        SNR above which a line counts as detected (dB).
    speed_tolerance : float
        With a nominal speed: relative search half-width for the mesh line.
    rpm_range : (float, float)
        Without a nominal speed: pinion speeds searched (rpm).
    highpass_hz, highpass_order : float, int
        Drift-removal high-pass of the time-domain integration.
    velocity_band_hz : (float, float)
        Band of the broadband velocity RMS (ISO 20816: 10-1000 Hz).
    machine_class : {"I", "II", "III", "IV"}
        ISO 10816-1 machine class for the zone (I: small machines up to 15 kW, the seed bench).
    tsa_s : float
        Seconds from the start of the record buffered for TSA (0 disables TSA).
    tsa_records : int
        Records the TSA span is split into for NA4.
    tsa_mesh_harmonics, tsa_shaft_orders : int
        Orders removed from the TSA for the residual/difference signals.
    alias_free_fraction : float
        Lines above this fraction of fs are not reported (NI-9234 alias-free band: 0.45).
    clip_levels_m_s2 : tuple of float
        Full-scale level per channel (m/s^2) for clipping detection; empty: detect flat tops.
    """

    segment_s: float = 4.0
    overlap: float = 0.5
    window: WindowName = "flattop"
    n_harmonics: int = 3
    n_sidebands: int = 3
    ser_pairs: int = 3
    significance_db: float = 6.0
    speed_tolerance: float = 0.05
    rpm_range: tuple[float, float] = (60.0, 6000.0)
    highpass_hz: float = 5.0
    highpass_order: int = 4
    velocity_band_hz: tuple[float, float] = (10.0, 1000.0)
    machine_class: MachineClass = "I"
    tsa_s: float = 20.0
    tsa_records: int = 4
    tsa_mesh_harmonics: int = 3
    tsa_shaft_orders: int = 3
    alias_free_fraction: float = 0.45
    clip_levels_m_s2: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        _req(self.segment_s > 0, "segment_s", self.segment_s, "> 0 s")
        _req(0 <= self.overlap <= 0.95, "overlap", self.overlap, "in [0, 0.95]")
        _req(self.window in ("flattop", "hann"), "window", self.window, "flattop or hann")
        _req(1 <= self.n_harmonics <= 10, "n_harmonics", self.n_harmonics, "in 1..10")
        _req(0 <= self.n_sidebands <= 10, "n_sidebands", self.n_sidebands, "in 0..10")
        _req(
            0 <= self.ser_pairs <= self.n_sidebands,
            "ser_pairs",
            self.ser_pairs,
            f"in 0..n_sidebands ({self.n_sidebands})",
        )
        _req(0 < self.speed_tolerance < 0.5, "speed_tolerance", self.speed_tolerance, "in (0, 0.5)")
        lo, hi = self.rpm_range
        _req(0 < lo < hi, "rpm_range", self.rpm_range, "(lo, hi) with 0 < lo < hi")
        _req(self.highpass_hz > 0, "highpass_hz", self.highpass_hz, "> 0")
        vlo, vhi = self.velocity_band_hz
        _req(0 < vlo < vhi, "velocity_band_hz", self.velocity_band_hz, "(lo, hi), 0 < lo < hi")
        _req(
            self.machine_class in ISO_ZONE_LIMITS_MM_S,
            "machine_class",
            self.machine_class,
            "one of I, II, III, IV",
        )
        _req(self.tsa_s >= 0, "tsa_s", self.tsa_s, ">= 0")
        _req(self.tsa_records >= 1, "tsa_records", self.tsa_records, ">= 1")
        _req(
            0 < self.alias_free_fraction <= 0.5,
            "alias_free_fraction",
            self.alias_free_fraction,
            "in (0, 0.5]",
        )


@dataclass(frozen=True)
class HarmonicLine:
    """Mesh harmonic ``order`` x f_m: PEAK amplitude (m/s^2) and SNR (dB)."""

    order: int
    frequency_hz: float
    amplitude: float
    snr_db: float
    significant: bool


@dataclass(frozen=True)
class SidebandLine:
    """Sideband at ``harmonic`` x f_m + ``offset_order`` x (``shaft`` rate)."""

    harmonic: int
    offset_order: int
    shaft: str
    frequency_hz: float
    amplitude: float
    snr_db: float
    significant: bool
    resolved: bool

    @property
    def label(self) -> str:
        """``h1+1p`` style label (as ``acquisition.synthetic.predict_sensor_lines``)."""
        return f"h{self.harmonic}{self.offset_order:+d}{self.shaft[0]}"


@dataclass(frozen=True, eq=False)
class ChannelAnalysis:
    """Everything measured on one channel. Amplitudes are PEAK values in m/s^2."""

    name: str
    mesh_frequency_hz: float
    harmonics: tuple[HarmonicLine, ...]
    sidebands: tuple[SidebandLine, ...]
    velocity_rms_mm_s: float
    displacement_pp_um: float
    spectrum_freqs_hz: NDArray[np.float64]
    spectrum_amplitude: NDArray[np.float64]
    metrics: dict[str, float]
    iso_zone: str
    dead: bool = False


@dataclass(frozen=True, eq=False)
class AnalysisResult:
    """The result of :func:`analyze`; :meth:`to_dict` is the JSON of ``gearbench analyze``."""

    speed_rpm: float
    speed_source: str
    nominal_rpm: float | None
    mesh_frequency_hz: float
    pinion_rate_hz: float
    gear_rate_hz: float
    teeth_pinion: int
    teeth_gear: int
    fs_hz: float
    n_samples: int
    channels: tuple[ChannelAnalysis, ...]
    settings: AnalysisSettings
    warnings: tuple[str, ...]
    features: pd.DataFrame
    resolution_hz: float
    averages: int
    speed_track_times_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    speed_track_rpm: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.fs_hz

    def channel(self, name: str) -> ChannelAnalysis:
        for c in self.channels:
            if c.name == name:
                return c
        raise ProcessingError(
            f"channel must be one of {', '.join(c.name for c in self.channels)}, got {name!r}"
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of ``gearbench analyze --json`` (spectra arrays left out)."""

        def num(v: float) -> float | None:
            return float(v) if v is not None and math.isfinite(v) else None

        return {
            "speed_rpm": num(self.speed_rpm),
            "speed_source": self.speed_source,
            "nominal_rpm": num(self.nominal_rpm) if self.nominal_rpm is not None else None,
            "mesh_frequency_hz": num(self.mesh_frequency_hz),
            "pinion_rate_hz": num(self.pinion_rate_hz),
            "gear_rate_hz": num(self.gear_rate_hz),
            "teeth_pinion": self.teeth_pinion,
            "teeth_gear": self.teeth_gear,
            "fs_hz": self.fs_hz,
            "n_samples": self.n_samples,
            "duration_s": self.duration_s,
            "spectrum": {
                "window": self.settings.window,
                "segment_s": self.settings.segment_s,
                "overlap": self.settings.overlap,
                "resolution_hz": self.resolution_hz,
                "averages": self.averages,
                "amplitude": "peak, m/s^2",
            },
            "speed_track": {
                "segments": int(self.speed_track_rpm.size),
                "min_rpm": num(float(self.speed_track_rpm.min()))
                if self.speed_track_rpm.size
                else None,
                "max_rpm": num(float(self.speed_track_rpm.max()))
                if self.speed_track_rpm.size
                else None,
                "method": "per-segment peak of the mesh search band (median over channels), "
                "parabolic interpolation",
            },
            "velocity_band_hz": list(self.settings.velocity_band_hz),
            "integration": {
                "method": "trapezoidal rule + causal Butterworth high-pass after each "
                "integration (displacement_pp_um, waveform metrics)",
                "highpass_hz": self.settings.highpass_hz,
                "highpass_order": self.settings.highpass_order,
                "displacement_band_hz": [self.settings.highpass_hz, self.fs_hz / 2],
            },
            "machine_class": self.settings.machine_class,
            "channels": [
                {
                    "name": c.name,
                    "dead": c.dead,
                    "mesh_frequency_hz": num(c.mesh_frequency_hz),
                    "harmonics": [
                        {
                            "order": h.order,
                            "frequency_hz": num(h.frequency_hz),
                            "amplitude": num(h.amplitude),
                            "snr_db": num(h.snr_db),
                            "significant": h.significant,
                        }
                        for h in c.harmonics
                    ],
                    "sidebands": [
                        {
                            "harmonic": s.harmonic,
                            "offset_order": s.offset_order,
                            "shaft": s.shaft,
                            "label": s.label,
                            "frequency_hz": num(s.frequency_hz),
                            "amplitude": num(s.amplitude),
                            "snr_db": num(s.snr_db),
                            "significant": s.significant,
                            "resolved": s.resolved,
                        }
                        for s in c.sidebands
                    ],
                    "velocity_rms_mm_s": num(c.velocity_rms_mm_s),
                    "displacement_pp_um": num(c.displacement_pp_um),
                    "iso_zone": c.iso_zone,
                    "metrics": {k: num(v) for k, v in c.metrics.items()},
                }
                for c in self.channels
            ],
            "warnings": list(self.warnings),
            "settings": {
                k: (list(v) if isinstance(v, tuple) else v)
                for k, v in asdict(self.settings).items()
            },
        }


class _Analyzer:
    CHUNK = 65536  # samples processed per step (blocks are gathered up to this)

    def __init__(
        self,
        fs: float,
        names: Sequence[str],
        teeth_pinion: int,
        teeth_gear: int,
        nominal_rpm: float | None,
        s: AnalysisSettings,
    ) -> None:
        _req(math.isfinite(fs) and fs > 0, "fs_hz", fs, "> 0")
        _req(len(names) >= 1, "channel_names", list(names), "at least one name")
        for name, z in (("teeth_pinion", teeth_pinion), ("teeth_gear", teeth_gear)):
            _req(isinstance(z, int | np.integer) and z > 0, name, z, "a positive integer")
        if nominal_rpm is not None:
            _req(math.isfinite(nominal_rpm) and nominal_rpm > 0, "nominal_rpm", nominal_rpm, "> 0")
            f_nom = teeth_pinion * nominal_rpm / 60.0
            if f_nom >= fs / 2:
                raise ProcessingError(
                    f"mesh frequency {f_nom:.6g} Hz ({teeth_pinion} teeth x {nominal_rpm:g} rpm) "
                    f"is above Nyquist ({fs / 2:g} Hz at fs = {fs:g} Hz): it cannot be measured"
                )
        if s.clip_levels_m_s2:
            _req(
                len(s.clip_levels_m_s2) == len(names),
                "clip_levels_m_s2",
                s.clip_levels_m_s2,
                f"one level per channel ({len(names)})",
            )
        self.fs = float(fs)
        self.names = tuple(names)
        self.nch = len(names)
        self.zp, self.zg = int(teeth_pinion), int(teeth_gear)
        self.nominal = nominal_rpm
        self.s = s
        self.nperseg = round(s.segment_s * fs)
        _req(self.nperseg >= 16, "segment_s", s.segment_s, f">= 16 samples ({16 / fs:.3g} s)")
        if nominal_rpm is not None:
            f_nom = teeth_pinion * nominal_rpm / 60.0
            band = (f_nom * (1 - s.speed_tolerance), f_nom * (1 + s.speed_tolerance))
        else:
            band = (teeth_pinion * s.rpm_range[0] / 60, teeth_pinion * s.rpm_range[1] / 60)
        band = (band[0], min(band[1], s.alias_free_fraction * fs))
        self.search_band = band
        self.spec = SpectrumAccumulator(
            (self.nch,),
            fs,
            nperseg=self.nperseg,
            overlap=s.overlap,
            window=s.window,
            track_band_hz=band if band[0] < band[1] else None,
        )
        self.integ = TimeIntegrator(self.nch, fs, highpass_hz=s.highpass_hz, order=s.highpass_order)
        self.settle = self.integ.settle_samples()
        self.acc_m = MomentAccumulator(self.nch)
        self.vel_m = MomentAccumulator(self.nch)
        self.disp_m = MomentAccumulator(self.nch)
        # Integration runs on worker threads, channels split in two groups (2 cores).
        half = (self.nch + 1) // 2
        self._groups = [
            (
                sl,
                TimeIntegrator(
                    sl.stop - sl.start, fs, highpass_hz=s.highpass_hz, order=s.highpass_order
                ),
                MomentAccumulator(sl.stop - sl.start),
                MomentAccumulator(sl.stop - sl.start),
            )
            for sl in (slice(0, half), slice(half, self.nch))
            if sl.stop > sl.start
        ]
        self.n = 0
        self.clipped = np.zeros(self.nch, dtype=np.int64)
        self.tsa_target = round(s.tsa_s * fs)
        self.tsa_parts: list[NDArray[np.floating]] = []
        self.tsa_len = 0
        self.warnings: list[str] = []
        self._pending: list[NDArray[np.floating]] = []
        self._pending_len = 0
        self._pool = ThreadPoolExecutor(
            max_workers=len(self._groups), thread_name_prefix="gearbench-integrate"
        )

    def close(self) -> None:
        self._pool.shutdown(wait=True)

    # -- streaming --------------------------------------------------------------------------
    def update(self, block: NDArray[np.floating]) -> None:
        x = np.asarray(block)
        if x.ndim != 2 or x.shape[0] != self.nch:
            raise ProcessingError(
                f"blocks must have shape ({self.nch}, n_samples) for channels "
                f"{', '.join(self.names)}, got shape {x.shape}"
            )
        if x.dtype not in (np.float32, np.float64):
            x = x.astype(np.float64)
        if x.shape[1] == 0:
            return
        self._pending.append(x)
        self._pending_len += x.shape[1]
        if self._pending_len >= self.CHUNK:
            self._flush()

    def _flush(self) -> None:
        if not self._pending:
            return
        parts = self._pending
        dtype = np.float32 if all(p.dtype == np.float32 for p in parts) else np.float64
        x: NDArray[np.floating] = (
            parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1, dtype=dtype)
        )
        self._pending, self._pending_len = [], 0
        self._process(x)

    def _integrate(self, group: int, x: NDArray[np.floating], n0: int) -> None:
        sl, integ, vel_m, disp_m = self._groups[group]
        v, d = integ.process(x[sl])
        skip = max(0, self.settle - n0)
        if skip < x.shape[1]:
            vel_m.update(v[:, skip:], higher=False)
            disp_m.update(d[:, skip:], higher=False)

    def _merge_integration(self) -> None:
        """Gather the groups' velocity/displacement moments into per-channel accumulators."""
        for name in ("vel_m", "disp_m"):
            parts = [g[2] if name == "vel_m" else g[3] for g in self._groups]
            acc = MomentAccumulator(self.nch)
            acc.n = parts[0].n
            for field_name in ("mean", "m2", "m3", "m4", "min", "max"):
                setattr(acc, field_name, np.concatenate([getattr(q, field_name) for q in parts]))
            setattr(self, name, acc)

    def _process(self, x: NDArray[np.floating]) -> None:
        nb = x.shape[1]
        hi = x.max(axis=1)
        lo = x.min(axis=1)
        if not (np.isfinite(hi).all() and np.isfinite(lo).all()):
            ch, i = np.argwhere(~np.isfinite(x))[0]
            raise ProcessingError(
                f"channel {self.names[ch]} has a NaN or infinite sample at index "
                f"{self.n + int(i)} ({(self.n + int(i)) / self.fs:.6g} s): refusing to analyse"
            )
        # Integration runs beside the spectra (numpy/scipy release the GIL): 2 worker threads.
        jobs = [self._pool.submit(self._integrate, g, x, self.n) for g in range(len(self._groups))]
        try:
            self.acc_m.update(x, extremes=(lo, hi))
            self._clip_check(x, lo, hi)
            self.spec.update(x)
            if self.tsa_len < self.tsa_target:
                take = min(nb, self.tsa_target - self.tsa_len)
                self.tsa_parts.append(np.array(x[:, :take], dtype=np.float64))
                self.tsa_len += take
        finally:
            for job in jobs:
                job.result()
        self.n += nb

    def _clip_check(
        self, x: NDArray[np.floating], lo: NDArray[np.floating], hi: NDArray[np.floating]
    ) -> None:
        if self.s.clip_levels_m_s2:
            lv = np.asarray(self.s.clip_levels_m_s2) * 0.999
            for j in np.flatnonzero((hi >= lv) | (lo <= -lv)):  # rare: only then count
                self.clipped[j] += int(np.count_nonzero(np.abs(x[j]) >= lv[j]))
            return
        # A flat top: the block's extreme value repeated (real clipping holds the rail).
        for c in range(self.nch):
            if hi[c] <= lo[c]:
                continue
            for v in (hi[c], lo[c]):
                k = int(np.count_nonzero(x[c] == v))
                if k >= 3:
                    self.clipped[c] += k

    # -- the end ----------------------------------------------------------------------------
    def finish(self) -> AnalysisResult:
        self._flush()
        self._merge_integration()
        s = self.s
        if self.n == 0:
            raise ProcessingError("no samples: the source delivered no blocks")
        try:
            spec = self.spec.result()
        except ProcessingError as exc:
            raise ProcessingError(
                f"{exc}; lower settings.segment_s (--segment-s) to analyse it at a coarser "
                "resolution (separating the pinion and gear sidebands needs about "
                f"{self._min_segment_s(self.nominal or 800.0):.2g} s at "
                f"{self.nominal or 800.0:g} rpm)"
            ) from None
        df = spec.resolution_hz
        for i, name in enumerate(self.names):
            if self.clipped[i] > 0:
                self.warnings.append(
                    f"channel {name}: {int(self.clipped[i])} samples look clipped "
                    f"({100 * self.clipped[i] / self.n:.3g} %): amplitudes and kurtosis are "
                    "biased"
                )
        stds = np.sqrt(np.maximum(self.acc_m.m2, 0.0) / self.acc_m.n)
        dead = (stds <= 1e-12) | (stds < 1e-7 * stds.max())
        for j in np.flatnonzero(dead):
            self.warnings.append(
                f"channel {self.names[j]} is flat (std {stds[j]:.3g} m/s^2): dead sensor or "
                "disconnected; no lines reported for it"
            )
        if dead.all():
            raise ProcessingError(
                "every channel is flat (constant samples): nothing to analyse; check the "
                "sensors and the card"
            )
        live = [i for i in range(self.nch) if not dead[i]]

        f_m, speed_source = self._speed(spec, live)
        f_p, f_g = f_m / self.zp, f_m / self.zg
        rates = {"pinion": f_p, "gear": f_g}
        speed_rpm = 60.0 * f_p
        f_max = s.alias_free_fraction * self.fs
        expected = self._expected_lines(f_m, rates, f_max)
        self._warn_resolution(f_m, rates, df)
        gain = math.pi * f_m / self.fs / math.tan(math.pi * f_m / self.fs)
        if 1 - gain > 0.01:
            self.warnings.append(
                f"time-domain velocity/displacement (trapezoidal rule) read the mesh line "
                f"{100 * (1 - gain):.2g} % / {100 * (1 - gain * gain):.2g} % low at "
                f"{f_m:.5g} Hz (gain (wT/2)/tan(wT/2)); the band velocity RMS (omega "
                "arithmetic) is not affected"
            )
        t_track, f_track = self.spec.track()
        steady = self._steadiness(f_m, f_track)
        vel_band = band_velocity_rms(spec.freqs_hz, spec.psd, s.velocity_band_hz)
        tsa_data = (
            np.concatenate(self.tsa_parts, axis=1) if self.tsa_parts else np.zeros((self.nch, 0))
        )
        f_m_tsa = self._tsa_frequency(tsa_data, spec, live, f_m) if steady else math.nan

        channels: list[ChannelAnalysis] = []
        rows: list[Feature] = []
        for i, name in enumerate(self.names):
            ch, ch_rows = self._channel(
                i,
                name,
                bool(dead[i]),
                spec,
                f_m,
                rates,
                f_max,
                expected,
                float(vel_band[i]),
                tsa_data[i],
                f_m_tsa,
            )
            channels.append(ch)
            rows.extend(ch_rows)
        seg = f"{s.window}, {spec.nperseg} samples, overlap {s.overlap:g}"
        rows[:0] = [
            Feature(
                "*",
                "mesh_frequency",
                f_m,
                "Hz",
                f"sub-bin line fits ({speed_source})",
                s.window,
                spec.averages,
            ),
            Feature(
                "*",
                "pinion_shaft_rate",
                f_p,
                "Hz",
                f"mesh frequency / {self.zp} teeth",
                s.window,
                spec.averages,
            ),
            Feature(
                "*",
                "gear_shaft_rate",
                f_g,
                "Hz",
                f"mesh frequency / {self.zg} teeth",
                s.window,
                spec.averages,
            ),
            Feature(
                "*",
                "speed",
                speed_rpm,
                "rpm",
                f"pinion speed from the mesh line; {seg}",
                s.window,
                spec.averages,
            ),
        ]
        if len(t_track):
            rpm_track = np.median(f_track[live], axis=0) / self.zp * 60.0
        else:
            rpm_track = np.zeros(0)
        return AnalysisResult(
            speed_rpm=speed_rpm,
            speed_source=speed_source,
            nominal_rpm=self.nominal,
            mesh_frequency_hz=f_m,
            pinion_rate_hz=f_p,
            gear_rate_hz=f_g,
            teeth_pinion=self.zp,
            teeth_gear=self.zg,
            fs_hz=self.fs,
            n_samples=self.n,
            channels=tuple(channels),
            settings=s,
            warnings=tuple(self.warnings),
            features=feature_table(rows),
            resolution_hz=df,
            averages=spec.averages,
            speed_track_times_s=t_track,
            speed_track_rpm=rpm_track,
        )

    def _min_segment_s(self, rpm: float) -> float:
        """Segment length (s) resolving every expected line at ``rpm`` with this window."""
        f_m = self.zp * rpm / 60.0
        rates = {"pinion": f_m / self.zp, "gear": f_m / self.zg}
        spacing = self._min_spacing(f_m, rates)
        need = MAIN_LOBE_HALF_WIDTH_BINS[self.s.window] + (2 if self.s.window == "flattop" else 1)
        return need / spacing if spacing > 0 else math.inf

    def _offsets(self, rates: dict[str, float]) -> list[tuple[str, int, float]]:
        return [
            (sh, sign * k, sign * k * rates[sh])
            for sh in SHAFTS
            for k in range(1, self.s.n_sidebands + 1)
            for sign in (-1, 1)
        ]

    def _min_spacing(self, f_m: float, rates: dict[str, float]) -> float:
        offs = sorted({0.0, *(o for _, _, o in self._offsets(rates))})
        gaps = np.diff(np.array(offs))
        gaps = gaps[gaps > 1e-9]
        return float(gaps.min()) if gaps.size else f_m

    def _expected_lines(self, f_m: float, rates: dict[str, float], f_max: float) -> list[float]:
        out = []
        for h in range(1, self.s.n_harmonics + 1):
            out.append(h * f_m)
            out.extend(h * f_m + o for _, _, o in self._offsets(rates))
        return [f for f in out if 0 < f <= f_max]

    def _warn_resolution(self, f_m: float, rates: dict[str, float], df: float) -> None:
        need_s = self._min_segment_s(60.0 * rates["pinion"])
        if need_s > self.s.segment_s:
            self.warnings.append(
                f"resolution {df:.4g} Hz cannot separate every sideband (closest lines "
                f"{self._min_spacing(f_m, rates):.4g} Hz apart need segments >= {need_s:.3g} s "
                f"with the {self.s.window} window): lines marked resolved=false are mixed"
            )

    def _noise(
        self, spec: Spectrum, i: int, centre: float, rates: dict[str, float], expected: list[float]
    ) -> float:
        span = (self.s.n_sidebands + 2) * max(rates.values())
        half = max(64 * spec.resolution_hz, span)
        near = [f for f in expected if abs(f - centre) <= half + 10 * spec.resolution_hz]
        return noise_power_floor(
            spec.power[i],
            spec.resolution_hz,
            centre,
            half_width_hz=half,
            exclude_hz=near,
            window=spec.window,
            averages=spec.averages,
        )

    def _speed(self, spec: Spectrum, live: list[int]) -> tuple[float, str]:
        s = self.s
        fs2 = self.fs / 2
        lo, hi = self.search_band
        if lo >= fs2:
            raise ProcessingError(
                f"mesh frequency search band starts at {lo:.6g} Hz, above Nyquist ({fs2:g} Hz): "
                f"lower rpm_range ({s.rpm_range}) or record at a higher rate"
            )
        if lo >= hi:
            raise ProcessingError(
                f"mesh frequency search band {lo:.6g}-{hi:.6g} Hz is above the alias-free band "
                f"({s.alias_free_fraction:g} fs = {s.alias_free_fraction * self.fs:g} Hz)"
            )
        df = spec.resolution_hz
        f_max = s.alias_free_fraction * self.fs
        snr = sum(snr_spectrum_db(spec.power[i]) for i in live)
        try:
            f0 = comb_search(
                np.asarray(snr),
                df,
                f_lo=lo,
                f_hi=hi,
                f_max=f_max,
                teeth_pinion=self.zp,
                teeth_gear=self.zg,
                n_harmonics=s.n_harmonics,
            )
        except ProcessingError:
            return self._fallback("no line above the noise floor in the search band")
        rates0 = {"pinion": f0 / self.zp, "gear": f0 / self.zg}
        expected = self._expected_lines(f0, rates0, f_max)
        num = den = 0.0
        for i in live:
            for h in range(1, s.n_harmonics + 1):
                if h * f0 > f_max:
                    break
                noise = self._noise(spec, i, h * f0, rates0, expected)
                fit = fit_line(
                    spec.power[i],
                    df,
                    spec.nperseg,
                    spec.window,
                    h * f0,
                    noise_power=noise,
                    search_bins=1.5,
                )
                if fit.snr_db >= s.significance_db and noise > 0:
                    w = h * h * fit.amplitude**2 / noise
                    num += w * fit.frequency_hz / h
                    den += w
        if den == 0:
            return self._fallback(
                f"the comb candidate {f0:.6g} Hz has no harmonic {s.significance_db:g} dB above "
                "the noise floor"
            )
        return num / den, "estimated"

    def _fallback(self, why: str) -> tuple[float, str]:
        if self.nominal is None:
            raise ProcessingError(
                f"no mesh line found ({why}) and no nominal speed given: pass the speed (--rpm) "
                "or check the channels and teeth numbers"
            )
        f_nom = self.zp * self.nominal / 60.0
        self.warnings.append(
            f"mesh line not found ({why}); using the NOMINAL speed {self.nominal:g} rpm "
            f"(mesh {f_nom:.6g} Hz) for the line positions"
        )
        return f_nom, "nominal"

    def _steadiness(self, f_m: float, f_track: NDArray[np.float64]) -> bool:
        if f_track.shape[-1] < 3:
            return True
        near = np.abs(f_track - f_m) < 0.03 * f_m
        if near.mean() < 0.5:
            return True  # the track followed another line; no conclusion
        vals = f_track[near]
        rel = float(np.std(vals) / f_m)
        # Peak-picking jitter is well under a bin; a spread of several bins is a speed change.
        if np.ptp(vals) > 4 * self.fs / self.nperseg and rel > 1e-4:
            self.warnings.append(
                f"speed not steady: the mesh line moves by {100 * np.ptp(vals) / f_m:.3g} % "
                f"(rms {100 * rel:.3g} %) over the record; averaged lines are smeared and TSA "
                "indicators are not computed (use processing.orders for run-ups)"
            )
            return False
        return True

    def _tsa_frequency(
        self, data: NDArray[np.float64], spec: Spectrum, live: list[int], f_m: float
    ) -> float:
        """Mesh frequency refined on the TSA span (Hann DTFT maximum), NaN if no TSA."""
        if data.shape[1] == 0 or self.s.tsa_s == 0:
            return math.nan
        n = data.shape[1]
        slow_rev = n / self.fs * f_m / max(self.zp, self.zg)
        if slow_rev < 2 * self.s.tsa_records:
            self.warnings.append(
                f"TSA span {n / self.fs:.3g} s holds too few revolutions for "
                f"{self.s.tsa_records} records: TSA indicators not computed"
            )
            return math.nan
        k = round(f_m / spec.resolution_hz)
        best = max(live, key=lambda i: spec.power[i, k])
        f, _ = refine_tone(data[best], self.fs, f_m, window="hann", search_hz=self.fs / n)
        return f

    # -- one channel ------------------------------------------------------------------------
    def _channel(
        self,
        i: int,
        name: str,
        dead: bool,
        spec: Spectrum,
        f_m: float,
        rates: dict[str, float],
        f_max: float,
        expected: list[float],
        vel_band: float,
        tsa_x: NDArray[np.float64],
        f_m_tsa: float,
    ) -> tuple[ChannelAnalysis, list[Feature]]:
        s = self.s
        df = spec.resolution_hz
        win = spec.window
        avg = spec.averages
        seg = f"{win} amplitude spectrum, {spec.nperseg} samples, overlap {s.overlap:g}"
        rows: list[Feature] = []
        harmonics: list[HarmonicLine] = []
        sidebands: list[SidebandLine] = []
        mesh_f = math.nan
        need_bins = MAIN_LOBE_HALF_WIDTH_BINS[win] + (2 if win == "flattop" else 1)

        def fixed(f: float, noise: float) -> LineFit:
            return fit_line(
                spec.power[i],
                df,
                spec.nperseg,
                win,
                f,
                noise_power=noise,
                fit_frequency=False,
            )

        if not dead:
            for h in range(1, s.n_harmonics + 1):
                fh = h * f_m
                if fh > f_max:
                    msg = (
                        f"harmonic {h} ({fh:.6g} Hz) and above lie beyond the alias-free "
                        f"band ({f_max:g} Hz): not reported"
                    )
                    if msg not in self.warnings:
                        self.warnings.append(msg)
                    break
                noise = self._noise(spec, i, fh, rates, expected)
                if h == 1:
                    mesh_f = fit_line(
                        spec.power[i],
                        df,
                        spec.nperseg,
                        win,
                        fh,
                        noise_power=noise,
                        search_bins=1.0,
                    ).frequency_hz
                line = fixed(fh, noise)
                harmonics.append(
                    HarmonicLine(
                        h, fh, line.amplitude, line.snr_db, line.snr_db >= s.significance_db
                    )
                )
                rows.append(
                    Feature(
                        name,
                        f"harmonic_{h}_amplitude",
                        line.amplitude,
                        "m/s^2",
                        f"{seg}; sub-bin kernel fit, noise-floor corrected, peak",
                        win,
                        avg,
                    )
                )
                rows.append(
                    Feature(
                        name,
                        f"harmonic_{h}_snr",
                        line.snr_db,
                        "dB",
                        "line power over local median noise floor",
                        win,
                        avg,
                    )
                )
                for sh, k, off in self._offsets(rates):
                    f = fh + off
                    if not 0 < f <= f_max:
                        continue
                    others = [e for e in expected if abs(e - f) > 1e-9]
                    resolved = min(abs(e - f) for e in others) >= need_bins * df if others else True
                    sb = fixed(f, noise)
                    sl = SidebandLine(
                        h,
                        k,
                        sh,
                        f,
                        sb.amplitude,
                        sb.snr_db,
                        sb.snr_db >= s.significance_db,
                        resolved,
                    )
                    sidebands.append(sl)
                    rows.append(
                        Feature(
                            name,
                            f"sideband_{sl.label}_amplitude",
                            sb.amplitude,
                            "m/s^2",
                            f"{seg}; kernel fit at h*f_m{k:+d}*f_{sh}, peak"
                            + ("" if resolved else "; UNRESOLVED"),
                            win,
                            avg,
                        )
                    )
            rows.insert(
                0,
                Feature(
                    name,
                    "mesh_frequency",
                    mesh_f,
                    "Hz",
                    f"{seg}; sub-bin kernel fit of harmonic 1",
                    win,
                    avg,
                ),
            )
            for sh in SHAFTS:
                h1 = [
                    x
                    for x in sidebands
                    if x.harmonic == 1 and x.shaft == sh and abs(x.offset_order) <= s.ser_pairs
                ]
                carrier = harmonics[0].amplitude if harmonics else math.nan
                ser = sideband_energy_ratio(carrier, [x.amplitude for x in h1])
                rows.append(
                    Feature(
                        name,
                        f"ser_{sh}",
                        ser,
                        "1",
                        f"SER, harmonic 1, {s.ser_pairs} sideband pairs at the {sh} rate",
                        win,
                        avg,
                    )
                )

        # Waveform metrics (time domain).
        ma = self.acc_m.metrics(i)
        metrics: dict[str, float] = {
            "accel_rms": ma.rms,
            "accel_peak": ma.peak,
            "accel_peak_to_peak": ma.peak_to_peak,
            "accel_crest_factor": ma.crest_factor,
            "accel_kurtosis": ma.kurtosis,
        }
        integ = self.integ.method
        vel_ok = self.vel_m.n > 0
        if vel_ok:
            mv, md = self.vel_m.metrics(i), self.disp_m.metrics(i)
            metrics.update(
                {
                    "velocity_rms": mv.rms,
                    "velocity_peak": mv.peak,
                    "velocity_peak_to_peak": mv.peak_to_peak,
                    "velocity_crest_factor": mv.crest_factor,
                    "displacement_rms": md.rms,
                    "displacement_peak": md.peak,
                    "displacement_peak_to_peak": md.peak_to_peak,
                    "displacement_crest_factor": md.crest_factor,
                }
            )
        elif "integration" not in " ".join(self.warnings):
            self.warnings.append(
                f"record ({self.n / self.fs:.3g} s) shorter than the integration filters' settle "
                f"time ({self.settle / self.fs:.3g} s): velocity/displacement waveform metrics "
                "not computed (raise highpass_hz or record longer)"
            )
        units = {"accel": "m/s^2", "velocity": "m/s", "displacement": "m"}
        for key, val in metrics.items():
            q, _, what = key.partition("_")
            unit = "1" if what in ("crest_factor", "kurtosis") else units[q]
            how = (
                "time-domain samples"
                if q == "accel"
                else f"{integ}; first {self.settle / self.fs:.3g} s skipped"
            )
            lo = s.highpass_hz if q != "accel" else math.nan
            rows.append(
                Feature(
                    name, key, val, unit, how, "", 0, lo, self.fs / 2 if q != "accel" else math.nan
                )
            )
        zone = "" if dead else iso_zone(vel_band * 1e3, s.machine_class)
        metrics["velocity_rms_band"] = vel_band
        lo_b, hi_b = s.velocity_band_hz
        rows.append(
            Feature(
                name,
                "velocity_rms_band",
                vel_band,
                "m/s",
                f"omega arithmetic on the averaged {win} PSD",
                win,
                avg,
                lo_b,
                hi_b,
            )
        )
        if zone:
            rows.append(
                Feature(
                    name,
                    "iso_zone",
                    float("ABCD".index(zone) + 1),
                    "zone 1=A..4=D",
                    f"ISO 10816-1/20816 class {s.machine_class} limits "
                    f"{ISO_ZONE_LIMITS_MM_S[s.machine_class]} mm/s",
                    win,
                    avg,
                    lo_b,
                    hi_b,
                )
            )
        if not dead and math.isfinite(f_m_tsa):
            rows.extend(self._tsa_rows(name, tsa_x, f_m_tsa, metrics))
        disp_pp = metrics.get("displacement_peak_to_peak", math.nan)
        ch = ChannelAnalysis(
            name=name,
            mesh_frequency_hz=mesh_f,
            harmonics=tuple(harmonics),
            sidebands=tuple(sidebands),
            velocity_rms_mm_s=vel_band * 1e3,
            displacement_pp_um=disp_pp * 1e6,
            spectrum_freqs_hz=spec.freqs_hz,
            spectrum_amplitude=spec.amplitude[i],
            metrics=metrics,
            iso_zone=zone,
            dead=dead,
        )
        return ch, rows

    def _tsa_rows(
        self, name: str, x: NDArray[np.float64], f_m: float, metrics: dict[str, float]
    ) -> list[Feature]:
        s = self.s
        rows = []
        for sh, z in (("pinion", self.zp), ("gear", self.zg)):
            f_sh = f_m / z
            p = 2 ** math.ceil(math.log2(self.fs / f_sh))
            while z * s.tsa_mesh_harmonics >= p // 2:
                p *= 2
            n_rev = int(x.size / self.fs * f_sh)
            if n_rev < s.tsa_records:
                continue
            res = tsa(x, self.fs, f_sh, samples_per_rev=p, n_records=s.tsa_records)
            ci = condition_indicators(
                res,
                teeth=z,
                n_mesh_harmonics=s.tsa_mesh_harmonics,
                n_shaft_orders=s.tsa_shaft_orders,
            )
            how = (
                f"TSA over {res.n_revolutions} {sh} revolutions ({x.size / self.fs:.3g} s from "
                f"the start), {p} points/rev, cubic-spline angular resampling; regular = "
                f"shaft orders 1..{s.tsa_shaft_orders} + mesh orders "
                f"{z}x1..{s.tsa_mesh_harmonics}; "
                f"difference also removes orders h*{z}+-1; NA4 over {s.tsa_records} records"
            )
            for key, val in ci.items():
                metrics[f"{key}_{sh}"] = val
                rows.append(Feature(name, f"{key}_{sh}", val, "1", how, "", res.n_revolutions))
            band = (s.highpass_hz, s.alias_free_fraction * self.fs)
            v_sync, d_sync = synchronous_integration(res.signal, f_sh, band_hz=band)
            sync_how = (
                f"omega arithmetic over the shaft orders of the {sh} TSA "
                f"({res.n_revolutions} revolutions), orders in {band[0]:g}-{band[1]:g} Hz"
            )
            for key, val, unit in (
                (f"velocity_sync_rms_{sh}", float(np.sqrt(np.mean(v_sync**2))), "m/s"),
                (f"displacement_sync_pp_{sh}", float(np.ptp(d_sync)), "m"),
            ):
                metrics[key] = val
                rows.append(Feature(name, key, val, unit, sync_how, "", res.n_revolutions, *band))
        return rows


def analyze(
    blocks: Iterable[NDArray[np.floating]],
    *,
    fs_hz: float,
    channel_names: Sequence[str],
    teeth_pinion: int,
    teeth_gear: int,
    nominal_rpm: float | None = None,
    settings: AnalysisSettings | None = None,
) -> AnalysisResult:
    """Analyse a stream of blocks in bounded memory (see the module notes).

    Parameters
    ----------
    blocks : iterable of ndarray, shape (n_channels, n_samples)
        Consecutive acceleration blocks (m/s^2), any lengths.
    fs_hz : float
        Sample rate (Hz).
    channel_names : sequence of str
        One name per row of the blocks.
    teeth_pinion, teeth_gear : int
        Tooth numbers (pinion drives; speeds are pinion speeds).
    nominal_rpm : float, optional
        Expected pinion speed (rpm); narrows the mesh search to +-``speed_tolerance``.
        ``None``: the speed is estimated over ``settings.rpm_range``.
    settings : AnalysisSettings, optional

    Returns
    -------
    AnalysisResult
    """
    an = _Analyzer(
        fs_hz, channel_names, teeth_pinion, teeth_gear, nominal_rpm, settings or AnalysisSettings()
    )
    try:
        for b in blocks:
            an.update(b)
        return an.finish()
    finally:
        an.close()
