"""``gearbench run``: the main job (synthetic bench run end to end)."""

from __future__ import annotations

import argparse
import sys

NAME = "run"
HELP = "run the main job: a synthetic bench run recorded, analysed, simulated, scored, reported"
ORDER = 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    print(
        "gearbench run: not built yet: acquisition, recording, processing, models, validation, "
        "report and Rerun stages are still being implemented",
        file=sys.stderr,
    )
    return 1
