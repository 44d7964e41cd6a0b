"""The end of a pass: from the accumulated state of an :class:`Analyzer` to the result.

Order: spectra -> clipping and dead channels -> mesh frequency (tacho, comb search, or the
nominal fallback) -> speed profile and the TSA domain -> lines per channel -> steadiness -> TSA
indicators -> :class:`AnalysisResult`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gearbench_core.notices import Notice
from processing.analysis.indicators import channels_tsa, samples_per_rev
from processing.analysis.lines import ChannelLines, measure_lines
from processing.analysis.result import (
    AnalysisResult,
    ChannelAnalysis,
    TsaIndicators,
    VaryingSpeed,
)
from processing.analysis.speed import estimate_mesh_frequency, track_change, tsa_frequency
from processing.errors import ProcessingError
from processing.metrics import WaveformMetrics, band_velocity_rms, iso_zone
from processing.order_tracking import phase_deviation_cycles
from processing.spectra import Spectrum
from processing.speed_profile import (
    SpeedProfile,
    angle_from_edges,
    edge_samples,
    mend_ends,
    mesh_phase,
    profile_from_edges,
    profile_from_phase,
)
from processing.varying_speed import OrderSer, angle_ser

if TYPE_CHECKING:
    from processing.analysis.stream import Analyzer

# Beyond this peak-to-peak speed change over the TSA span the two-pass demodulation is not
# trusted to follow the mesh line (validated to +-0.5 %): TSA indicators are not computed.
MAX_TRACKED_CHANGE = 0.02


# The record's decimated mesh phase reads a TSA span's drift within ~7 % of the span's own
# full-rate phase (other channel, 1 % shorter window; 11 recordings, docs/batch.md): below
# this fraction of the tolerance the span's phase could not exceed it.
SCREEN_FRACTION = 0.8


def summarize(an: Analyzer) -> AnalysisResult:
    """The :class:`AnalysisResult` of everything ``an`` was fed."""
    s = an.s
    notices = an.notices
    if an.n == 0:
        raise ProcessingError("no samples: the source delivered no blocks")
    try:
        spec = an.spec.result()
    except ProcessingError as exc:
        rpm = an.nominal or 800.0
        raise ProcessingError(
            f"{exc}; lower settings.segment_s (--segment-s) to analyse it at a coarser "
            "resolution (separating the pinion and gear sidebands needs about "
            f"{an.plan.min_segment_s(rpm):.2g} s at {rpm:g} rpm)"
        ) from None
    df = spec.resolution_hz
    if an.gaps:
        missing = sum(m for _, m in an.gaps)
        notices.append(
            Notice(
                "recording_gaps",
                f"the stream has {len(an.gaps)} gap(s), {missing / an.fs:.6g} s missing: "
                "spectral segments and the integration restart after each gap (none straddles "
                "one), the TSA uses the span before the first gap",
            )
        )
    for i, name in enumerate(an.names):
        if an.clipped[i] > 0:
            notices.append(
                Notice(
                    "clipping",
                    f"channel {name}: {int(an.clipped[i])} samples look clipped "
                    f"({100 * an.clipped[i] / an.n:.3g} %): amplitudes and kurtosis are biased",
                )
            )
    stds = np.sqrt(np.maximum(an.acc_m.m2, 0.0) / an.acc_m.n)
    dead = (stds <= 1e-12) | (stds < 1e-7 * stds.max())
    for j in np.flatnonzero(dead):
        notices.append(
            Notice(
                "channel_flat",
                f"channel {an.names[j]} is flat (std {stds[j]:.3g} m/s^2): dead sensor or "
                "disconnected; no lines reported for it",
            )
        )
    if dead.all():
        raise ProcessingError(
            "every channel is flat (constant samples): nothing to analyse; check the "
            "sensors and the card"
        )
    live = [i for i in range(an.nch) if not dead[i]]
    plan = an.plan

    # -- speed --------------------------------------------------------------------------
    tacho_profile = _tacho_profile(an, notices)
    if tacho_profile is not None:
        f_m = plan.teeth_pinion * tacho_profile.mean_rpm / 60.0
        speed_source = "tacho"
    else:
        f_m, speed_source = estimate_mesh_frequency(
            plan, spec, live, an.search_band, an.nominal, notices
        )
    speed_method = "spectrum"
    tsa_data: NDArray[np.float64] = np.asarray(
        np.concatenate(an.tsa_parts, axis=1) if an.tsa_parts else np.zeros((an.nch, 0)),
        dtype=np.float64,
    )
    t_track, f_track = an.spec.track()
    rpm_track = (
        np.median(f_track[live], axis=0) / plan.teeth_pinion * 60.0 if len(t_track) else np.zeros(0)
    )
    whole, span_deviation = (
        _record_profile(an, f_m, tsa_data.shape[1]) if speed_source == "estimated" else (None, None)
    )
    phase: NDArray[np.float64] | None = None
    edge = 0
    if (
        span_deviation is not None
        and s.angle_domain != "always"
        and span_deviation < SCREEN_FRACTION * s.tsa_phase_tolerance_cycles
    ):
        # the whole record's mesh phase (decimated baseband) shows the TSA span well within
        # the tolerance: the TSA is in the time domain and no drift is reported, so the span's
        # full-rate phase (four FFTs of the span) is not demodulated
        deviation = span_deviation
    else:
        phase, edge = _tsa_phase(an, tsa_data, spec, live, f_m, tacho_profile, speed_source)
        deviation = (
            phase_deviation_cycles(phase[edge : phase.size - edge]) if phase is not None else 0.0
        )
    use_angle = phase is not None and (
        s.angle_domain == "always"
        or (s.angle_domain == "auto" and deviation > s.tsa_phase_tolerance_cycles)
    )
    profile = tacho_profile
    unsteady = (
        speed_source == "estimated"
        and track_change(plan, f_m, f_track[live], spec.nperseg) is not None
    )
    if whole is not None:
        # the mesh phase of the whole record (streamed baseband): its mean is the record's
        profile = whole
        if use_angle or unsteady:
            f_m = plan.teeth_pinion * whole.mean_rpm / 60.0
            speed_method = "mean of the speed profile (mesh phase, whole record)"
    elif profile is None and phase is not None and speed_source == "estimated":
        profile = profile_from_phase(phase, an.fs, plan.teeth_pinion, edge=edge)
        if use_angle and tsa_data.shape[1] >= an.n and not an.gaps:
            # the profile covers the whole record: its mean is the record's mean speed
            f_m = plan.teeth_pinion * profile.mean_rpm / 60.0
            speed_method = "mean of the speed profile (mesh phase)"
        elif tsa_data.shape[1] < an.n:
            profile = _extend(profile, t_track, rpm_track, tsa_data.shape[1] / an.fs)
            if (use_angle or unsteady) and profile.source != "mesh phase":
                # a drifting speed over a record longer than the TSA span: the time mean of the
                # profile (mesh phase, then the spectral ridge) is the record's mean speed
                f_m = plan.teeth_pinion * _time_mean_rpm(profile, an.spec.samples_seen / an.fs)
                f_m /= 60.0
                speed_method = "time mean of the speed profile (mesh phase + spectral ridge)"
    if speed_source == "tacho":
        speed_method = "mean of the tacho speed profile"
    rates = plan.rates(f_m)
    expected = plan.expected_lines(f_m, rates)
    note = plan.resolution_notice(f_m, df)
    if note is not None:
        notices.append(note)
    gain = math.pi * f_m / an.fs / math.tan(math.pi * f_m / an.fs)
    if 1 - gain > 0.01:
        notices.append(
            Notice(
                "integration_gain",
                f"time-domain velocity/displacement (trapezoidal rule) read the mesh line "
                f"{100 * (1 - gain):.2g} % / {100 * (1 - gain * gain):.2g} % low at "
                f"{f_m:.5g} Hz (gain (wT/2)/tan(wT/2)); the band velocity RMS (omega "
                "arithmetic) is not affected",
            )
        )

    # -- lines --------------------------------------------------------------------------
    lines: dict[int, ChannelLines] = {
        i: measure_lines(plan, spec, i, f_m, expected, notices) for i in live
    }
    mesh_found = any(c.harmonics and c.harmonics[0].significant for c in lines.values())
    steady = True
    if not mesh_found:
        if speed_source != "nominal":  # the nominal fallback has said it already
            notices.append(
                Notice(
                    "no_mesh_line",
                    f"no mesh line found: harmonic 1 ({f_m:.6g} Hz) is not "
                    f"{s.significance_db:g} dB above the noise floor on any channel; the "
                    "speed, lines and indicators describe noise (check the teeth numbers and "
                    "the speed)",
                )
            )
        use_angle = False
        if s.tsa_s > 0 and speed_source != "tacho":
            steady = False  # nothing to synchronise the TSA on
            notices.append(
                Notice(
                    "tsa_skipped",
                    "TSA indicators not computed: no mesh line was found to synchronise on",
                )
            )
    elif speed_source == "estimated":
        change = track_change(plan, f_m, f_track[live], spec.nperseg)
        if change is not None:
            ptp, rel, away = change
            tracked = use_angle and ptp <= MAX_TRACKED_CHANGE
            steady = tracked
            what = (
                "TSA indicators computed in the angle domain (order tracked on the speed profile)"
                if tracked
                else "TSA indicators are not computed (a run-up: order tracks in processing.runup)"
            )
            notices.append(
                Notice(
                    "speed_not_steady",
                    f"speed not steady: the mesh line moves by {100 * ptp:.3g} % "
                    f"(rms {100 * rel:.3g} %) over the record"
                    + (
                        f" (the speed track leaves +-3 % of the mesh line in {100 * away:.3g} % "
                        "of the segments)"
                        if away >= 0.5
                        else ""
                    )
                    + f"; averaged lines are smeared and {what}",
                )
            )
    if not use_angle and steady and mesh_found and deviation > s.tsa_phase_tolerance_cycles:
        notices.append(
            Notice(
                "speed_drift",
                f"the mesh phase drifts {deviation:.3g} mesh cycles from a constant speed over "
                f"the TSA span (tolerance {s.tsa_phase_tolerance_cycles:g}) but the TSA was "
                "asked for in the time domain (angle_domain='never'): FM4/NA4 are biased low",
            )
        )
    if use_angle and deviation > s.tsa_phase_tolerance_cycles and steady:
        notices.append(
            Notice(
                "tsa_angle_domain",
                f"the mesh phase drifts {deviation:.3g} mesh cycles from a constant speed over "
                f"the TSA span (tolerance {s.tsa_phase_tolerance_cycles:g}): TSA indicators "
                "computed in the angle domain",
                "info",
            )
        )
    f_m_tsa = math.nan
    if steady and not use_angle:
        f_m_tsa = tsa_frequency(plan, tsa_data, spec, live, f_m, notices)
    elif steady and use_angle:
        f_m_tsa = f_m if _tsa_long_enough(an, tsa_data, f_m, notices) else math.nan

    # -- channels -----------------------------------------------------------------------
    vel_band = band_velocity_rms(spec.freqs_hz, spec.psd, s.velocity_band_hz)
    vel_ok = an._groups[0].vel.n > 0
    if not vel_ok:
        notices.append(
            Notice(
                "integration_too_short",
                f"record ({an.n / an.fs:.3g} s) shorter than the integration filters' settle "
                f"time ({an.settle / an.fs:.3g} s): velocity/displacement waveform metrics "
                "not computed (raise highpass_hz or record longer)",
            )
        )
    tsa_of: dict[int, tuple[TsaIndicators, ...]] = {}
    if math.isfinite(f_m_tsa) and live:
        per = channels_tsa(plan, tsa_data[live], f_m_tsa, phase if use_angle else None)
        tsa_of = dict(zip(live, per, strict=True))
    # a drift the TSA follows in the angle domain but the averaged spectrum does not (its
    # speed_not_steady notice): SER from order spectra of the TSA span (varying_speed)
    drift_ser = steady and use_angle and unsteady and phase is not None and math.isfinite(f_m_tsa)
    ser_angle: dict[int, OrderSer] = {}
    if drift_ser:
        assert phase is not None
        theta = (phase - phase[0]) / plan.teeth_pinion
        p_rev = samples_per_rev(
            an.fs, f_m / plan.teeth_pinion * (1 - 2 * MAX_TRACKED_CHANGE), plan.teeth_pinion, 2
        )
        for i in live:
            ser_angle[i] = angle_ser(
                tsa_data[i],
                theta,
                an.fs,
                teeth_pinion=plan.teeth_pinion,
                teeth_gear=plan.teeth_gear,
                pairs=s.ser_pairs,
                band_max_hz=plan.f_max_hz,
                samples_per_rev=p_rev,
            )
    channels: list[ChannelAnalysis] = []
    for i, name in enumerate(an.names):
        is_dead = bool(dead[i])
        cl = lines.get(i, ChannelLines(math.nan, (), ()))
        vel, disp = _integrated(an, i) if vel_ok else (None, None)
        tsa = tsa_of.get(i, ())
        channels.append(
            ChannelAnalysis(
                name=name,
                mesh_frequency_hz=cl.mesh_frequency_hz,
                harmonics=cl.harmonics,
                sidebands=cl.sidebands,
                accel=an.acc_m.metrics(i),
                velocity=vel,
                displacement=disp,
                velocity_rms_band_m_s=float(vel_band[i]),
                iso_zone="" if is_dead else iso_zone(float(vel_band[i]) * 1e3, s.machine_class),
                ser_pinion=math.nan
                if is_dead
                else ser_angle[i].ser_pinion
                if i in ser_angle
                else cl.ser("pinion", s.ser_pairs),
                ser_gear=math.nan
                if is_dead
                else ser_angle[i].ser_gear
                if i in ser_angle
                else cl.ser("gear", s.ser_pairs),
                tsa=tsa,
                spectrum_freqs_hz=spec.freqs_hz,
                spectrum_amplitude=spec.amplitude[i],
                dead=is_dead,
            )
        )
    f_p, f_g = rates["pinion"], rates["gear"]
    covered = _segments_end_s(an)
    tail = an.spec.samples_seen / an.fs - covered
    if tail > 1.0 / an.fs:
        notices.append(
            Notice(
                "record_tail_unanalysed",
                f"the last {tail:.3g} s of the record fall in no complete spectral segment "
                f"({s.segment_s:g} s): they count in the waveform metrics but not in the "
                "spectra",
                "info",
            )
        )
    varying = None
    if ser_angle:
        why = (
            "the speed drifts: the averaged spectrum's mesh harmonics and sidebands are smeared "
            "(SER is read from order spectra of the TSA span instead)"
        )
        angle = ["ser_pinion", "ser_gear"] if any(v.frames_used for v in ser_angle.values()) else []
        varying = VaryingSpeed(
            reason="speed drift within what the angle-domain TSA follows",
            not_judged={
                "harmonic_*_amplitude": why,
                "sideband_*_amplitude": why,
                **(
                    {}
                    if angle
                    else dict.fromkeys(
                        ("ser_pinion", "ser_gear"),
                        "no order-spectrum frame with the mesh order 20 dB above the noise",
                    )
                ),
            },
            angle_domain=(
                *angle,
                *sorted({f"{k}_{t.shaft}" for c in channels for t in c.tsa for k in t.indicators}),
            ),
            ser_frames={an.names[i]: (v.frames_used, v.frames) for i, v in ser_angle.items()},
            revs_per_frame=next(iter(ser_angle.values())).revs_per_frame,
            span_s=tsa_data.shape[1] / an.fs,
            transient=False,
        )
    return AnalysisResult(
        speed_rpm=60.0 * f_p,
        speed_source=speed_source,
        nominal_rpm=an.nominal,
        mesh_frequency_hz=f_m,
        pinion_rate_hz=f_p,
        gear_rate_hz=f_g,
        teeth_pinion=plan.teeth_pinion,
        teeth_gear=plan.teeth_gear,
        fs_hz=an.fs,
        n_samples=an.n,
        channels=tuple(channels),
        settings=s,
        notices=tuple(notices),
        resolution_hz=df,
        averages=spec.averages,
        nperseg=spec.nperseg,
        integration_method=an.integration_method,
        settle_s=an.settle / an.fs,
        speed_track_times_s=t_track,
        speed_track_rpm=rpm_track,
        speed_profile=profile,
        speed_method=speed_method,
        segments_end_s=covered,
        n_gaps=len(an.gaps),
        varying_speed=varying,
    )


def _integrated(an: Analyzer, i: int) -> tuple[WaveformMetrics, WaveformMetrics]:
    for g in an._groups:
        if g.sl.start <= i < g.sl.stop:
            return g.vel.metrics(i - g.sl.start), g.disp.metrics(i - g.sl.start)
    raise AssertionError(i)


def _segments_end_s(an: Analyzer) -> float:
    """Where the last complete spectral segment ends (s of the stream, gaps counted)."""
    return an.spec.segments_end / an.fs


def _tacho_profile(an: Analyzer, notices: list[Notice]) -> SpeedProfile | None:
    if an.tacho is None or an.stream.tacho is None:
        return None
    edges = an.tacho.times_s()
    info = an.stream.tacho
    ratio = 1.0 if info.shaft == "pinion" else an.zg / an.zp
    try:
        return profile_from_edges(edges, info.pulses_per_rev, shaft_ratio=ratio)
    except ProcessingError as exc:
        notices.append(Notice("tacho_unusable", f"tacho not used: {exc}"))
        return None


def _tsa_phase(
    an: Analyzer,
    data: NDArray[np.float64],
    spec: Spectrum,
    live: list[int],
    f_m: float,
    tacho: SpeedProfile | None,
    speed_source: str,
) -> tuple[NDArray[np.float64] | None, int]:
    """Mesh phase (rad) at every sample of the TSA span, and its disturbed end samples.

    The phase is None when there is none (no TSA span, no mesh line); the second value is the
    number of samples at each end that the band-pass disturbs.
    """
    s = an.s
    n = data.shape[1]
    if n < 16 or s.tsa_s == 0:
        return None, 0
    if tacho is not None and an.stream.tacho is not None:
        info = an.stream.tacho
        edges = an.tacho.times_s() if an.tacho is not None else np.zeros(0)
        inside = edges[edges <= n / an.fs + 1.0]
        if inside.size < 3:
            return None, 0
        theta = angle_from_edges(inside, info.pulses_per_rev, n, an.fs)
        z = an.zp if info.shaft == "pinion" else an.zg
        return theta * z, 0
    if speed_source != "estimated":
        return None, 0
    rates = an.plan.rates(f_m)
    bw = 0.45 * min(rates.values())
    k = round(f_m / an.spec.fs * an.spec.nperseg)
    power = spec.power
    best = max(live, key=lambda i: power[i, k])
    try:
        edge = edge_samples(n, an.fs, bw)
        return mend_ends(mesh_phase(data[best], an.fs, f_m, bandwidth_hz=bw), edge), edge
    except ProcessingError:
        return None, 0


def _tsa_long_enough(
    an: Analyzer, data: NDArray[np.float64], f_m: float, notices: list[Notice]
) -> bool:
    s = an.s
    n = data.shape[1]
    slow_rev = n / an.fs * f_m / max(an.zp, an.zg)
    if slow_rev < 2 * s.tsa_records:
        notices.append(
            Notice(
                "tsa_too_short",
                f"TSA span {n / an.fs:.3g} s holds too few revolutions for "
                f"{s.tsa_records} records: TSA indicators not computed",
            )
        )
        return False
    return True


def _record_profile(
    an: Analyzer, f_m: float, tsa_samples: int
) -> tuple[SpeedProfile | None, float | None]:
    """The tacho-less speed profile of the whole record from the streamed mesh baseband.

    With it, the phase deviation (mesh cycles, :func:`phase_deviation_cycles`) of the first
    ``tsa_samples`` samples (the TSA span), without the ``2 / bandwidth`` seconds at each end
    that the TSA span's own demodulation would disturb: None when the record's phase does not
    cover that much of the span (a long record, streamed in segments, keeps no phase).
    """
    bb = an.baseband
    if bb is None or bb.broken:
        return None, None
    long = an.long_profile
    if long is not None and long.pieces:  # a long record: streamed in segments
        try:
            if not long.finish(bb, f_m - bb.centre_hz):
                return None, None
            prof = long.profile(bb.centre_hz)
        except ProcessingError:
            return None, None
        return dataclasses.replace(
            prof,
            method=f"{prof.method}; the mesh band of channel {an.names[an.baseband_channel]} "
            f"streamed over the whole record (mixed down at {bb.centre_hz:.6g} Hz, decimated "
            f"x{bb.decimation})",
        ), None
    t0, rate, z = bb.result()
    bw = 0.45 * min(an.plan.rates(f_m).values())
    if z.shape[1] < 16 or not bw < rate / 4:
        return None, None
    x, off = z[0], f_m - bb.centre_hz
    try:
        ph = mesh_phase(x, rate, off, bandwidth_hz=bw)
    except ProcessingError:
        return None, None
    ph = ph + 2 * np.pi * (f_m - off) * (t0 + np.arange(x.size) / rate)
    edge = edge_samples(x.size, rate, bw)
    if x.size - 2 * edge < 3:
        return None, None
    prof = profile_from_phase(ph, rate, an.zp, edge=edge, t0_s=t0)
    return dataclasses.replace(
        prof,
        method=f"{prof.method}; the mesh band of channel {an.names[an.baseband_channel]} "
        f"streamed over the whole record (mixed down at {bb.centre_hz:.6g} Hz, decimated "
        f"x{bb.decimation})",
    ), _span_deviation(ph, t0, rate, edge, tsa_samples, an.fs, bw)


def _span_deviation(
    phase_rad: NDArray[np.float64],
    t0_s: float,
    rate_hz: float,
    edge: int,
    span_samples: int,
    fs_hz: float,
    bandwidth_hz: float,
) -> float | None:
    """Phase deviation (mesh cycles) of a decimated record phase over a TSA span's interior.

    The interior is the span without :func:`edge_samples` at each end (what the span's own
    demodulation leaves undisturbed); None unless the phase's undisturbed part covers it but
    for 1 % of its length and one decimated sample at each end (the decimating filter's
    first full window starts the record's phase a few hundredths of a second in).
    """
    if span_samples < 16:
        return None
    cut = edge_samples(span_samples, fs_hz, bandwidth_hz) / fs_hz
    lo_s, hi_s = cut, (span_samples - 1) / fs_hz - cut
    slack = 0.01 * (hi_s - lo_s) + 1 / rate_hz
    t_first = t0_s + edge / rate_hz
    t_last = t0_s + (phase_rad.size - 1 - edge) / rate_hz
    if t_first > lo_s + slack or t_last < hi_s - slack:
        return None
    i = np.arange(math.ceil((lo_s - t0_s) * rate_hz), math.floor((hi_s - t0_s) * rate_hz) + 1)
    i = i[(i >= edge) & (i < phase_rad.size - edge)]
    return phase_deviation_cycles(phase_rad[i]) if i.size >= 16 else None


def _time_mean_rpm(profile: SpeedProfile, end_s: float) -> float:
    """Time mean (rpm) of a profile over ``[span start, end_s]``.

    Each value is held over its share of the time between the midpoints to its neighbours.
    """
    t = profile.times_s
    edges = np.concatenate(([profile.span_s[0]], 0.5 * (t[1:] + t[:-1]), [end_s]))
    w = np.diff(edges)
    return float(np.sum(profile.rpm * w) / np.sum(w))


def _extend(
    profile: SpeedProfile,
    t_track: NDArray[np.float64],
    rpm_track: NDArray[np.float64],
    end_s: float,
) -> SpeedProfile:
    """The mesh-phase profile of the TSA span continued by the spectral ridge beyond it."""
    later = t_track > end_s
    if not later.any():
        return profile
    return SpeedProfile(
        times_s=np.concatenate([profile.times_s, t_track[later]]),
        rpm=np.concatenate([profile.rpm, rpm_track[later]]),
        uncertainty_rpm=profile.uncertainty_rpm,
        mean_rpm=profile.mean_rpm,
        span_s=(profile.span_s[0], float(t_track[later][-1])),
        source="mesh phase + spectrogram ridge",
        method=f"{profile.method} over the first {end_s:.3g} s (the TSA span); beyond it the "
        "per-segment ridge of the averaged spectra (parabolic interpolation)",
    )
