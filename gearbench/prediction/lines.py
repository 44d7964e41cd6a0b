"""Typed model predictions at the sensors: lines with their identity, and the signal they make.

A :class:`SensorPrediction` is what one gear model predicts for one recording, through the
recording's bench model: per channel the mesh lines (:class:`PredictedLine`, identity
:class:`~gearbench_core.lines.LineId`, frequency, peak amplitude, phase) and the shaft-rate
unbalance lines (:class:`PredictedShaftLine`). Every consumer (scoring, report, Rerun views,
calibration) reads these objects; none re-derives or re-labels them.
"""

from __future__ import annotations

import cmath
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gearbench_core.lines import LineId

#: Samples per block in which the predicted lines are summed (one table of exponentials).
SIGNAL_BLOCK = 8192

ComplexArray = NDArray[np.complex128]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PredictedLine:
    """One predicted mesh line at one sensor.

    Parameters
    ----------
    line : LineId
        Which line: ``LineId(1)`` is h1, ``LineId(1, "pinion", -1)`` is h1-1p.
    f_hz : float
        Frequency (Hz).
    amplitude_m_s2 : float
        Peak amplitude in the recorded samples (m/s^2).
    phase_rad : float
        Phase at t = 0 of the stream (rad): a(t) = A cos(2 pi f t + phase).
    """

    line: LineId
    f_hz: float
    amplitude_m_s2: float
    phase_rad: float

    @property
    def label(self) -> str:
        """The line's label (``h1``, ``h1-1p``), derived from its identity."""
        return self.line.label

    @property
    def complex_m_s2(self) -> complex:
        """Complex peak amplitude A exp(i phase) (m/s^2)."""
        return cmath.rect(self.amplitude_m_s2, self.phase_rad)

    @classmethod
    def of(cls, line: LineId, f_hz: float, amplitude: complex) -> PredictedLine:
        """From a complex peak amplitude (m/s^2)."""
        return cls(line, float(f_hz), float(abs(amplitude)), float(cmath.phase(amplitude)))


@dataclass(frozen=True, slots=True)
class PredictedShaftLine:
    """A once-per-revolution unbalance line of ``shaft`` at one sensor (peak m/s^2, phase)."""

    shaft: str
    f_hz: float
    amplitude_m_s2: float
    phase_rad: float

    @property
    def label(self) -> str:
        """``1p`` or ``1g``."""
        return f"1{self.shaft[0]}"

    @property
    def complex_m_s2(self) -> complex:
        """Complex peak amplitude (m/s^2)."""
        return cmath.rect(self.amplitude_m_s2, self.phase_rad)


@dataclass(frozen=True, eq=False)
class SensorPrediction:
    """What one model predicts at a recording's sensors.

    Parameters
    ----------
    model : str
        ``lumped`` or ``contact``.
    mesh_frequency_hz : float
        f_m (Hz).
    channels : tuple of str
        Channel names, in the order of ``lines`` and of the rows of ``harmonics``.
    harmonics : ndarray of complex, shape (n_channels, N + 1)
        The model's sensor harmonics before the bench's modulation and card (m/s^2 peak):
        a_c(t) = Re(sum_n H[c, n] exp(i n 2 pi f_m t)).
    lines : tuple of tuples of PredictedLine
        Per channel, the mesh lines the recorded samples contain.
    shaft_lines : tuple of tuples of PredictedShaftLine
        Per channel, the unbalance lines (empty: none).
    info : dict
        Provenance (solver, window, bench).
    """

    model: str
    mesh_frequency_hz: float
    channels: tuple[str, ...]
    harmonics: ComplexArray
    lines: tuple[tuple[PredictedLine, ...], ...]
    shaft_lines: tuple[tuple[PredictedShaftLine, ...], ...] = ()
    info: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def bare(
        cls, model: str, mesh_frequency_hz: float, channels: Sequence[str], harmonics: ComplexArray
    ) -> SensorPrediction:
        """A prediction of the bare harmonics (no bench): line h<n> is ``harmonics[:, n]``."""
        h = np.asarray(harmonics, dtype=np.complex128)
        lines = tuple(
            tuple(
                PredictedLine.of(LineId(n), n * mesh_frequency_hz, complex(h[i, n]))
                for n in range(1, h.shape[1])
            )
            for i in range(h.shape[0])
        )
        return cls(model, float(mesh_frequency_hz), tuple(channels), h, lines)

    def channel_lines(self, channel: str) -> tuple[PredictedLine, ...]:
        """The mesh lines of ``channel`` (empty for a channel the prediction does not cover)."""
        if channel not in self.channels:
            return ()
        return self.lines[self.channels.index(channel)]

    def amplitudes(self) -> dict[str, dict[LineId, float]]:
        """Per channel: line identity -> peak amplitude (m/s^2)."""
        return {
            ch: {pl.line: pl.amplitude_m_s2 for pl in ls}
            for ch, ls in zip(self.channels, self.lines, strict=True)
        }

    def line(self, channel: str, line: LineId) -> PredictedLine | None:
        """The predicted line ``line`` of ``channel``, or None."""
        return next((pl for pl in self.channel_lines(channel) if pl.line == line), None)

    def view_lines(
        self, below_hz: float = np.inf
    ) -> dict[str, tuple[FloatArray, FloatArray, list[str]]]:
        """``{channel: (freqs_hz, peak amplitudes m/s^2, labels)}`` of the lines below ``below_hz``.

        Mesh lines first then unbalance lines: what the views draw.
        """
        out: dict[str, tuple[FloatArray, FloatArray, list[str]]] = {}
        for i, ch in enumerate(self.channels):
            rows = [(pl.f_hz, pl.amplitude_m_s2, pl.label) for pl in self.lines[i]]
            if self.shaft_lines:
                rows += [(s.f_hz, s.amplitude_m_s2, s.label) for s in self.shaft_lines[i]]
            rows = [r for r in rows if r[0] < below_hz]
            out[ch] = (
                np.array([r[0] for r in rows], dtype=np.float64),
                np.array([r[1] for r in rows], dtype=np.float64),
                [r[2] for r in rows],
            )
        return out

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
        """The predicted sensor signal (n_channels, n_samples) (m/s^2) sampled at ``fs_hz``.

        Every line below the Nyquist frequency is a cosine of its amplitude and phase (summed
        as Re(sum A exp(i w n)) by blocks: the cost is one complex product per sample and line).
        ``phase_shift_rad`` shifts the mesh phase (a line of harmonic k by k times it), to line
        a prediction up with a measurement for display. ``noise_rms_m_s2`` (one value per
        channel) adds white Gaussian noise of that RMS, seeded with ``seed``: the measured noise
        floor, so that noise-dominated peak-to-peak values are predicted like for like.
        ``first_sample`` starts the signal at that sample index (t = first_sample / fs).
        """
        out = np.empty((len(self.channels), n_samples))
        i = 0
        for block in self.signal_blocks(
            fs_hz,
            n_samples,
            phase_shift_rad=phase_shift_rad,
            noise_rms_m_s2=noise_rms_m_s2,
            seed=seed,
            first_sample=first_sample,
        ):
            out[:, i : i + block.shape[1]] = block
            i += block.shape[1]
        return out

    def signal_blocks(
        self,
        fs_hz: float,
        n_samples: int,
        *,
        step: int = SIGNAL_BLOCK,
        phase_shift_rad: float = 0.0,
        noise_rms_m_s2: Sequence[float] | None = None,
        seed: int = 20261214,
        first_sample: int = 0,
    ) -> Iterator[FloatArray]:
        """:meth:`signal` as consecutive blocks of ``step`` samples (the last one shorter).

        The same doubles as :meth:`signal` (which is made of them), in memory of one block: the
        lines are summed per block of :data:`SIGNAL_BLOCK` samples from its start (``step``
        is rounded up to a multiple of it), and channel ``c``'s noise is the seeded stream's
        values ``c * n_samples`` onwards, as ``standard_normal((channels, n_samples))`` lays
        them out: one generator per channel, started from the state a single walk over the
        stream had at that row's start.
        """
        if n_samples <= 0:
            return
        nyq = 0.5 * fs_hz
        nch = len(self.channels)
        # every line below Nyquist: its frequency, and per channel its complex amplitude
        freqs: list[float] = []
        index: dict[float, int] = {}
        terms: list[tuple[int, int, complex]] = []  # (channel, frequency index, amplitude)
        for i in range(nch):
            rows = [
                (pl.f_hz, pl.amplitude_m_s2, pl.phase_rad + pl.line.harmonic * phase_shift_rad)
                for pl in self.lines[i]
            ]
            if self.shaft_lines:
                rows += [(s.f_hz, s.amplitude_m_s2, s.phase_rad) for s in self.shaft_lines[i]]
            for f, a, ph in rows:
                if 0 < f < nyq and a != 0:
                    j = index.setdefault(f, len(freqs))
                    if j == len(freqs):
                        freqs.append(f)
                    terms.append((i, j, cmath.rect(a, ph)))
        block = min(n_samples, SIGNAL_BLOCK)
        step = max(1, -(-int(step) // SIGNAL_BLOCK)) * SIGNAL_BLOCK
        amp = np.zeros((nch, len(freqs)), dtype=np.complex128)
        for i, j, z in terms:
            amp[i, j] += z
        w = 2.0 * np.pi * np.asarray(freqs) / fs_hz  # rad per sample
        # exp(i w n) = exp(i w n0) exp(i w k) per block of samples: one complex product per
        # sample and line (both factors exact to rounding), then one matrix product
        table = np.exp(1j * np.outer(w, np.arange(block))) if terms else None
        noise: list[tuple[np.random.Generator, float]] = []
        if noise_rms_m_s2 is not None:
            sd = np.broadcast_to(np.asarray(noise_rms_m_s2, dtype=float).reshape(-1), (nch,))
            scratch = np.empty(min(n_samples, SIGNAL_BLOCK))
            walk = np.random.default_rng(seed)  # one pass over the stream: each row's start
            for c in range(nch):
                rng = np.random.Generator(type(walk.bit_generator)())
                rng.bit_generator.state = walk.bit_generator.state
                noise.append((rng, float(sd[c])))
                if c < nch - 1:  # walk past this row to the next one's start
                    for s0 in range(0, n_samples, scratch.size):
                        walk.standard_normal(out=scratch[: min(scratch.size, n_samples - s0)])
        for s0 in range(0, n_samples, step):
            n_out = min(step, n_samples - s0)
            out = np.zeros((nch, n_out))
            if table is not None:
                for b0 in range(0, n_out, block):
                    n = min(block, n_out - b0)
                    anchor = np.exp(1j * w * (first_sample + s0 + b0))
                    out[:, b0 : b0 + n] = (amp @ (anchor[:, None] * table[:, :n])).real
            if noise:
                row = np.empty(n_out)
                for c, (rng, sd_c) in enumerate(noise):
                    rng.standard_normal(out=row)
                    row *= sd_c
                    out[c] += row
            yield out


def lines_table(
    predictions: Sequence[SensorPrediction], below_hz: float = np.inf
) -> list[dict[str, Any]]:
    """Rows ``{model, channel, line, f_hz, amplitude_m_s2, phase_rad}`` of every mesh line.

    One table to compare the predictions the outputs show.
    """
    return [
        {
            "model": p.model,
            "channel": ch,
            "line": pl.label,
            "f_hz": pl.f_hz,
            "amplitude_m_s2": pl.amplitude_m_s2,
            "phase_rad": pl.phase_rad,
        }
        for p in predictions
        for ch, ls in zip(p.channels, p.lines, strict=True)
        for pl in ls
        if pl.f_hz < below_hz
    ]


def amplitudes_by_label(
    lines: Mapping[str, Sequence[PredictedLine]],
) -> dict[str, dict[str, float]]:
    """``{channel: {label: amplitude}}`` of per-channel line lists."""
    return {ch: {pl.label: pl.amplitude_m_s2 for pl in ls} for ch, ls in lines.items()}
