"""``gearbench export REC -o OUT``: samples of a recording to CSV, Parquet or NumPy .npz."""

from __future__ import annotations

import argparse
from pathlib import Path

from gearbench.cli.output import add_json_flag, print_json

NAME = "export"
HELP = "export a recording (or a time range) to .csv, .parquet or .npz (SI units)"
ORDER = 15


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", type=Path, metavar="REC", help="MCAP recording")
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="OUT",
        help="output file; the format follows its suffix (.csv, .parquet, .npz)",
    )
    parser.add_argument(
        "--format",
        choices=("csv", "parquet", "npz"),
        default=None,
        help="format, when the suffix does not say it",
    )
    parser.add_argument(
        "--start",
        type=float,
        default=None,
        metavar="S",
        help="start of the range (s from the first sample)",
    )
    parser.add_argument(
        "--end",
        type=float,
        default=None,
        metavar="S",
        help="end of the range (s from the first sample, exclusive)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    parser.add_argument(
        "--salvage",
        action="store_true",
        help="export what is readable of a truncated recording (no footer)",
    )
    add_json_flag(parser)


def run(args: argparse.Namespace) -> int:
    from acquisition.export import export
    from acquisition.replay import inspect
    from gearbench.cli.commands.info import truncated_error

    if not args.salvage:
        info = inspect(args.recording)
        if info.status == "truncated":
            raise truncated_error(info)
    summary = export(
        args.recording,
        args.output,
        start_s=args.start,
        end_s=args.end,
        fmt=args.format,
        overwrite=args.force,
    )
    if args.json:
        print_json(summary.to_dict())
        return 0
    span = "" if summary.start_s is None else f" ({summary.start_s:.3f} s to {summary.end_s:.3f} s)"
    print(
        f"exported {summary.n_samples} samples x {len(summary.channel_names)} channels{span} "
        f"of {args.recording} to {summary.path} ({summary.format}, "
        f"{summary.size_bytes / 2**20:.2f} MiB)"
        + (f"; {summary.n_gaps} gaps" if summary.n_gaps else "")
    )
    return 0
