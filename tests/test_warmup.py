"""The contact kernels' compilation beside a run's first stages (gearbench.warmup, issue 18)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gearbench import warmup


def test_a_cold_cache_starts_the_child_and_close_stops_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(warmup, "contact_kernels_cached", lambda: False)
    monkeypatch.setattr(warmup.os, "cpu_count", lambda: 2)
    monkeypatch.setenv("GEARBENCH_WARMUP", "1")  # whatever the caller's environment says
    w = warmup.start_contact_warmup(("lumped", "contact"))
    assert w.proc is not None and w.proc.poll() is None  # compiling, in its own process
    proc = w.proc
    w.close()
    assert proc.poll() is not None and w.proc is None  # killed and waited for
    assert w.wait() is False  # nothing left to wait for


@pytest.mark.parametrize(
    ("models", "cached", "cpus", "env"),
    [
        (("lumped",), False, 2, "1"),  # no contact model in the run
        (("contact",), True, 2, "1"),  # the cache holds the kernels already
        (("contact",), False, 1, "1"),  # one core: nothing to overlap with
        (("contact",), False, 2, "0"),  # GEARBENCH_WARMUP=0
    ],
)
def test_nothing_is_started_when_it_cannot_save_time(
    monkeypatch: pytest.MonkeyPatch, models: tuple[str, ...], cached: bool, cpus: int, env: str
) -> None:
    monkeypatch.setattr(warmup, "contact_kernels_cached", lambda: cached)
    monkeypatch.setattr(warmup.os, "cpu_count", lambda: cpus)
    monkeypatch.setenv("GEARBENCH_WARMUP", env)
    started: list[object] = []
    monkeypatch.setattr(warmup.subprocess, "Popen", lambda *a, **k: started.append(a))
    w = warmup.start_contact_warmup(models)
    assert w.proc is None and started == []
    assert w.wait() is False


def test_the_child_compiles_what_the_cache_then_holds(tmp_path: Path) -> None:
    """A contact simulation in this process writes the kernel's cache entry, which the check
    then finds (the suite shares numba's cache with the runs it makes)."""
    warmup.compile_contact_kernels()
    assert warmup.contact_kernels_cached() is True


def test_the_contact_stage_waits_for_the_warmup_and_the_run_closes_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import gearbench.pipeline as pipeline

    calls: list[str] = []

    class Fake(warmup.KernelWarmup):
        def wait(self, timeout_s: float = warmup.WAIT_S) -> bool:
            calls.append("wait")
            return True

        def close(self) -> None:
            calls.append("close")

    real_model = pipeline._run_model

    def run_model(bench: object, name: str) -> object:
        calls.append(name)
        return real_model(bench, name)  # type: ignore[arg-type]

    child = subprocess.Popen([sys.executable, "-c", "pass"])  # stands for the compiling child
    child.wait()
    monkeypatch.setattr(warmup, "start_contact_warmup", lambda models: Fake(child))
    monkeypatch.setattr(pipeline, "_run_model", run_model)
    cfg = pipeline.RunConfig(
        duration_s=4.0, models=("contact",), out_dir=tmp_path, rerun=False, report=False
    )
    said: list[str] = []
    pipeline.run_main_job(cfg, progress=said.append)
    assert calls == ["wait", "contact", "close"]
    # the progress says why the first run's contact stage may wait, before the first stage
    assert "first run after install" in said[0] and said[1].startswith("[1/")
