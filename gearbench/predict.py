"""Model results -> what the sensors would see -> the predicted feature table.

Like is compared with like: a model's gear-centre motion goes through the *same* housing
transfer the synthetic source uses (:mod:`acquisition.transfer`), then through the *same*
processing chain as the measurement (:func:`processing.analysis.analyze`, same settings), so
the predicted feature table has exactly the measured table's rows, windows and bands.

Pieces:

- :func:`lumped_prediction`: harmonic-balance steady state of the lumped model
  (``models.lumped.steady_state``) -> DOF harmonics -> ``transfer.sensor_harmonics``;
- :func:`contact_prediction`: a contact-model :class:`~models.response.Response` -> its last
  whole mesh periods -> ``transfer.sensor_acceleration`` -> mesh harmonics by FFT;
- bench lines that are not gear-model outputs (shaft-rate sidebands from run-out, unbalance
  lines) are taken from the synthetic source's deterministic line prediction
  (``acquisition.synthetic.predict_sensor_lines``) for the recording's conditions and scaled
  to each model's own harmonics (:func:`bench_lines`), so both models carry the same bench;
- :meth:`SensorPrediction.signal` synthesises the noise-free sensor signal and
  :func:`predicted_features` runs the measurement's analysis on it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from acquisition.contracts import ChannelInfo
from acquisition.transfer import (
    SupportCoefficients,
    TransferParams,
    sensor_acceleration,
    sensor_harmonics,
)
from models.response import Response

ComplexArray = NDArray[np.complex128]
FloatArray = NDArray[np.float64]

_HARMONIC_LABEL = re.compile(r"^h(\d+)$")
_SIDEBAND_LABEL = re.compile(r"^h(\d+)([+-])(\d+)([pg])$")


@dataclass(frozen=True, slots=True)
class BenchLine:
    """How one spectral line at a sensor follows from the model's mesh harmonics.

    For ``harmonic`` k >= 1 the line's amplitude is ``factor * |H_k|`` with H_k the model's
    sensor harmonic k and its phase that of H_k: ``factor`` carries what the bench does to the
    line (run-out modulation, speed-fluctuation smearing, the card's response), derived from
    the synthetic source's own line prediction. ``harmonic = 0`` is a fixed line (a shaft-rate
    unbalance) of complex amplitude ``fixed`` (m/s^2), the same for every model.
    """

    label: str
    frequency_hz: float
    harmonic: int
    factor: float = 0.0
    fixed: complex = 0j


@dataclass(frozen=True, eq=False)
class SensorPrediction:
    """What one model predicts at the sensors.

    Attributes
    ----------
    model : str
        ``lumped`` or ``contact``.
    mesh_frequency_hz : float
        f_m (Hz).
    channels : tuple of str
        Channel names, in the row order of ``harmonics``.
    harmonics : ndarray of complex (n_channels, N + 1)
        Model sensor acceleration a_c(t) = Re(sum_n H[c, n] exp(i n 2 pi f_m t)) before the
        bench effects, peak m/s^2.
    bench : tuple of tuples of BenchLine
        Per channel, the lines the sensor sees (see :class:`BenchLine`); empty means the bare
        harmonics.
    info : dict
        Provenance (parameters, solver, window).
    """

    model: str
    mesh_frequency_hz: float
    channels: tuple[str, ...]
    harmonics: ComplexArray
    bench: tuple[tuple[BenchLine, ...], ...] = ()
    info: dict[str, Any] = field(default_factory=dict)

    def complex_lines(self, i: int) -> list[tuple[str, float, complex]]:
        """(label, frequency_hz, complex peak amplitude m/s^2) of every line of channel i."""
        if not self.bench:
            return [
                (f"h{n}", n * self.mesh_frequency_hz, complex(self.harmonics[i, n]))
                for n in range(1, self.harmonics.shape[1])
            ]
        out = []
        for b in self.bench[i]:
            if b.harmonic == 0:
                out.append((b.label, b.frequency_hz, complex(b.fixed)))
            elif b.harmonic < self.harmonics.shape[1]:
                out.append(
                    (b.label, b.frequency_hz, b.factor * complex(self.harmonics[i, b.harmonic]))
                )
        return out

    def lines(self) -> dict[str, list[tuple[str, float, float]]]:
        """Per channel: (label, frequency_hz, peak amplitude m/s^2) of every predicted line."""
        return {
            ch: [(lab, f, abs(a)) for lab, f, a in self.complex_lines(i)]
            for i, ch in enumerate(self.channels)
        }

    def signal(
        self,
        fs_hz: float,
        n_samples: int,
        *,
        phase_shift_rad: float = 0.0,
        noise_rms_m_s2: Sequence[float] | None = None,
        seed: int = 20261214,
        first_sample: int = 0,
    ) -> FloatArray:
        """The noise-free sensor signal (n_channels, n_samples) (m/s^2) sampled at ``fs_hz``.

        Lines at or above the Nyquist frequency are left out (the card's anti-alias filter
        removes them). ``phase_shift_rad`` shifts the mesh phase (a line of harmonic k by k
        times it), to line a prediction up with a measurement for display. Sidebands carry the
        phase of their carrier (their true phase is not predicted; it moves peak values
        slightly, not amplitudes or RMS).

        ``noise_rms_m_s2`` (one value per channel) adds white Gaussian noise of that RMS (seeded
        with ``seed``): the measured noise floor of the sensor chain (:func:`noise_floor_rms`),
        so that peak-to-peak values, which double integration makes noise-dominated, are
        predicted like for like. ``first_sample`` starts the signal at that sample index
        (t = first_sample / fs).
        """
        two_pi_t = (2.0 * np.pi / fs_hz) * np.arange(first_sample, first_sample + n_samples)
        nyq = 0.5 * fs_hz
        out = np.zeros((len(self.channels), n_samples))
        for i in range(len(self.channels)):
            for lab, f, a in self.complex_lines(i):
                if not 0 < f < nyq or a == 0:
                    continue
                phase = float(np.angle(a)) + _harmonic_of(lab) * phase_shift_rad
                out[i] += abs(a) * np.cos(f * two_pi_t + phase)
        if noise_rms_m_s2 is not None:
            rng = np.random.default_rng(seed)
            sd = np.asarray(noise_rms_m_s2, dtype=float).reshape(-1, 1)
            out += rng.standard_normal(out.shape) * sd
        return out


def _harmonic_of(label: str) -> int:
    m = _HARMONIC_LABEL.match(label) or _SIDEBAND_LABEL.match(label)
    return int(m.group(1)) if m else 0


def lumped_prediction(
    steady: Any,
    channels: Sequence[ChannelInfo],
    support: SupportCoefficients,
    transfer: TransferParams,
    *,
    bench: Sequence[Sequence[BenchLine]] = (),
    info: Mapping[str, Any] | None = None,
) -> SensorPrediction:
    """Sensor prediction from a lumped-model steady state (``models.lumped.SteadyState``).

    The DOF displacement harmonics ``steady.harmonics`` (6, N + 1) go through
    ``acquisition.transfer.sensor_harmonics`` with the lumped model's own support stiffness
    and damping ``support`` (the force the bearing passes to the housing).
    """
    chans = tuple(channels)
    h = sensor_harmonics(
        np.asarray(steady.harmonics), float(steady.mesh_frequency_hz), chans, support, transfer
    )
    return SensorPrediction(
        model="lumped",
        mesh_frequency_hz=float(steady.mesh_frequency_hz),
        channels=tuple(c.name for c in chans),
        harmonics=h,
        bench=tuple(tuple(b) for b in bench),
        info=dict(info or {}),
    )


def contact_prediction(
    response: Response,
    channels: Sequence[ChannelInfo],
    support: SupportCoefficients,
    transfer: TransferParams,
    *,
    n_periods: int = 40,
    n_harmonics: int = 8,
    bench: Sequence[Sequence[BenchLine]] = (),
    info: Mapping[str, Any] | None = None,
) -> SensorPrediction:
    """Sensor prediction from a time response (the contact model, or a lumped ``simulate``).

    Takes the last ``n_periods`` whole mesh periods, forms the housing acceleration with
    ``acquisition.transfer.sensor_acceleration`` and reads mesh harmonic n from the FFT bin
    n * n_periods (exact for a periodic steady state; a non-periodic remainder leaks).
    """
    chans = tuple(channels)
    f_m = float(response.mesh_frequency_hz)
    dt = response.dt_s
    per_period = 1.0 / (f_m * dt)
    n_keep = round(n_periods * per_period)
    if n_keep > response.n_samples or n_keep < 8:
        raise ValueError(
            f"response of {response.n_samples} samples is shorter than n_periods={n_periods} "
            f"mesh periods ({n_keep} samples at dt={dt:g} s)"
        )
    win = response.window(float(response.t_s[-n_keep]), None)
    acc = sensor_acceleration(win, chans, support, transfer)
    n = acc.shape[1]
    spec = np.fft.rfft(acc, axis=-1) * (2.0 / n)
    freqs = np.fft.rfftfreq(n, dt)
    h = np.zeros((len(chans), n_harmonics + 1), dtype=np.complex128)
    for k in range(1, n_harmonics + 1):
        j = int(np.argmin(np.abs(freqs - k * f_m)))
        if j < spec.shape[1] and abs(freqs[j] - k * f_m) < 0.5 * f_m:
            # the window starts at t0: refer the phase to t = 0 like the steady state does
            h[:, k] = spec[:, j] * np.exp(-1j * 2 * np.pi * freqs[j] * float(win.t_s[0]))
    return SensorPrediction(
        model=response.model,
        mesh_frequency_hz=f_m,
        channels=tuple(c.name for c in chans),
        harmonics=h,
        bench=tuple(tuple(b) for b in bench),
        info={"n_periods": n_periods, "window_samples": n, **dict(info or {})},
    )


def bench_lines(
    synthetic_lines: Mapping[str, Sequence[tuple[str, float, float]]],
    reference_harmonics: ComplexArray,
    channels: Sequence[str],
    fixed_lines: Sequence[Sequence[tuple[str, float, complex]]] = (),
) -> tuple[tuple[BenchLine, ...], ...]:
    """Bench lines per channel from the synthetic source's line prediction.

    Parameters
    ----------
    synthetic_lines : dict
        ``acquisition.synthetic.predict_sensor_lines(config)``: per channel (label,
        frequency_hz, amplitude) of the mesh harmonics ``h<k>`` and their sidebands
        ``h<k>(+|-)<n>(p|g)``, as the recording contains them.
    reference_harmonics : ndarray of complex (n_channels, N + 1)
        The sensor harmonics of the lumped model the source generated them from
        (``transfer.sensor_harmonics``); ``factor = amplitude / |reference_k|``.
    channels : sequence of str
        Channel names in the row order of ``reference_harmonics``.
    fixed_lines : per channel sequence of (label, frequency_hz, complex amplitude), optional
        Lines independent of the gear model (shaft-rate unbalance).
    """
    out: list[tuple[BenchLine, ...]] = []
    for i, ch in enumerate(channels):
        lines: list[BenchLine] = []
        for lab, f, amp in synthetic_lines.get(ch, ()):
            k = _harmonic_of(lab)
            if k == 0 or k >= reference_harmonics.shape[1]:
                continue
            ref = abs(reference_harmonics[i, k])
            lines.append(BenchLine(lab, float(f), k, float(amp / ref) if ref > 0 else 0.0))
        if fixed_lines:
            lines += [BenchLine(lab, float(f), 0, fixed=complex(a)) for lab, f, a in fixed_lines[i]]
        out.append(tuple(lines))
    return tuple(out)


def mesh_phase_alignment(
    measured: FloatArray, fs_hz: float, prediction: SensorPrediction, channel: int = 0
) -> float:
    """Mesh-phase shift (rad) that lines ``prediction`` up with ``measured`` at harmonic 1.

    ``measured`` is one channel's samples starting at t = 0 of the displayed window. Used for
    display only (time traces); scoring never uses phases.
    """
    t = np.arange(measured.shape[-1]) / fs_hz
    f_m = prediction.mesh_frequency_hz
    z = 2.0 * np.mean(measured * np.exp(-1j * 2 * np.pi * f_m * t))
    h1 = prediction.harmonics[channel, 1] if prediction.harmonics.shape[1] > 1 else 0
    if abs(z) == 0 or abs(h1) == 0:
        return 0.0
    return float(np.angle(z) - np.angle(h1))


def noise_floor_rms(
    amplitude: FloatArray,
    freqs_hz: FloatArray,
    *,
    fs_hz: float,
    nperseg: int,
    window: str,
    averages: int,
    band: tuple[float, float] = (0.05, 0.4),
) -> float:
    """White-noise RMS (m/s^2) of a channel from its averaged peak-amplitude spectrum.

    A peak-scaled spectrum (A = 2 |X| / sum w) of white noise of variance s^2 has
    E[A^2] = 4 s^2 ENBW / N per bin (ENBW in bins, N = ``nperseg``). The median of A^2 over
    ``band`` (fractions of fs: above the 1/f region, below the anti-alias roll-off) is robust
    to the few bins the lines occupy; power averaging over K segments makes A^2 a chi-square
    with 2K degrees of freedom over 2K, whose median/mean ratio is divided out.
    """
    from scipy.stats import chi2

    from processing.spectra import enbw_bins

    f = np.asarray(freqs_hz)
    a = np.asarray(amplitude)
    m = (f >= band[0] * fs_hz) & (f <= band[1] * fs_hz)
    if not m.any():
        return 0.0
    dof = 2 * max(int(averages), 1)
    med_ratio = float(chi2.median(dof) / dof)
    mean_a2 = float(np.median(a[m] ** 2)) / med_ratio
    enbw = enbw_bins(window, nperseg)  # type: ignore[arg-type]
    return math.sqrt(mean_a2 * nperseg / (4.0 * enbw))


def predicted_features(
    prediction: SensorPrediction,
    analyze_signal: Callable[[FloatArray], pd.DataFrame],
    *,
    fs_hz: float,
    n_samples: int,
    noise_rms_m_s2: Sequence[float] | None = None,
) -> pd.DataFrame:
    """Run the measurement's analysis on the prediction's sensor signal.

    ``analyze_signal(samples)`` must return the feature table of the (n_channels, n) signal,
    computed with the measurement's settings; the ``source`` column is set to the model name
    and ``method`` says it is a model prediction. ``noise_rms_m_s2`` adds the measured noise
    floor (see :meth:`SensorPrediction.signal`).
    """
    sig = prediction.signal(fs_hz, n_samples, noise_rms_m_s2=noise_rms_m_s2)
    feats = analyze_signal(sig).copy()
    feats["source"] = prediction.model
    feats["method"] = [f"{prediction.model} model via transfer; {m}" for m in feats["method"]]
    return feats.reset_index(drop=True)


def model_summary(response: Response | None = None, steady: Any = None) -> dict[str, float]:
    """Seed-style model quantities: mean forces (N), fluctuation (%), DOF p-p (um, rad).

    From a time response when given (its last 20 mesh periods), else from a steady state
    (``steady.to_response()``). For a contact response the mean forces are the exact time
    means of :func:`models.contact.mean_forces` over that window (the sampled means alias the
    impulsive pair forces); the fluctuation is from the samples.
    """
    resp = response
    if resp is None and steady is not None:
        resp = steady.to_response(n_periods=4, points_per_period=256)
    if resp is None:
        return {}
    if response is not None and resp.n_samples > 1:
        n_per = int(min(20, math.floor((resp.t_s[-1] - resp.t_s[0]) * resp.mesh_frequency_hz)))
        if n_per >= 1:
            resp = resp.last_periods(n_per)
    out: dict[str, float] = {}
    forces = resp.mesh_force_summary()
    if response is not None and response.model == "contact" and resp.n_samples > 1:
        # Contact pair forces are impulsive (pair entry/exit): means of output samples at a
        # fixed number per mesh period alias (+2 % at 32 per period); use the exact time means
        # the integrator carries, over the same window.
        from models.contact import mean_forces

        forces = {**forces, **mean_forces(response, float(resp.t_s[0]))}
    out["F_t mean (N)"] = forces["tangential_mean"]
    out["F_r mean (N)"] = forces["radial_mean"]
    out["F_total mean (N)"] = forces["total_mean"]
    out["F_p mean (N)"] = forces["normal_mean"]
    out["F_p fluctuation (+-%)"] = forces["fluctuation_pct"]
    for k, v in resp.peak_to_peak().items():
        dof, unit = k.rsplit("_", 1)
        out[f"{dof} p-p ({unit})"] = v
    out["contact loss"] = float(resp.contact_loss)
    return out


def force_features(response_or_summary: Mapping[str, float], model: str) -> pd.DataFrame:
    """Run-level force features (channel ``*``) from :func:`model_summary` values."""
    from processing.features import Feature, feature_table

    rows = []
    if "F_p mean (N)" in response_or_summary:
        rows.append(
            Feature(
                "*",
                "mesh_force_mean",
                response_or_summary["F_p mean (N)"],
                "N",
                method=f"{model} model",
                source=model,
            )
        )
    if "F_p fluctuation (+-%)" in response_or_summary:
        rows.append(
            Feature(
                "*",
                "mesh_force_fluctuation",
                response_or_summary["F_p fluctuation (+-%)"],
                "%",
                method=f"{model} model",
                source=model,
            )
        )
    return feature_table(rows)


def synthetic_bench(
    config: Any,
) -> tuple[Any, ComplexArray, tuple[tuple[BenchLine, ...], ...]]:
    """The bench a synthetic configuration describes, for predicting any model on it.

    Returns the lumped steady state the source would use, its sensor harmonics (the reference
    of the line factors) and the bench lines per channel: the mesh harmonics below the Nyquist
    frequency with 3 sidebands per shaft and side, from ``predict_sensor_lines`` (which
    includes the card's response), plus the shaft-rate unbalance lines m e Omega^2 / m_h of the
    healthy run-out (``docs/synthetic.md``: x sees cos, y sees sin of the shaft angle).
    """
    from acquisition.synthetic import predict_sensor_lines
    from acquisition.transfer import force_to_acceleration, support_coefficients
    from models.lumped import steady_state

    pair, op = config.gear_pair, config.operating_point
    params = config.lumped_params
    ss = steady_state(pair, op, params, n_harmonics=config.model_harmonics)
    chans = tuple(config.channels)
    ref = sensor_harmonics(
        ss.harmonics,
        ss.mesh_frequency_hz,
        chans,
        support_coefficients(pair, params),
        config.transfer,
    )
    n_h = max(1, min(ref.shape[1] - 1, int(0.5 * config.fs_hz / ss.mesh_frequency_hz)))
    lines = predict_sensor_lines(config, n_harmonics=n_h, n_sidebands=3)
    f_p, f_g = pair.shaft_rates_hz(op.speed_rpm)
    fixed: list[list[tuple[str, float, complex]]] = []
    for ch in chans:
        text = f"{ch.name} {ch.location}".lower()
        pinion = "pinion" in text
        mass = pair.pinion_mass_kg if pinion else pair.gear_mass_kg
        e = config.runout_pinion_m if pinion else config.runout_gear_m
        f_s = f_p if pinion else f_g
        a = complex(
            force_to_acceleration(f_s, mass * e * (2.0 * math.pi * f_s) ** 2, config.transfer)
        )
        a = a if ch.direction == "x" else -1j * a
        fixed.append([("1p" if pinion else "1g", f_s, a)])
    names = [c.name for c in chans]
    return ss, ref, bench_lines(lines, ref, names, fixed)
