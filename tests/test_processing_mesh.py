"""Mesh detection on analytic AM signals: speed, harmonics, sidebands and their attribution."""

from __future__ import annotations

import numpy as np
import pytest

from processing.analysis import AnalysisResult, AnalysisSettings, analyze
from processing.errors import ProcessingError

FS = 8192.0
ZP, ZG = 55, 75


def _mesh_signal(
    rpm: float,
    duration_s: float,
    rng: np.random.Generator,
    *,
    depth_pinion: float,
    depth_gear: float,
    noise: float,
    harmonics: tuple[float, ...] = (1.0, 0.4, 0.15),
) -> np.ndarray:
    """Mesh harmonics, the fundamental amplitude-modulated at both shaft rates, white noise.

    x = sum_h A_h cos(h w_m t) + A_1 cos(w_m t) (m_p cos(w_p t + 0.4) + m_g cos(w_g t + 1.1)):
    each sideband of harmonic 1 has peak amplitude m A_1 / 2, no other sidebands.
    """
    n = int(duration_s * FS)
    t = np.arange(n) / FS
    fp = rpm / 60
    fg, fm = fp * ZP / ZG, ZP * fp
    x = sum(a * np.cos(2 * np.pi * (h + 1) * fm * t + 0.3 * h) for h, a in enumerate(harmonics))
    mod = depth_pinion * np.cos(2 * np.pi * fp * t + 0.4) + depth_gear * np.cos(
        2 * np.pi * fg * t + 1.1
    )
    x = x + harmonics[0] * mod * np.cos(2 * np.pi * fm * t)
    return np.asarray(x + noise * rng.standard_normal(n))


def _run(x: np.ndarray, nominal: float | None, **kw: object) -> AnalysisResult:
    names = [f"ch{i}" for i in range(x.shape[0])]
    blocks = (x[:, i : i + 8192].astype(np.float32) for i in range(0, x.shape[1], 8192))
    return analyze(
        blocks,
        fs_hz=FS,
        channel_names=names,
        teeth_pinion=ZP,
        teeth_gear=ZG,
        nominal_rpm=nominal,
        settings=AnalysisSettings(**kw),  # type: ignore[arg-type]
    )


@pytest.fixture(scope="module")
def am_result() -> tuple[AnalysisResult, float]:
    rng = np.random.default_rng(6)
    rpm = 803.7  # not the seed's 800: line positions fall between bins
    # ch0: pinion AM depth 0.02 (sidebands 0.01 = -40 dB below the mesh line); ch1: gear
    # AM depth 0.02; noise 0.02 m/s^2 rms puts the floor ~31 dB below these sidebands.
    x = np.vstack(
        [
            _mesh_signal(rpm, 40.0, rng, depth_pinion=0.02, depth_gear=0.0, noise=0.02),
            _mesh_signal(rpm, 40.0, rng, depth_pinion=0.0, depth_gear=0.02, noise=0.02),
        ]
    )
    return _run(x, None, tsa_s=0.0), rpm


def test_speed_estimate_without_a_nominal_speed_within_0_05_percent(
    am_result: tuple[AnalysisResult, float],
) -> None:
    res, rpm = am_result
    assert res.speed_source == "estimated"
    # Acceptance: 0.05 %. (With 64 dB line SNR and 19 averages the fit is far better.)
    assert res.speed_rpm == pytest.approx(rpm, rel=5e-4)
    assert res.speed_rpm == pytest.approx(rpm, rel=1e-6)
    assert res.mesh_frequency_hz == pytest.approx(ZP * rpm / 60, rel=1e-6)


def test_harmonics_have_their_amplitudes(am_result: tuple[AnalysisResult, float]) -> None:
    res, _ = am_result
    for ch in res.channels:
        amps = [h.amplitude for h in ch.harmonics]
        # Flat-top kernel fit: 0.5 % (tone acceptance) holds for every harmonic.
        np.testing.assert_allclose(amps, [1.0, 0.4, 0.15], rtol=0.005)
        assert all(h.significant for h in ch.harmonics)


def test_am_sidebands_40_db_down_found_within_2_percent_and_attributed(
    am_result: tuple[AnalysisResult, float],
) -> None:
    res, rpm = am_result
    fp, fm = rpm / 60, ZP * rpm / 60
    fg = fp * ZP / ZG
    for ch, true_shaft in zip(res.channels, ("pinion", "gear"), strict=True):
        sig = [s for s in ch.sidebands if s.significant]
        # Exactly the two first-order sidebands of harmonic 1 of the modulating shaft.
        assert sorted((s.harmonic, s.offset_order, s.shaft) for s in sig) == [
            (1, -1, true_shaft),
            (1, 1, true_shaft),
        ]
        for s in sig:
            rate = fp if s.shaft == "pinion" else fg
            assert s.frequency_hz == pytest.approx(fm + s.offset_order * rate, abs=1e-3)
            # Acceptance: 2 %; sideband 0.01 = -40 dB under the 1.0 mesh line.
            assert s.amplitude == pytest.approx(0.01, rel=0.02)
            assert s.resolved
            assert 20 * np.log10(s.amplitude / ch.harmonics[0].amplitude) == pytest.approx(
                -40, abs=0.2
            )
        # The other shaft's sidebands are not there (noise only): below the significance.
        other = [s for s in ch.sidebands if s.harmonic == 1 and s.shaft != true_shaft]
        assert all(not s.significant for s in other)


def test_ser_counts_the_stated_pairs(am_result: tuple[AnalysisResult, float]) -> None:
    res, _ = am_result
    f = res.features
    ser = f[(f["channel"] == "ch0") & (f["feature"] == "ser_pinion")].iloc[0]
    # 2 x 0.01 / 1.0 from the real pair; the 2 noise-only pairs add < 0.0025 (floor ~3e-4 each).
    assert ser["value"] == pytest.approx(0.02, abs=0.0025)
    assert "3 sideband pairs" in ser["method"]


def test_nominal_speed_off_by_3_percent_still_finds_the_line(rng: np.random.Generator) -> None:
    rpm = 812.0
    x = _mesh_signal(rpm, 12.0, rng, depth_pinion=0.05, depth_gear=0.05, noise=0.05)[None, :]
    res = _run(x, 0.97 * rpm, tsa_s=0.0)
    assert res.speed_source == "estimated"
    assert res.speed_rpm == pytest.approx(rpm, rel=5e-4)


def test_coarse_resolution_flags_unresolved_sidebands(rng: np.random.Generator) -> None:
    x = _mesh_signal(800.0, 6.0, rng, depth_pinion=0.05, depth_gear=0.05, noise=0.01)[None, :]
    res = _run(x, 800.0, segment_s=1.0, tsa_s=0.0)
    # 1 Hz bins: pinion (13.33 Hz) and gear (9.78 Hz) sidebands are 3.56 Hz apart, less than
    # the 7 bins a flat-top line fit needs: flagged, not silently mixed.
    assert any("cannot separate" in w for w in res.warnings)
    assert any(not s.resolved for s in res.channels[0].sidebands)


def test_mesh_frequency_above_nyquist_is_an_error() -> None:
    with pytest.raises(ProcessingError, match="above Nyquist"):
        _run(np.zeros((1, 100)), 9000.0)  # 55 x 9000 / 60 = 8250 Hz > 4096 Hz


def test_no_line_and_no_nominal_speed_is_an_error(rng: np.random.Generator) -> None:
    with pytest.raises(ProcessingError, match="no mesh line found"):
        _run(rng.standard_normal((1, int(8 * FS))), None, tsa_s=0.0)
