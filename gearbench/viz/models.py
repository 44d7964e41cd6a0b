"""Model overlays for the views: run the gear models for a recording's conditions and predict
the mesh lines at its sensors.

``lumped`` is the periodic steady state of ``models.lumped`` (harmonic balance, sampled over
whole mesh periods); ``contact`` is a time simulation of ``models.contact`` whose last whole
mesh periods are kept. Sensor lines go through the documented housing transfer of
``acquisition.transfer`` (support stiffness/damping of the lumped preset, default
``TransferParams``), the same transfer the synthetic card uses.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from acquisition.contracts import ChannelInfo, RunMetadata
from gearbench.errors import UsageError
from gearbench.viz.logger import model_line_amplitudes
from models.response import Response

MODEL_CHOICES: dict[str, tuple[str, ...]] = {
    "lumped": ("lumped",),
    "contact": ("contact",),
    "both": ("lumped", "contact"),
    "none": (),
}

POINTS_PER_PERIOD = 64


def model_names(choice: str) -> tuple[str, ...]:
    """``lumped|contact|both|none`` -> the model names to run."""
    if choice not in MODEL_CHOICES:
        raise UsageError(f"--model must be one of {', '.join(MODEL_CHOICES)}, got {choice!r}")
    return MODEL_CHOICES[choice]


def run_models(
    metadata: RunMetadata, names: Sequence[str], *, contact_duration_s: float = 0.3
) -> list[Response]:
    """Model responses at the recording's gear pair and operating point."""
    pair, op = metadata.gear_pair, metadata.operating_point
    f_m = op.speed_rpm / 60.0 * pair.teeth_pinion
    out: list[Response] = []
    for name in names:
        if name == "lumped":
            from models.lumped import steady_state

            ss = steady_state(pair, op)
            out.append(ss.to_response(n_periods=40, points_per_period=POINTS_PER_PERIOD))
        elif name == "contact":
            from models.contact import simulate_contact

            resp = simulate_contact(
                pair,
                op,
                duration_s=contact_duration_s,
                out_step_s=1.0 / (POINTS_PER_PERIOD * f_m),
            )
            out.append(resp.last_periods(40))
        else:
            raise UsageError(f"model must be 'lumped' or 'contact', got {name!r}")
    return out


def sensor_lines(
    response: Response,
    channels: Sequence[ChannelInfo],
    metadata: RunMetadata,
    *,
    n_harmonics: int = 5,
) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Predicted mesh-harmonic peak amplitudes (m/s^2) at each sensor channel.

    Channels the 2-D model cannot see (no pinion/gear in the name, or axis z) are left out.
    """
    from acquisition.errors import ConfigurationError
    from acquisition.transfer import TransferParams, sensor_acceleration, support_coefficients
    from models.lumped import seed_bench_params

    support = support_coefficients(metadata.gear_pair, seed_bench_params())
    visible = []
    for ch in channels:
        try:
            from acquisition.transfer import channel_dof

            channel_dof(ch)
        except ConfigurationError:
            continue
        visible.append(ch)
    if not visible:
        return {}
    acc = sensor_acceleration(response, tuple(visible), support, TransferParams())
    return {
        ch.name: model_line_amplitudes(response, acc[i], n_harmonics)
        for i, ch in enumerate(visible)
    }


def lines_from_prediction(
    prediction: object,
) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """``gearbench.predict.SensorPrediction`` -> ``{channel: (freqs_hz, peak amplitudes)}``,
    the ``predicted_lines`` / ``model_lines`` form the views take (harmonics and, when the
    prediction carries bench lines, sidebands)."""
    lines = prediction.lines()  # type: ignore[attr-defined]
    return {
        ch: (
            np.array([f for _, f, _ in rows], dtype=np.float64),
            np.array([a for _, _, a in rows], dtype=np.float64),
        )
        for ch, rows in lines.items()
    }
