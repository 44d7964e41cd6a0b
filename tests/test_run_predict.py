"""The one prediction path: model -> bench model -> typed lines, the measured noise floor,
calibration, a real recording predicted from its own bench description, one pass."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from acquisition.contracts import ChannelInfo
from acquisition.synthetic import SyntheticConfig, SyntheticNI9234
from gearbench.calibrate import calibrate_lumped
from gearbench.pipeline import JobResult, validate_recording
from gearbench.prediction import (
    PredictionBench,
    SensorPrediction,
    bench_for_recording,
    noise_floor_rms,
    predict_lumped,
    response_harmonics,
)
from gearbench_core.lines import LineId
from models.bench import BenchModel, BenchParams, SupportCoefficients, TransferParams
from models.bench.transfer import housing_transfer
from models.geometry import GearPair, OperatingPoint
from models.response import Response
from processing.features import Feature, feature_table
from processing.spectra import amplitude_spectrum

FS = 8192.0


def _dft(x: np.ndarray, f: float) -> complex:
    t = np.arange(x.shape[-1]) / FS
    return complex(2.0 * np.mean(x * np.exp(-2j * np.pi * f * t)))


def _bench(cfg: SyntheticConfig) -> PredictionBench:
    src = SyntheticNI9234(cfg)  # its stream and metadata: no sample is generated
    return bench_for_recording(src.metadata, src.stream)


def test_lumped_prediction_matches_the_synthetic_source_output() -> None:
    # 10 s of the noise-free source; the last 9 s hold whole numbers of mesh (6600), pinion
    # (120) and gear (88) cycles, so a rectangular DFT reads each line without leakage. The
    # first second (AC-coupling transient of the card) is skipped.
    cfg = SyntheticConfig(duration_s=10.0, noise_rms_m_s2=0.0)
    with SyntheticNI9234(cfg) as src:
        x = np.concatenate([b.data for b in src.blocks()], axis=1).astype(float)[:, 8192:]
    pred = predict_lumped(_bench(cfg)).prediction
    checked = 0
    for i, ch in enumerate(pred.channels):
        for pl in pred.channel_lines(ch):
            if pl.label in ("h1", "h2", "h3", "h1+1p", "h1-1p", "h1+1g", "h1-1g"):
                # 1 %: the speed fluctuation (0.7 Hz, not periodic in 9 s) leaks a little
                # and the card's 24-bit quantisation adds ~1e-6 m/s^2
                z = _dft(x[i], pl.f_hz)
                assert abs(z) == pytest.approx(pl.amplitude_m_s2, rel=0.01), (ch, pl.label)
                checked += 1
    assert checked == 28
    # phases: the mesh phase at t = 0 is a convention of the generator (its speed-fluctuation
    # term starts the mesh 0.2 rad on), but the phase between channels is physics (transfer
    # and supports): within 0.01 rad on h1..h3
    for k in (1, 2, 3):
        ref = pred.line(pred.channels[0], LineId(k))
        assert ref is not None
        z0 = _dft(x[0], ref.f_hz)
        for i, ch in enumerate(pred.channels[1:], start=1):
            pl = pred.line(ch, LineId(k))
            assert pl is not None
            measured = np.angle(_dft(x[i], pl.f_hz) / z0)
            predicted = pl.phase_rad - ref.phase_rad
            assert abs(np.angle(np.exp(1j * (measured - predicted)))) < 0.01, (ch, k)


def test_forgotten_coefficients_come_back_the_same() -> None:
    """validate drops the bench's cached modulation grids after its models (memory); a later
    user (calibration, a run-up sweep) gets the same numbers computed again."""
    bench = _bench(SyntheticConfig(duration_s=1.0))
    before = bench.coefficients()
    assert bench.coefficients() is before  # cached
    bench.forget_coefficients()
    again = bench.coefficients()
    assert again is not before
    assert len(again) == len(before)
    for a, b in zip(again, before, strict=True):
        np.testing.assert_array_equal(a, b)  # the same computation: identical


def test_signal_synthesis_is_exact_and_noise_has_the_requested_rms() -> None:
    h = np.zeros((1, 3), dtype=np.complex128)
    h[0, 1] = 2.0 * np.exp(0.3j)
    h[0, 2] = 0.5j
    p = SensorPrediction.bare("lumped", 256.0, ("pinion_x",), h)
    assert [pl.label for pl in p.lines[0]] == ["h1", "h2"]
    x = p.signal(FS, 8192)[0]  # 1 s: whole cycles of 256 and 512 Hz
    assert _dft(x, 256.0) == pytest.approx(2.0 * np.exp(0.3j), abs=1e-9)
    assert _dft(x, 512.0) == pytest.approx(0.5j, abs=1e-9)
    # a mesh-phase shift of phi moves harmonic k by k phi
    xs = p.signal(FS, 8192, phase_shift_rad=0.2)[0]
    assert _dft(xs, 512.0) == pytest.approx(0.5j * np.exp(0.4j), abs=1e-9)
    xn = p.signal(FS, 81920, noise_rms_m_s2=[0.1])[0] - p.signal(FS, 81920)[0]
    # 81920 samples: the sample std of unit noise is within 1 % (about 4 standard errors)
    assert float(np.std(xn)) == pytest.approx(0.1, rel=0.01)


def test_contact_prediction_reads_harmonics_through_the_housing_transfer() -> None:
    f_m = 733.3333333333334
    n = 32 * 60
    t = np.arange(n) / (32 * f_m)
    w = 2 * np.pi * f_m
    q1, q2 = 1e-7 * np.exp(0.7j), 2e-8 * np.exp(-1.1j)
    disp = np.zeros((6, n))
    vel = np.zeros((6, n))
    disp[1] = np.real(q1 * np.exp(1j * w * t) + q2 * np.exp(2j * w * t))  # y_p
    vel[1] = np.real(1j * w * q1 * np.exp(1j * w * t) + 2j * w * q2 * np.exp(2j * w * t))
    z = np.zeros(n)
    resp = Response(
        "contact",
        t,
        disp,
        vel,
        np.zeros((6, n)),
        z,
        z,
        z,
        z,
        z,
        np.ones(n, dtype=np.int64),
        800.0,
        165.0,
        f_m,
    )
    sup = SupportCoefficients((3e7, 2e7, 4e7, 5e7), (100.0, 80.0, 120.0, 150.0))
    tp = TransferParams(housing_mass_kg=8.0)
    chans = (ChannelInfo("pinion_y", "pinion bearing housing", "y"),)
    bench = PredictionBench(
        BenchModel(BenchParams(transfer=tp), GearPair(), chans, FS), OperatingPoint()
    )
    h = response_harmonics(resp, bench, sup, n_periods=40, n_harmonics=3)
    for k, q in ((1, q1), (2, q2)):
        expect = complex(housing_transfer(k * f_m, 2e7, 80.0, tp)) * q
        # whole periods of a periodic signal: the FFT bin is exact to rounding
        assert h[0, k] == pytest.approx(expect, rel=1e-9)
    assert abs(h[0, 3]) < 1e-12


def test_noise_floor_of_white_noise_from_its_averaged_spectrum(rng: np.random.Generator) -> None:
    sigma = 0.07
    x = rng.standard_normal(int(10 * FS)) * sigma
    x += 3.0 * np.sin(2 * np.pi * 733.3 * np.arange(x.size) / FS)  # a line must not bias it
    spec = amplitude_spectrum(x, FS, window="flattop", nperseg=32768, overlap=0.5)
    est = noise_floor_rms(
        spec.amplitude,
        spec.freqs_hz,
        fs_hz=FS,
        nperseg=32768,
        window="flattop",
        averages=spec.averages,
    )
    # ~11000 bins in the band: the median's statistical error is about 1 %
    assert est == pytest.approx(sigma, rel=0.04)


def test_calibration_recovers_parameters_from_exact_features() -> None:
    cfg = SyntheticConfig(duration_s=10.0)
    b = _bench(cfg)
    p0 = cfg.lumped_params
    true = replace(
        p0,
        mesh_stiffness_amplitude_n_per_m=1.4e7,
        support_damping_ratio=0.08,
        k_py_n_per_m=p0.k_py_n_per_m * 1.3,
        k_gy_n_per_m=p0.k_gy_n_per_m * 0.8,
    )
    pred = predict_lumped(b, true).prediction
    meas = feature_table(
        Feature(ch, pl.line.feature, pl.amplitude_m_s2, "m/s^2")
        for ch in pred.channels
        for pl in pred.channel_lines(ch)
        if not pl.line.is_sideband and pl.line.harmonic <= 3
    )
    cal = calibrate_lumped(meas, b)
    assert cal.success and cal.n_features == 12
    # noise-free data: the optimum is the truth, to the solver's tolerance
    for name, fitted in zip(cal.names, cal.fitted, strict=True):
        assert fitted == pytest.approx(getattr(true, name), rel=1e-4), name
    assert cal.cost_after < 1e-12 < cal.cost_before


@pytest.mark.slow
def test_calibration_on_a_recording_made_with_other_parameters(tmp_path: Path) -> None:
    from acquisition.recording import record

    p0 = SyntheticConfig().lumped_params
    true = replace(p0, mesh_stiffness_amplitude_n_per_m=1.35e7, support_damping_ratio=0.07)
    rec = tmp_path / "other.mcap"
    record(SyntheticNI9234(SyntheticConfig(duration_s=10.0, lumped=true)), rec)
    res = validate_recording(rec, out_dir=tmp_path / "v", calibrate=True, report=False)
    assert res.overall == "fail"  # the seed preset misses the harmonics by ~35 %
    assert any(m.kind == "harmonic_amplitude" for m in res.score.failed())
    cal = res.calibration
    assert cal is not None
    fitted = {p["name"]: p for p in cal["parameters"]}
    for name in ("mesh_stiffness_amplitude_n_per_m", "support_damping_ratio"):
        p = fitted[name]
        # within 3 sigma of the truth plus 3 % (noise of 0.05 m/s^2 on lines of 0.4..15 m/s^2)
        assert abs(p["fitted"] - getattr(true, name)) <= 3 * p["std"] + 0.03 * getattr(true, name)
    assert cal["cost_after"] < 0.05 * cal["cost_before"]
    assert cal["score_before"]["overall"] == "fail"
    assert cal["score_after"]["overall"] == "pass"
    assert math.isfinite(cal["parameters"][0]["std"])


def test_contact_model_summary_mean_forces_are_exact_time_means() -> None:
    from gearbench.prediction import model_summary
    from models.contact import ContactParams, mean_forces, simulate_contact

    pair, op = GearPair(), OperatingPoint(speed_rpm=800.0, load_torque_nm=165.0)
    f_m = pair.mesh_frequency_hz(op.speed_rpm)
    # as the run/validate contact stage: 32 output samples per mesh period
    resp = simulate_contact(pair, op, ContactParams(), duration_s=0.1, out_step_s=1 / (32 * f_m))
    s = model_summary(response=resp)
    # the same window as the summary (its last 20 mesh periods): the exact integrals
    exact = mean_forces(resp, float(resp.last_periods(20).t_s[0]))
    assert s["F_p mean (N)"] == exact["normal_mean"]
    assert s["F_t mean (N)"] == exact["tangential_mean"]
    # torque balance of the gear: mean F_t = T / r_g; with friction the contact is off the
    # pitch point (about 0.4 %, as in tests/test_contact.py), acceptance 1 %. The sampled mean
    # at 32 points per period aliases the impulsive pair forces to +2.2 %: it fails this.
    target = op.load_torque_nm / pair.pitch_radius_gear_m
    assert abs(s["F_t mean (N)"] / target - 1) < 0.01
    assert abs(resp.last_periods(20).mesh_force_summary()["tangential_mean"] / target - 1) > 0.01


# --- a real recording, predicted from its own bench description -----------------------------
@pytest.fixture(scope="module")
def imported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recording that says it is not synthetic (as an import writes it), 6 s."""
    from acquisition.recording import record

    path = tmp_path_factory.mktemp("imported") / "imported.mcap"
    src = SyntheticNI9234(SyntheticConfig(duration_s=6.0, seed=5))
    md = replace(src.metadata, source="tdms import", run_id="imported-run", seed=None)
    record(src, path, metadata=md)
    return path


@pytest.mark.slow
def test_an_imported_recording_is_predicted_from_its_bench_toml_without_synthetic_config(
    imported: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import acquisition.synthetic as synthetic
    from gearbench.cli import main

    def refuse(self: object, *args: object, **kwargs: object) -> None:
        raise AssertionError("SyntheticConfig constructed for a non-synthetic recording")

    monkeypatch.setattr(synthetic.SyntheticConfig, "__init__", refuse)
    heavy = tmp_path / "bench_20kg.toml"
    heavy.write_text("[transfer]\nhousing_mass_kg = 20.0\n")
    light = tmp_path / "bench_10kg.toml"
    light.write_text("# the default bench, written out\n[transfer]\nhousing_mass_kg = 10.0\n")
    docs = {}
    for name, bench in (("light", light), ("heavy", heavy)):
        out = tmp_path / name
        rc = main(["validate", str(imported), "--bench", str(bench), "-o", str(out), "--json"])
        assert rc in (0, 1)
        docs[name] = json.loads((out / "report.json").read_text())
        prov = docs[name]["provenance"]["bench model of the predictions"]
        assert prov["description"] == f"bench description {bench}"
        assert prov["parameters"]["transfer"]["housing_mass_kg"] in (10.0, 20.0)
    assert docs["light"]["overall"] == "pass"  # the bench it was made on
    # without a resonance the housing is a mass line: twice the mass, half every mesh line
    lines = {
        name: {(r["channel"], r["line"]): r["amplitude_m_s2"] for r in d["predicted_lines"]}
        for name, d in docs.items()
    }
    assert lines["light"].keys() == lines["heavy"].keys() and len(lines["light"]) == 4 * 65
    for key, a in lines["light"].items():
        assert lines["heavy"][key] == pytest.approx(0.5 * a, rel=1e-9), key
    assert docs["heavy"]["overall"] == "fail"


def test_a_bad_bench_file_is_one_line_naming_the_key(
    imported: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from gearbench.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("[transfer]\nhousing_mas_kg = 20.0\n")
    assert main(["validate", str(imported), "--bench", str(bad), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key(s) housing_mas_kg" in err[0] and str(bad) in err[0]


# --- one pass ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_validate_reads_the_recording_once(
    main_job: JobResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import acquisition.replay as replay

    opens: list[str] = []
    decodes: list[int] = []
    real_open = replay.open_recording
    real_blocks = replay.ReplaySource.blocks
    real_raw = replay.iter_raw_blocks

    def counting_open(path: object, *a: object, **k: object) -> object:
        opens.append(str(path))
        return real_open(path, *a, **k)  # type: ignore[arg-type]

    def counting_blocks(self: replay.ReplaySource) -> object:
        decodes.append(1)
        return real_blocks(self)

    def counting_raw(*a: object, **k: object) -> object:
        decodes.append(2)
        return real_raw(*a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(replay, "open_recording", counting_open)
    monkeypatch.setattr(replay.ReplaySource, "blocks", counting_blocks)
    monkeypatch.setattr(replay, "iter_raw_blocks", counting_raw)
    res = validate_recording(main_job.recording, out_dir=tmp_path / "v", rerun=True)
    assert opens == [str(main_job.recording)]  # one open ...
    assert decodes.count(1) == 1  # ... one pass over the blocks
    assert decodes.count(2) <= 1  # the pass's own raw walk, nothing else
    # and the outputs of that one pass are complete
    assert res.overall == "pass" and res.files["rrd"].stat().st_size > 0
    report = json.loads(res.files["json"].read_text())
    assert report["overall"] == "pass"


def test_signal_noise_is_the_seeded_stream_per_channel_in_order() -> None:
    """The noise is ``standard_normal((channels, n))`` of the seeded generator times each
    channel's RMS (drawn row by row into one buffer): the same doubles, recomputed here."""
    h = np.zeros((3, 2), dtype=np.complex128)
    h[:, 1] = [1.0, 0.5j, -0.25]
    p = SensorPrediction.bare("lumped", 300.0, ("a", "b", "c"), h)
    sd = [0.1, 0.02, 0.3]
    xn = p.signal(FS, 5000, noise_rms_m_s2=sd, seed=7)
    ref = p.signal(FS, 5000) + np.random.default_rng(7).standard_normal((3, 5000)) * np.c_[sd]
    assert np.array_equal(xn, ref)
    # one RMS for every channel still broadcasts; a wrong count is refused
    one = p.signal(FS, 100, noise_rms_m_s2=[0.1], seed=7)
    assert np.array_equal(
        one, p.signal(FS, 100) + np.random.default_rng(7).standard_normal((3, 100)) * 0.1
    )
    with pytest.raises(ValueError):
        p.signal(FS, 100, noise_rms_m_s2=[0.1, 0.2])
    # in blocks (several lines blocks, steps not a multiple of them): the same doubles
    n = 3 * 8192 + 77
    whole = p.signal(FS, n, noise_rms_m_s2=sd, seed=7, first_sample=123)
    ref = np.random.default_rng(7).standard_normal((3, n)) * np.c_[sd]
    parts = list(p.signal_blocks(FS, n, step=10_000, noise_rms_m_s2=sd, seed=7, first_sample=123))
    assert [b.shape[1] for b in parts] == [16384, 8192 + 77]  # step rounded up to 2 x 8192
    assert np.array_equal(np.concatenate(parts, axis=1), whole)
    lines = p.signal(FS, n, first_sample=123)
    assert np.array_equal(whole, lines + ref)
    assert p.signal(FS, 0, noise_rms_m_s2=sd).shape == (3, 0)  # nothing to draw
