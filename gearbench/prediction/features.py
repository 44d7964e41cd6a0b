"""Predicted feature tables: a prediction's signal through the measurement's own analysis.

Like is compared with like: the predicted sensor signal (every line of the
:class:`~gearbench.prediction.lines.SensorPrediction` plus white noise of the *measured* noise
floor) goes through the same analysis as the measurement, with the same settings, so the
predicted table has the measured table's rows, windows and bands. The signal is periodic and
stationary, so its length is capped (:data:`MAX_PREDICTED_S`): the cost does not grow with the
recording's length.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from gearbench.prediction.lines import SensorPrediction
from gearbench.prediction.models import ModelRun, force_features
from gearbench_core.lines import LineId

if TYPE_CHECKING:
    from acquisition.contracts import RunMetadata
    from gearbench_core.stream import StreamDescription
    from processing.analysis import AnalysisResult

FloatArray = NDArray[np.float64]

#: Longest predicted signal analysed (s): the prediction is a periodic steady state, so a
#: longer one only costs time (every line is resolved and averaged well within it).
MAX_PREDICTED_S = 60.0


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
    h1 = prediction.line(prediction.channels[channel], LineId(1)) if prediction.channels else None
    if h1 is None or abs(z) == 0 or h1.amplitude_m_s2 == 0:
        return 0.0
    return float(np.angle(z) - h1.phase_rad)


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


def measured_noise_floor(analysis: AnalysisResult) -> list[float]:
    """Per channel: the white-noise RMS (m/s^2) of the measurement's averaged spectrum."""
    s = analysis.settings
    nperseg = round(s.segment_s * analysis.fs_hz)
    return [
        noise_floor_rms(
            ca.spectrum_amplitude,
            ca.spectrum_freqs_hz,
            fs_hz=analysis.fs_hz,
            nperseg=nperseg,
            window=s.window,
            averages=analysis.averages,
        )
        for ca in analysis.channels
    ]


def predicted_features(
    prediction: SensorPrediction,
    analysis: AnalysisResult,
    stream: StreamDescription,
    metadata: RunMetadata,
    *,
    n_samples: int,
    noise_rms_m_s2: Sequence[float] | None = None,
) -> pd.DataFrame:
    """The feature table of the prediction's signal, analysed like the measurement.

    The signal has the recording's rate and ``min(n_samples, MAX_PREDICTED_S fs)`` samples;
    the ``source`` column is the model name and ``method`` says it is a model prediction.
    """
    from gearbench.stream_pass import analyze_blocks
    from processing.analysis.stream import Analyzer

    n = min(int(n_samples), round(MAX_PREDICTED_S * stream.fs_hz))
    # made and analysed a chunk at a time (the analysis' own step): the memory of one chunk
    blocks = prediction.signal_blocks(
        stream.fs_hz, n, step=Analyzer.CHUNK, noise_rms_m_s2=noise_rms_m_s2
    )
    res = analyze_blocks(
        blocks,
        stream,
        metadata,
        nominal_rpm=metadata.operating_point.speed_rpm,
        settings=analysis.settings,
    )
    feats = pd.DataFrame(res.features).copy()
    feats["source"] = prediction.model
    feats["method"] = [f"{prediction.model} model via bench model; {m}" for m in feats["method"]]
    return feats.reset_index(drop=True)


def predicted_table(
    runs: Sequence[ModelRun],
    analysis: AnalysisResult,
    stream: StreamDescription,
    metadata: RunMetadata,
    n_samples: int,
) -> pd.DataFrame:
    """Every model's predicted features (sensor features and run-level forces), stacked."""
    noise = measured_noise_floor(analysis)
    tables = []
    for r in runs:
        tables.append(
            predicted_features(
                r.prediction, analysis, stream, metadata, n_samples=n_samples, noise_rms_m_s2=noise
            )
        )
        tables.append(force_features(r.summary, r.name))
    return pd.concat(tables, ignore_index=True)
