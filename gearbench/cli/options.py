"""Options several subcommands share: defined once, so names, units and help stay the same.

- :func:`add_validation_options` / :func:`models_from_arg`: ``--model``, ``-o/--out``,
  ``--tolerances``, ``--calibrate`` of ``run`` and ``validate``;
- :func:`add_analysis_options` / :func:`analysis_settings_from_args`: the analysis options of
  ``analyze`` and ``batch analyze`` (tooth numbers, speed, spectral segment, harmonics,
  sidebands, ISO machine class).

Nothing heavy is imported at module level (every command's ``add_arguments`` uses this).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from processing.analysis import AnalysisSettings

Container = argparse.ArgumentParser | argparse._ArgumentGroup

MODEL_CHOICES = ("lumped", "contact", "both")
MACHINE_CLASSES = ("I", "II", "III", "IV")


def add_validation_options(parser: Container, *, model_default: str, out_help: str) -> None:
    """``--model``, ``-o/--out DIR``, ``--tolerances FILE`` and ``--calibrate``.

    Parameters
    ----------
    parser : ArgumentParser or argument group
        Where the options go.
    model_default : {"lumped", "contact", "both"}
        The ``--model`` default of this command.
    out_help : str
        What ``-o/--out`` holds for this command (with its default).
    """
    if model_default not in MODEL_CHOICES:
        raise ValueError(f"model_default must be one of {MODEL_CHOICES}; got {model_default!r}")
    parser.add_argument(
        "--model",
        choices=MODEL_CHOICES,
        default=model_default,
        help=f"model(s) to simulate and score against (default: {model_default})",
    )
    parser.add_argument("-o", "--out", type=Path, default=None, metavar="DIR", help=out_help)
    parser.add_argument(
        "--tolerances",
        type=Path,
        default=None,
        metavar="FILE",
        help="TOML file of tolerances per metric (see docs/validation.md)",
    )
    parser.add_argument(
        "--calibrate",
        action="store_true",
        help="also fit the lumped model's support stiffness/damping and mesh-stiffness "
        "variation to the recording (slower)",
    )


def models_from_arg(model: str) -> tuple[str, ...]:
    """The model names a ``--model`` value stands for (``both``: lumped and contact)."""
    return ("lumped", "contact") if model == "both" else (model,)


def add_analysis_options(parser: Container) -> None:
    """The analysis options of ``gearbench analyze`` (read them with
    :func:`analysis_settings_from_args`; ``--pinion-teeth``, ``--gear-teeth``, ``--rpm`` and
    ``--search-speed`` are plain attributes of ``args``)."""
    parser.add_argument(
        "--pinion-teeth",
        type=int,
        default=None,
        metavar="Z",
        help="pinion teeth (default: the recording's)",
    )
    parser.add_argument(
        "--gear-teeth",
        type=int,
        default=None,
        metavar="Z",
        help="gear teeth (default: the recording's)",
    )
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument(
        "--rpm",
        type=float,
        default=None,
        metavar="RPM",
        help="nominal pinion speed to search around (rpm; default: the recording's operating "
        "point)",
    )
    speed.add_argument(
        "--search-speed",
        action="store_true",
        help="ignore the recorded speed and estimate it over --rpm-range",
    )
    parser.add_argument(
        "--rpm-range",
        type=float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help="pinion speeds searched with --search-speed (rpm, default 60 6000)",
    )
    parser.add_argument(
        "--segment-s",
        type=float,
        default=None,
        metavar="S",
        help="spectral segment length (s, default 4: 0.25 Hz resolution)",
    )
    parser.add_argument(
        "--harmonics",
        type=int,
        default=None,
        metavar="N",
        help="mesh harmonics reported (default 3)",
    )
    parser.add_argument(
        "--sidebands",
        type=int,
        default=None,
        metavar="N",
        help="sideband orders per shaft (default 3)",
    )
    parser.add_argument(
        "--machine-class",
        choices=MACHINE_CLASSES,
        default=None,
        help="ISO 10816-1 machine class for the velocity zone (default I)",
    )


def analysis_settings_from_args(args: argparse.Namespace) -> AnalysisSettings | None:
    """The ``AnalysisSettings`` the options of :func:`add_analysis_options` ask for, or ``None``
    when none is given (the defaults).

    Raises ``UsageError`` for ``--rpm-range`` without ``--search-speed``, and the settings'
    own ``ProcessingError`` for values out of range.
    """
    from gearbench.errors import UsageError
    from processing.analysis import AnalysisSettings

    if args.rpm_range is not None and not args.search_speed:
        raise UsageError("--rpm-range only applies with --search-speed")
    changes: dict[str, Any] = {}
    if args.segment_s is not None:
        changes["segment_s"] = args.segment_s
    if args.harmonics is not None:
        changes["n_harmonics"] = args.harmonics
    if args.sidebands is not None:
        changes["n_sidebands"] = args.sidebands
        changes["ser_pairs"] = min(args.sidebands, AnalysisSettings().ser_pairs)
    if args.machine_class is not None:
        changes["machine_class"] = args.machine_class
    if args.rpm_range is not None:
        changes["rpm_range"] = tuple(args.rpm_range)
    return AnalysisSettings(**changes) if changes else None
