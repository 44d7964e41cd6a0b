"""``gearbench analyze REC``: speed, mesh lines, sidebands and condition metrics of a recording."""

from __future__ import annotations

import argparse
import math
from typing import Any

from gearbench.cli.output import add_json_flag, print_json

NAME = "analyze"
HELP = "analyse a recording: speed, mesh harmonics, sidebands, velocity/displacement, indicators"
ORDER = 30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", metavar="REC", help="an MCAP recording (.mcap)")
    parser.add_argument(
        "--pinion-teeth", type=int, default=None, help="pinion teeth (default: the recording's)"
    )
    parser.add_argument(
        "--gear-teeth", type=int, default=None, help="gear teeth (default: the recording's)"
    )
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument(
        "--rpm",
        type=float,
        default=None,
        help="nominal pinion speed to search around (default: the recording's operating point)",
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
        help="spectral segment length (s, default 4: 0.25 Hz resolution)",
    )
    parser.add_argument(
        "--harmonics", type=int, default=None, help="mesh harmonics reported (default 3)"
    )
    parser.add_argument(
        "--sidebands", type=int, default=None, help="sideband orders per shaft (default 3)"
    )
    parser.add_argument(
        "--machine-class",
        choices=("I", "II", "III", "IV"),
        default=None,
        help="ISO 10816-1 machine class for the velocity zone (default I)",
    )
    add_json_flag(parser)


def _settings(args: argparse.Namespace) -> Any:
    import dataclasses

    from processing.analysis import AnalysisSettings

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
    return dataclasses.replace(AnalysisSettings(), **changes)


def _fmt(v: float, spec: str = ".4g") -> str:
    return format(v, spec) if math.isfinite(v) else "-"


def run(args: argparse.Namespace) -> int:
    from gearbench.analysis import analyze_recording
    from gearbench.errors import UsageError

    if args.rpm_range is not None and not args.search_speed:
        raise UsageError("--rpm-range only applies with --search-speed")
    result = analyze_recording(
        args.recording,
        teeth_pinion=args.pinion_teeth,
        teeth_gear=args.gear_teeth,
        rpm=args.rpm,
        settings=_settings(args),
        search_speed=args.search_speed,
    )
    if args.json:
        print_json(result.to_dict())
        return 0
    d = result.to_dict()
    print(
        f"{args.recording}: {result.duration_s:.4g} s at {result.fs_hz:g} Hz, "
        f"{len(result.channels)} channels, {result.teeth_pinion}/{result.teeth_gear} teeth"
    )
    print(
        f"speed {result.speed_rpm:.3f} rpm ({result.speed_source}"
        + (f", nominal {result.nominal_rpm:g}" if result.nominal_rpm else "")
        + f"); mesh {result.mesh_frequency_hz:.3f} Hz; shafts pinion "
        f"{result.pinion_rate_hz:.3f} Hz, gear {result.gear_rate_hz:.3f} Hz"
    )
    sp = d["spectrum"]
    print(
        f"spectra: {sp['window']}, {sp['resolution_hz']:.4g} Hz resolution, "
        f"{sp['averages']} averages; amplitudes are peak m/s^2"
    )
    for c in result.channels:
        if c.dead:
            print(f"  {c.name}: flat channel, not analysed")
            continue
        harm = "  ".join(f"h{h.order} {h.amplitude:.4g}" for h in c.harmonics)
        sig = [s for s in c.sidebands if s.significant]
        sbs = ", ".join(f"{s.label} {s.amplitude:.3g}" for s in sig[:8])
        more = f" (+{len(sig) - 8})" if len(sig) > 8 else ""
        m = c.metrics
        print(
            f"  {c.name}: mesh {_fmt(c.mesh_frequency_hz, '.3f')} Hz  {harm}\n"
            f"    sidebands above noise: {sbs or 'none'}{more}\n"
            f"    velocity {_fmt(c.velocity_rms_mm_s, '.3g')} mm/s rms "
            f"({result.settings.velocity_band_hz[0]:g}-{result.settings.velocity_band_hz[1]:g} "
            f"Hz, zone {c.iso_zone}, class {result.settings.machine_class}), displacement "
            f"{_fmt(c.displacement_pp_um, '.3g')} um p-p (pinion-synchronous "
            f"{_fmt(m.get('displacement_sync_pp_pinion', math.nan) * 1e6, '.3g')}), kurtosis "
            f"{_fmt(m.get('accel_kurtosis', math.nan), '.3g')}, FM4 pinion "
            f"{_fmt(m.get('fm4_pinion', math.nan), '.3g')}, SER pinion/gear "
            f"{_fmt(_ser(result, c.name, 'pinion'), '.3g')}/"
            f"{_fmt(_ser(result, c.name, 'gear'), '.3g')}"
        )
    for w in result.warnings:
        print(f"warning: {w}")
    return 0


def _ser(result: Any, channel: str, shaft: str) -> float:
    f = result.features
    row = f[(f["channel"] == channel) & (f["feature"] == f"ser_{shaft}")]
    return float(row["value"].iloc[0]) if len(row) else math.nan
