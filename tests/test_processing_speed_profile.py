"""Issue 15 (variable speed) and issue 14 (tacho): speed profile, order-tracked TSA.

The test signal is built in the angle domain (numpy), so its truth is exact: a pinion turning at
``800 (1 + eps sin(2 pi t / T))`` rpm over ``T = 20 s``, mesh harmonics 20, 8, 3 m/s^2 at
55 x the pinion angle, a pinion tooth fault as a Gaussian amplitude modulation half a tooth
wide once per pinion revolution, white noise 0.3 m/s^2 rms. Its mean speed is exactly 800 rpm
(a whole period of the drift).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gearbench_core.stream import ChannelInfo, StreamDescription, TachoInfo, make_block
from processing.analysis import AnalysisResult, AnalysisSettings, analyze
from processing.speed_profile import TachoEdges, profile_from_edges

FS = 8192.0
ZP, ZG = 55, 75
T = 20.0


def _theta(eps: float) -> np.ndarray:
    t = np.arange(int(T * FS)) / FS
    fp = 800.0 / 60
    # integral of fp (1 + eps sin(2 pi t / T)) dt
    return 2 * np.pi * fp * (t - eps * T / (2 * np.pi) * (np.cos(2 * np.pi * t / T) - 1))


def _signal(eps: float, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    theta = _theta(eps)
    x = sum(a * np.cos(h * ZP * theta + 0.3 * h) for h, a in ((1, 20.0), (2, 8.0), (3, 3.0)))
    ang = np.mod(theta, 2 * np.pi) - np.pi
    x = x * (1 + 0.3 * np.exp(-0.5 * (ang / (0.5 * 2 * np.pi / ZP)) ** 2))
    x = x + 0.3 * np.random.default_rng(seed).standard_normal(theta.size)
    tacho = 2.5 + 2.5 * np.tanh(5 * np.sin(theta))  # rising through 2.5 V at theta = 2 pi k
    return x[None, :].astype(np.float32), tacho.astype(np.float32)


def _run(eps: float, *, tacho: bool = False, **kw: object) -> AnalysisResult:
    x, v = _signal(eps)
    stream = StreamDescription(
        FS, (ChannelInfo("pinion_x"),), tacho=TachoInfo(pulses_per_rev=1) if tacho else None
    )
    blocks = (
        make_block(stream, x[:, i : i + 8192], i, i // 8192, v[i : i + 8192] if tacho else None)
        for i in range(0, x.shape[1], 8192)
    )
    return analyze(
        blocks,
        stream,
        teeth_pinion=ZP,
        teeth_gear=ZG,
        nominal_rpm=800.0,
        settings=AnalysisSettings(**kw),  # type: ignore[arg-type]
    )


@pytest.fixture(scope="module")
def steady() -> AnalysisResult:
    return _run(0.0)


@pytest.mark.parametrize("eps", [5e-4, 5e-3])
def test_a_drifting_speed_keeps_fm4_and_na4_and_the_mean_speed(
    steady: AnalysisResult, eps: float
) -> None:
    res = _run(eps)
    ref, got = steady.channels[0].metrics, res.channels[0].metrics
    # the constant-speed run stays in the time domain (its phase is a straight line) ...
    assert steady.channels[0].tsa[0].domain == "time"
    # ... the drifting one is order tracked: +-0.05 % over 20 s moves the mesh phase 1.2 cycles
    assert [t.domain for t in res.channels[0].tsa] == ["angle", "angle"]
    for key in ("fm4_pinion", "na4_pinion"):
        assert got[key] == pytest.approx(ref[key], rel=0.05), key
    assert ref["fm4_pinion"] > 20  # the fault is there to be kept (Gaussian d: 3)
    # mean speed over the record within 0.05 % (the truth is 800 rpm exactly)
    assert res.speed_rpm == pytest.approx(800.0, rel=5e-4)
    doc = res.to_dict()
    prof = doc["speed_profile"]
    assert prof["source"] == "mesh phase" and len(prof["times_s"]) == len(prof["rpm"]) > 100
    # the profile follows the drift: 800 (1 + eps sin(2 pi t / T)) within 0.02 % + its scatter
    truth = 800 * (1 + eps * np.sin(2 * np.pi * np.asarray(prof["times_s"]) / T))
    assert (
        np.max(np.abs(np.asarray(prof["rpm"]) - truth)) < 0.0002 * 800 + 4 * prof["uncertainty_rpm"]
    )
    assert doc["channels"][0]["indicator_domain"]["fm4_pinion"] == "angle"
    assert doc["speed_method"].startswith("mean of the speed profile")


def test_without_order_tracking_the_drift_biases_fm4(steady: AnalysisResult) -> None:
    # the reason for the angle domain: the constant-rate TSA of the +-0.05 % drift
    res = _run(5e-4, angle_domain="never")
    assert res.channels[0].tsa[0].domain == "time"
    ref, got = steady.channels[0].metrics["fm4_pinion"], res.channels[0].metrics["fm4_pinion"]
    assert got < 0.7 * ref
    # and it is said, in the JSON too
    assert "speed_drift" in [n["code"] for n in res.to_dict()["notices"]]
    assert "speed_drift" not in [n.code for n in steady.notices]


def test_a_run_up_that_leaves_the_search_window_is_named() -> None:
    # 400 -> 1200 rpm in 20 s around a nominal 800 (issue 15: no warning on 96c5319): the
    # mesh line sweeps 367 -> 1100 Hz, mostly outside +-3 % of any one frequency
    t = np.arange(int(T * FS)) / FS
    theta = 2 * np.pi * (400 / 60 * t + (800 / 60 / T) / 2 * t * t)
    x = (20 * np.cos(ZP * theta) + 0.3 * np.random.default_rng(5).standard_normal(t.size))[
        None, :
    ].astype(np.float32)
    res = analyze(
        (x[:, i : i + 8192] for i in range(0, x.shape[1], 8192)),
        fs_hz=FS,
        channel_names=["c0"],
        teeth_pinion=ZP,
        teeth_gear=ZG,
        nominal_rpm=800.0,
    )
    note = next((n for n in res.notices if n.code == "speed_not_steady"), None)
    assert note is not None, res.warnings
    assert not res.channels[0].tsa  # no constant-speed TSA of a run-up


def test_the_angle_domain_on_request_agrees_with_the_time_domain_at_constant_speed(
    steady: AnalysisResult,
) -> None:
    res = _run(0.0, angle_domain="always")
    assert res.channels[0].tsa[0].domain == "angle"
    for key in ("fm4_pinion", "na4_pinion", "fm4_gear", "er_pinion"):
        assert res.channels[0].metrics[key] == pytest.approx(
            steady.channels[0].metrics[key], rel=0.03
        ), key


def test_tacho_speed_within_0_01_percent_on_a_steady_run() -> None:
    res = _run(0.0, tacho=True)
    assert res.speed_source == "tacho"
    assert res.speed_rpm == pytest.approx(800.0, rel=1e-4)
    prof = res.speed_profile
    assert prof is not None and prof.source == "tacho"
    # 266 revolutions in 20 s: one speed value per revolution
    assert prof.rpm.size == pytest.approx(266, abs=1)
    assert np.max(np.abs(prof.rpm - 800.0)) < 0.05  # per revolution, interpolated edges


def test_tacho_angle_order_tracks_a_drift() -> None:
    res = _run(5e-3, tacho=True, angle_domain="always")
    ref = _run(0.0, tacho=True).channels[0].metrics
    assert res.channels[0].tsa[0].domain == "angle"
    assert res.speed_rpm == pytest.approx(800.0, rel=5e-4)
    for key in ("fm4_pinion", "na4_pinion"):
        assert res.channels[0].metrics[key] == pytest.approx(ref[key], rel=0.05), key


def test_tacho_edges_are_found_between_samples_and_across_blocks() -> None:
    # a 10.3 Hz sine through 0 V rising at t = k / 10.3 s, split in odd-sized blocks
    fs = 1000.0
    t = np.arange(3000) / fs
    v = np.sin(2 * np.pi * 10.3 * t)
    det = TachoEdges(fs, 0.0)
    for i in range(0, t.size, 77):
        det.feed(v[i : i + 77], i)
    edges = det.times_s()
    truth = np.arange(1, edges.size + 1) / 10.3
    # linear interpolation of a sine near its zero crossing: error ~ (w dt)^2 / 12 of dt
    assert np.max(np.abs(edges - truth)) < 1e-6
    prof = profile_from_edges(edges, 1)
    assert prof.mean_rpm == pytest.approx(60 * 10.3, rel=1e-6)


def test_analyze_command_order_tracks_on_request(capsys: pytest.CaptureFixture[str]) -> None:
    import json
    from pathlib import Path

    from gearbench.cli import main

    rec = Path(__file__).resolve().parent.parent / "recordings" / "example_tooth_crack.mcap"
    assert main(["analyze", str(rec), "--json"]) == 0
    auto = json.loads(capsys.readouterr().out)
    assert main(["analyze", str(rec), "--angle-domain", "always", "--json"]) == 0
    angle = json.loads(capsys.readouterr().out)
    for a, b in zip(auto["channels"], angle["channels"], strict=True):
        assert a["indicator_domain"]["fm4_pinion"] == "time"
        assert b["indicator_domain"]["fm4_pinion"] == "angle"
        # (how far the two domains differ on the examples: docs/processing.md)
        assert math.isfinite(b["metrics"]["fm4_pinion"]) and b["metrics"]["fm4_pinion"] > 3
    assert angle["speed_rpm"] == pytest.approx(auto["speed_rpm"], rel=5e-5)


@pytest.mark.parametrize("nominal", [800.0, None])
def test_the_mean_speed_of_a_drifting_record_longer_than_the_tsa_span(
    nominal: float | None,
) -> None:
    # 40 s at 800 (1 + 0.005 sin(2 pi t / 40 s)) rpm: mean exactly 800; the TSA span is the
    # first 20 s (mean 805.1 rpm there). With a nominal speed the mesh band is streamed over
    # the whole record; without one (searched) the spectral ridge continues the TSA span.
    n = int(40 * FS)
    t = np.arange(n) / FS
    fp, eps, period = 800.0 / 60, 5e-3, 40.0
    theta = 2 * np.pi * fp * (t - eps * period / (2 * np.pi) * (np.cos(2 * np.pi * t / period) - 1))
    x = sum(a * np.cos(h * ZP * theta) for h, a in ((1, 20.0), (2, 8.0), (3, 3.0)))
    x = (x + 0.3 * np.random.default_rng(9).standard_normal(n))[None, :].astype(np.float32)
    res = analyze(
        (x[:, i : i + 8192] for i in range(0, n, 8192)),
        fs_hz=FS,
        channel_names=["c0"],
        teeth_pinion=ZP,
        teeth_gear=ZG,
        nominal_rpm=nominal,
    )
    prof = res.speed_profile
    assert prof is not None
    if nominal is None:
        assert prof.source == "mesh phase + spectrogram ridge"
        assert res.speed_method.startswith("time mean of the speed profile")
        assert res.speed_rpm == pytest.approx(800.0, rel=5e-4)
    else:
        assert prof.source == "mesh phase"
        assert res.speed_method == "mean of the speed profile (mesh phase, whole record)"
        # the whole record but the band-pass edges (2 / 4.4 Hz = 0.45 s at each end)
        assert prof.span_s[0] < 0.6 and prof.span_s[1] > 39.4
        truth = 800 * (1 + eps * np.sin(2 * np.pi * prof.times_s / period))
        # within 0.05 % everywhere (measured: 0.036 % worst, at the drift's extremes, where the
        # band-pass of the demodulation trims the frequency modulation's outer lines)
        assert np.max(np.abs(prof.rpm - truth)) < 5e-4 * 800
        assert res.speed_rpm == pytest.approx(800.0, rel=1e-4)


def test_tracking_heterodyne_follows_a_chirp_off_its_reference_to_the_ends() -> None:
    """A mesh line chirping 300 -> 600 Hz with a slow phase wobble, its reference off by 0.8 Hz
    and a sideband 0.3 of it 6 Hz away (channel 0), or its harmonic 2 alone (channel 1): the
    tracked phase is the line's to 5 x its noise more than 1 s from the ends (the sideband is
    60 dB down; white noise 0.05 rms in the +-1.15 x 2.5 Hz band against the baseband line of
    half its amplitude: 1.9e-3 rad rms for the line of 1, 3.7e-3 for 0.5) and to 0.15 rad
    at the very ends, where the band-pass straddles the padding (0.15 rad is 0.02 % of the
    speed over a 0.2 s window at 300 Hz); the samples run to within 50 ms of each end.
    """
    import scipy.signal

    from processing.speed_profile import _mix_decimate, tracked_harmonic_phases

    fs, dur = 8192.0, 6.0
    t = np.arange(int(dur * fs)) / fs
    wob = 0.3 * np.sin(2 * np.pi * 0.4 * t)  # rad, a speed fluctuation
    phase = 2 * np.pi * (300 * t + 25 * t**2) + wob
    rng = np.random.default_rng(5)
    x = np.cos(phase) + 0.3 * np.cos(phase + 2 * np.pi * 6 * t) + 0.05 * rng.standard_normal(t.size)
    x2 = np.vstack([x, 0.5 * np.cos(2 * phase) + 0.05 * rng.standard_normal(t.size)])
    ref = phase - wob + 2 * np.pi * 0.8 * t  # the reference: no wobble, 0.8 Hz off
    hps = tracked_harmonic_phases(x2, fs, ref, [1, 2], bandwidth_hz=2.5)
    for c, k, amp in ((0, 1, 1.0), (1, 2, 0.5)):
        hp = hps[c][k - 1]
        sigma = math.sqrt(0.05**2 * 2 * 1.15 * 2.5 / fs / 2) / (amp / 2)  # quadrature noise
        assert hp.index[0] * 1.0 / fs < 0.05 and hp.index[-1] / fs > dur - 0.05
        err = hp.phase_rad - k * phase[hp.index]
        err -= np.median(err)  # the demodulated phase is defined up to a constant
        inner = (hp.index / fs > 1.0) & (hp.index / fs < dur - 1.0)
        assert np.abs(err[inner]).max() < 5 * sigma, (c, k, np.abs(err[inner]).max(), sigma)
        assert np.abs(err).max() < 0.15, (c, k, np.abs(err).max())
        assert np.median(hp.amplitude) == pytest.approx(amp / 2, rel=0.02)
    # the chunked mixer-decimator is resample_poly of the mixed signal
    taps = scipy.signal.firwin(2 * 3 * 37 + 1, 0.02)
    want = scipy.signal.resample_poly(x * np.exp(-2j * ref), 1, 37, window=taps)
    got = _mix_decimate(x[None], ref, [2], taps, 37, chunk=101)[0, 0]
    assert np.allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("eps", [0.0, 1e-5, 1e-4])
def test_the_record_phase_screens_the_tsa_span_like_its_own_phase(
    monkeypatch: pytest.MonkeyPatch, eps: float
) -> None:
    """Issue 18: the span's full-rate phase is skipped when the record's decimated phase shows
    the span far within the drift tolerance; the result is the same as with it demodulated.

    eps 0 and 1e-5 (drifts of ~0.004 / ~0.028 mesh cycles by the span's own phase) are
    screened; 1e-4 (~0.25 cycles, angle domain) is not. Both paths give the same
    ``to_dict()``, and the screen's deviation agrees with the span's own within 10 % or a
    tenth of the tolerance (it reads a 1 % shorter window on another signal path: decimated
    baseband against full rate).
    """
    import processing.analysis.summary as summary
    from processing.order_tracking import phase_deviation_cycles

    seen: dict[str, float] = {}
    record_profile, tsa_phase = summary._record_profile, summary._tsa_phase

    def spy_record(*a: object, **k: object) -> object:
        whole, dev = record_profile(*a, **k)  # type: ignore[arg-type]
        seen["screen"] = math.nan if dev is None else dev
        return whole, dev

    def spy_span(*a: object, **k: object) -> object:
        phase, edge = tsa_phase(*a, **k)  # type: ignore[arg-type]
        seen["span"] = phase_deviation_cycles(phase[edge : phase.size - edge])
        return phase, edge

    monkeypatch.setattr(summary, "_record_profile", spy_record)
    monkeypatch.setattr(summary, "_tsa_phase", spy_span)
    screened = _run(eps)
    demodulated_anyway = "span" in seen
    monkeypatch.setattr(summary, "SCREEN_FRACTION", 0.0)  # always the span's own phase
    full = _run(eps)
    tol = AnalysisSettings().tsa_phase_tolerance_cycles
    assert demodulated_anyway == (eps > 5e-5)
    assert seen["screen"] == pytest.approx(seen["span"], rel=0.10, abs=0.1 * tol)
    assert (seen["span"] < 0.8 * tol) == (eps < 5e-5)
    assert json.dumps(screened.to_dict(), sort_keys=True, default=str) == json.dumps(
        full.to_dict(), sort_keys=True, default=str
    )


def test_the_polyphase_baseband_is_the_fir_at_every_decimated_sample() -> None:
    """Issue 18: MeshBaseband's polyphase decimation against the direct float64 sum
    y[n] = sum_j h[j] z[n - j] at its output samples n = first, first + D, ..., fed in odd
    blocks: equal to float32 rounding (2e-6 of the largest output)."""
    from processing.speed_profile import MeshBaseband

    rng = np.random.default_rng(7)
    n = 40_000
    x = (3.0 * rng.standard_normal(n) + np.cos(2 * np.pi * 733.0 * np.arange(n) / FS))[None, :]
    bb = MeshBaseband(FS, 1, 733.33, 50.0)
    for a, b in ((0, 5_000), (5_000, 5_003), (5_003, 31_111), (31_111, n)):
        bb.feed(x[:, a:b].astype(np.float32), a)
    t0, rate, z = bb.result()
    k, d = bb.taps.size, bb.decimation
    mixed = x[0].astype(np.float32).astype(np.float64) * np.exp(
        -2j * np.pi * 733.33 / FS * np.arange(n)
    )
    full = np.convolve(mixed, bb.taps.astype(np.float64))[:n]  # y[m] for m = 0..n-1
    first = round(t0 * FS + (k - 1) / 2)
    ref = full[first : first + d * z.shape[1] : d]
    assert first >= k - 1 and ref.size == z.shape[1] > 900 and rate == FS / d
    assert np.max(np.abs(z[0] - ref)) <= 2e-6 * np.max(np.abs(ref))
