"""Integration: a sin(wt) -> -a/w cos(wt) -> -a/w^2 sin(wt), in the time and frequency domain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from processing.errors import ProcessingError
from processing.integration import TimeIntegrator, integrate_frequency, integrate_time

FS = 8192.0


def _amplitude_at(x: np.ndarray, f: float, fs: float) -> float:
    """Least-squares amplitude of the f component (independent of any spectrum code)."""
    t = np.arange(x.size) / fs
    basis = np.column_stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return float(np.hypot(*coef))


@pytest.mark.parametrize("f_hz", [10.0, 12.5, 80.0, 300.0])
def test_time_integration_of_a_sine_within_1_percent_above_twice_the_corner(f_hz: float) -> None:
    fc, a = 5.0, 3.0
    n = int(30 * FS)
    t = np.arange(n) / FS
    res = integrate_time(a * np.sin(2 * np.pi * f_hz * t), FS, highpass_hz=fc)
    settle = TimeIntegrator(1, FS, highpass_hz=fc).settle_samples()
    w = 2 * np.pi * f_hz
    v = _amplitude_at(res.velocity[settle:], f_hz, FS)
    d = _amplitude_at(res.displacement[settle:], f_hz, FS)
    # Acceptance: within 1 % for f >= 2 f_c. Expected loss at 2 f_c: 0.2 % per order-4 causal
    # high-pass (one for v, two for d) plus the trapezoid's (wT/2)/tan(wT/2) (< 0.05 % here).
    assert v == pytest.approx(a / w, rel=0.01)
    assert d == pytest.approx(a / w**2, rel=0.01)
    assert res.band_hz == (fc, FS / 2)
    assert "trapezoidal" in res.method


def test_trapezoid_gain_near_nyquist_is_the_documented_one() -> None:
    # The module documents the trapezoid's gain (wT/2)/tan(wT/2); at 736 Hz it is 2.7 % low.
    f, n = 736.0, int(20 * FS)
    t = np.arange(n) / FS
    res = integrate_time(np.sin(2 * np.pi * f * t), FS, highpass_hz=5.0)
    half = np.pi * f / FS
    expected = (1 / (2 * np.pi * f)) * half / math.tan(half)
    got = _amplitude_at(res.velocity[int(2 * FS) :], f, FS)
    # 1e-3: the high-pass loss at 147 f_c is ~1e-17; what remains is the lstsq fit of a tail
    # that still holds a decayed transient (< 1e-4 relative).
    assert got == pytest.approx(expected, rel=1e-3)
    assert 1 - expected * 2 * np.pi * f == pytest.approx(0.0266, abs=5e-4)


def test_block_wise_integration_equals_one_pass(rng: np.random.Generator) -> None:
    x = rng.standard_normal((2, 50_000))
    whole = integrate_time(x, FS, highpass_hz=5.0)
    integ = TimeIntegrator(2, FS, highpass_hz=5.0)
    cuts = np.sort(rng.choice(np.arange(1, x.shape[1]), size=17, replace=False))
    parts = [integ.process(p) for p in np.split(x, cuts, axis=1)]
    v = np.concatenate([p[0] for p in parts], axis=1)
    d = np.concatenate([p[1] for p in parts], axis=1)
    # Same recursion, same states: equal to rounding (1e-9 relative to the signal scale).
    np.testing.assert_allclose(v, whole.velocity, rtol=0, atol=1e-9 * np.abs(v).max())
    np.testing.assert_allclose(d, whole.displacement, rtol=0, atol=1e-9 * np.abs(d).max())


@pytest.mark.parametrize("order", [2, 4, 6])  # 2 and 4 sections: the general kernel; 3: its own
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_compiled_integration_is_bit_identical_to_two_sosfilt_cascades(
    rng: np.random.Generator, dtype: type, order: int
) -> None:
    """The numba kernels are the same arithmetic as scipy's sosfilt (the analysis' numbers are
    held to it): velocity, displacement and the carried states equal to the last bit."""
    import scipy.signal

    x = (20.0 * rng.standard_normal((3, 20_000)) + 3.0).astype(dtype)
    integ = TimeIntegrator(3, FS, highpass_hz=2.0, order=order)
    sos = integ._sos
    assert sos.shape[0] == 1 + order // 2
    zv = np.zeros((sos.shape[0], 3, 2))
    zd = np.zeros_like(zv)
    for part in np.split(x, [7, 12_345], axis=1):  # states carried across blocks
        v, d = integ.process(part)
        v_ref, zv = scipy.signal.sosfilt(sos, part.astype(np.float64), axis=-1, zi=zv)
        d_ref, zd = scipy.signal.sosfilt(sos, v_ref, axis=-1, zi=zd)
        assert v.dtype == np.float64 and d.dtype == np.float64
        assert np.array_equal(v, v_ref) and np.array_equal(d, d_ref)
    assert np.array_equal(integ._zi_v, zv) and np.array_equal(integ._zi_d, zd)


def test_integrator_refuses_a_block_with_other_channels() -> None:
    with pytest.raises(ProcessingError, match="3 channels"):
        TimeIntegrator(2, FS, highpass_hz=5.0).process(np.zeros((3, 10)))


def test_dc_offset_does_not_drift() -> None:
    n = int(20 * FS)
    t = np.arange(n) / FS
    res = integrate_time(0.5 + np.sin(2 * np.pi * 50 * t), FS, highpass_hz=5.0)
    tail = slice(int(10 * FS), None)
    # Without drift removal 0.5 m/s^2 would integrate to 5 m/s after 10 s; the residual mean
    # must be far below the 3.2 mm/s amplitude of the 50 Hz velocity.
    assert abs(res.velocity[tail].mean()) < 1e-5
    assert abs(res.displacement[tail].mean()) < 1e-7


def test_frequency_domain_integration_is_exact_for_periodic_records() -> None:
    n = int(4 * FS)
    t = np.arange(n) / FS
    a1, f1, f2 = 2.0, 100.0, 3.0  # 3 Hz lies outside the band and must vanish
    acc = a1 * np.sin(2 * np.pi * f1 * t) + np.sin(2 * np.pi * f2 * t)
    res = integrate_frequency(acc, FS, band_hz=(10.0, 1000.0))
    w = 2 * np.pi * f1
    # Whole periods in the record: omega arithmetic is exact to FFT rounding (1e-9 relative).
    np.testing.assert_allclose(res.velocity, -a1 / w * np.cos(w * t), atol=1e-9 * a1 / w)
    np.testing.assert_allclose(res.displacement, -a1 / w**2 * np.sin(w * t), atol=1e-9 * a1 / w**2)
    assert res.band_hz == (10.0, 1000.0)


def test_seed_check_10_g_at_500_hz_is_31_2_mm_s() -> None:
    # Simcenter's analytic check quoted in the notes: 10 g peak at 500 Hz -> 31.22 mm/s peak.
    n = int(2 * FS)
    t = np.arange(n) / FS
    res = integrate_frequency(10 * 9.80665 * np.sin(2 * np.pi * 500 * t), FS)
    assert np.abs(res.velocity).max() * 1e3 == pytest.approx(31.22, abs=0.01)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ProcessingError, match="highpass_hz"):
        integrate_time(np.ones(100), FS, highpass_hz=5000.0)
    with pytest.raises(ProcessingError, match="NaN"):
        integrate_time(np.array([0.0, np.nan, 1.0]), FS)
    with pytest.raises(ProcessingError, match="too short"):
        integrate_frequency(np.ones(100), FS, band_hz=(10.0, 1000.0))


@pytest.mark.parametrize("skip", [0, 5, 1024, 2500, 20_000])
def test_integration_power_sums_equal_the_stored_waveforms(
    rng: np.random.Generator, skip: int
) -> None:
    """Issue 18: the fused kernel's (sum, sum of squares, min, max) of velocity and
    displacement are the doubles block_moments gives on the stored waveforms (same chunks from
    ``skip``, same order), and the filter states advance as with ``process``."""
    from processing.moments_kernel import block_moments

    x = (20.0 * rng.standard_normal((3, 7_000)) + 3.0).astype(np.float32)
    fused = TimeIntegrator(3, FS, highpass_hz=2.0)
    stored = TimeIntegrator(3, FS, highpass_hz=2.0)
    for part in np.split(x, [3_000], axis=1):  # states carried across blocks
        k = min(skip, part.shape[1])
        sums = fused.process_sums(part, k)
        assert sums is not None
        v, d = stored.process(part)
        for q, w in ((0, v[:, k:]), (1, d[:, k:])):
            if w.shape[1] == 0:
                continue
            ref = np.empty((4, 3))
            block_moments(w, False, ref)
            n = w.shape[1]
            assert np.array_equal(sums[q, 0] / n, ref[0])  # the mean
            assert np.array_equal(np.maximum(sums[q, 1] - n * ref[0] * ref[0], 0.0), ref[1])
            assert np.array_equal(sums[q, 2], w.min(axis=1))
            assert np.array_equal(sums[q, 3], w.max(axis=1))
    assert np.array_equal(fused._zi_v, stored._zi_v) and np.array_equal(fused._zi_d, stored._zi_d)
    # other cascades (order 2: two sections) have no fused kernel: the caller stores them
    assert TimeIntegrator(3, FS, highpass_hz=2.0, order=2).process_sums(x, 0) is None


@pytest.mark.parametrize("nch", [1, 4, 5, 8])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_four_lane_kernel_gives_the_channel_by_channel_doubles(
    rng: np.random.Generator, nch: int, dtype: type
) -> None:
    """Issue 18: the SLP-vectorized kernel (four channels side by side, padded groups) gives
    the sums and states of the channel-by-channel kernel bit for bit, block after block."""
    from processing.integration_kernel import integrate_pair3_sums, sums4_kernel

    assert sums4_kernel() is not None  # this numba has the switch: the fast path is tested
    x = (5.0 * rng.standard_normal((nch, 9_000)) + 1.0).astype(dtype)
    ti = TimeIntegrator(nch, FS, highpass_hz=3.0)
    zv, zd = ti._zi_v.copy(), ti._zi_d.copy()
    # a skip inside the block, none, one past the block (nothing summed), chunk edges
    for part, skip in ((x[:, :2_500], 700), (x[:, 2_500:8_000], 0), (x[:, 8_000:], 5_000)):
        got = ti.process_sums(part, skip)
        ref = np.empty((2, 4, nch))
        integrate_pair3_sums(ti._sos, np.ascontiguousarray(part), zv, zd, skip, ref)
        assert got is not None and np.array_equal(got, ref)
        assert np.array_equal(ti._zi_v, zv) and np.array_equal(ti._zi_d, zd)
    assert np.isinf(got[:, 2]).all() and (got[:, 0] == 0).all()  # the skipped last block
