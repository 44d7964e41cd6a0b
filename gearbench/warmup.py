"""Compile the contact model's kernels on another core while a run does its first stages.

On a fresh install numba's cache is empty, and the contact model's time integration
(``models.contact.kernel._integrate`` and the kernels it calls) compiles in ~9 s on the 2-core
machine, while the synthetic run and the analysis, which come first, keep one core busy for
~12 s with their own compilation. :func:`start_contact_warmup` therefore starts a child
process (``python -m gearbench.warmup``) that runs a 3 ms contact simulation of the same
types, so numba compiles the kernels and writes them to its cache (``cache=True``); the
contact stage waits for it (:meth:`KernelWarmup.wait`) and loads them from the cache.
Measured, the default ``gearbench run`` with an empty cache: 28.0 s of stages with the
kernels compiled in the contact stage, 15.4-16.9 s with them compiled beside (issue 18).

Nothing is started when the cache already holds the kernels for this source, when the
contact model is not among the models, on a single core, or under ``GEARBENCH_WARMUP=0``.
The child writes nothing but numba's cache; if it fails, the contact stage compiles the
kernels itself, as it did before.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

WAIT_S = 120.0
"""Longest the contact stage waits for the child (it then compiles the kernels itself)."""


def contact_kernels_cached() -> bool:
    """Whether numba's cache holds the contact integration kernel for this source.

    numba's index of ``_integrate`` (its cache file for this source file's stamp); any
    failure to read it counts as "not cached".
    """
    try:
        from models.contact import kernel

        dispatcher: Any = kernel._integrate  # numba's private cache API, hence the guard
        index = dispatcher._cache._cache_file._load_index()
    except Exception:
        return False
    return bool(index)


@dataclass
class KernelWarmup:
    """A child process compiling the contact kernels (``proc`` None: nothing to wait for)."""

    proc: subprocess.Popen[bytes] | None = None

    def wait(self, timeout_s: float = WAIT_S) -> bool:
        """Wait for the child; True when it compiled the kernels (exit 0)."""
        proc = self.proc
        if proc is None:
            return False
        try:
            rc = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.close()
            return False
        self.proc = None
        return rc == 0

    def close(self) -> None:
        """Stop the child if it still runs (a run that failed or was interrupted)."""
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()


def start_contact_warmup(models: Sequence[str]) -> KernelWarmup:
    """Start compiling the contact kernels in a child process when that can save time."""
    if (
        "contact" not in models
        or os.environ.get("GEARBENCH_WARMUP", "1") == "0"
        or (os.cpu_count() or 1) < 2
        or contact_kernels_cached()
    ):
        return KernelWarmup()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "gearbench.warmup"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:
        return KernelWarmup()
    return KernelWarmup(proc)


def compile_contact_kernels() -> None:
    """Run a 3 ms contact simulation of the seed pair.

    Every kernel of the integration compiles with the types a run uses and is written to
    numba's cache.
    """
    from models.contact import ContactParams, simulate_contact
    from models.geometry import GearPair, OperatingPoint

    pair, op = GearPair(), OperatingPoint()
    f_m = pair.mesh_frequency_hz(op.speed_rpm)
    simulate_contact(pair, op, ContactParams(), duration_s=0.003, out_step_s=1.0 / (32 * f_m))


if __name__ == "__main__":
    compile_contact_kernels()
