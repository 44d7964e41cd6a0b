"""Issue 18: a batch hashes its recordings while the first ones are analysed.

``gearbench.batch.analyze.stream_jobs`` makes the jobs ``plan_jobs`` made (same keys, same
run ids by the rule of ``unique_run_id``, failures in place), but lazily: the first task starts
before the last recording is hashed. Files here are not recordings (their run id is then the
file stem), which is all the planning reads.
"""

from __future__ import annotations

import hashlib
import threading
import time
from pathlib import Path
from typing import Any

import pytest

import gearbench.batch.analyze as batch_analyze
from gearbench.batch.analyze import AnalyzeOptions, analyze_batch, stream_jobs
from gearbench.batch.executors import ExecutorSpec
from gearbench.batch.runner import Failure, Job, RunRows, run_batch


def _blake(p: Path) -> str:
    return hashlib.blake2b(p.read_bytes(), digest_size=16).hexdigest()


def _files(tmp_path: Path) -> list[Path]:
    """a/x and b/x: two contents claiming the run id "x"; c and its copy; a missing file."""
    out = []
    for sub, name, data in (("a", "x", b"one"), ("b", "x", b"two"), ("c", "y", b"three")):
        (tmp_path / sub).mkdir()
        out.append(tmp_path / sub / f"{name}.mcap")
        out[-1].write_bytes(data * 1000)
    (tmp_path / "d").mkdir()
    copy = tmp_path / "d" / "y.mcap"
    copy.write_bytes(out[2].read_bytes())
    return [out[0], tmp_path / "gone.mcap", out[1], out[2], copy]


def test_stream_jobs_are_the_planned_jobs_in_order(tmp_path: Path) -> None:
    paths = _files(tmp_path)
    got = list(stream_jobs(paths, AnalyzeOptions()))
    assert [g.item for g in got] == [str(p) for p in paths]
    assert isinstance(got[1], Failure) and got[1].error.startswith("FileNotFoundError")
    jobs = [g for g in got if isinstance(g, Job)]
    assert all(j.key == _blake(Path(j.item)) for j in jobs)
    ids = [j.args[3] for j in jobs]
    # x is claimed by two contents: both get the key's prefix; y by one content (twice)
    assert ids == [f"x~{jobs[0].key[:12]}", f"x~{jobs[1].key[:12]}", "y", "y"]
    assert [j.args[4] for j in jobs] == ["x", "x", "y", "y"]
    assert batch_analyze.plan_jobs(paths, AnalyzeOptions()) == (jobs, [got[1]])


def test_a_run_id_in_the_dataset_is_claimed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    paths = _files(tmp_path)
    monkeypatch.setattr(batch_analyze, "run_id_claims", lambda ds: ({"y": {"f" * 32}}, {"y"}))
    jobs = [g for g in stream_jobs(paths, AnalyzeOptions(), tmp_path / "ds") if isinstance(g, Job)]
    key_y = jobs[2].key
    assert [j.args[3] for j in jobs[2:]] == [f"y~{key_y[:12]}"] * 2


def test_the_first_task_runs_before_the_last_recording_is_hashed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Hashing every recording but the first takes 0.4 s; the batch's first task must start
    before those hashes end (it waited for all of them before). run_batch with the streamed
    jobs, in-process so the test needs no cluster: the executor takes them lazily either way."""
    paths = [p for p in _files(tmp_path) if p.exists()][:3]
    events: dict[str, float] = {}
    lock = threading.Lock()
    real_hash = batch_analyze.content_hash

    def slow_hash(p: Path) -> str:
        if Path(p) != paths[0]:
            time.sleep(0.4)
        with lock:
            events["last_hash"] = time.perf_counter()
        return real_hash(p)

    monkeypatch.setattr(batch_analyze, "content_hash", slow_hash)
    summary = run_batch("analyze", stream_jobs(paths, AnalyzeOptions()), _task, tmp_path / "ds")
    assert len(summary.done) == 3 and not summary.failed and summary.total == 3
    assert _FIRST_TASK[0] < events["last_hash"] - 0.2


_FIRST_TASK: list[float] = []


def _task(path: str, key: str, options: Any, run_id: str, recorded: str) -> RunRows:
    if not _FIRST_TASK:
        _FIRST_TASK.append(time.perf_counter())
    return RunRows(source="measured", fault="none", rows=None, parquet=b"PAR1", n_rows=1)


@pytest.mark.parametrize(("kind", "streamed"), [("local", False), ("dask", True)])
def test_a_cluster_batch_streams_an_in_process_one_hashes_first(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kind: str, streamed: bool
) -> None:
    """In-process the hashing threads would only contend with the task's thread."""
    paths = [p for p in _files(tmp_path) if p.exists()]
    calls: list[str] = []
    real_stream, real_plan = batch_analyze.stream_jobs, batch_analyze.plan_jobs

    def spy_stream(*a: Any, **k: Any) -> Any:
        calls.append("stream")
        return real_stream(*a, **k)

    def spy_plan(*a: Any, **k: Any) -> Any:
        calls.append("plan")
        return real_plan(*a, **k)

    def fake_run(kind_: str, jobs: Any, *a: Any, **k: Any) -> Any:
        calls.append(f"ran {len(list(jobs))}")
        return "summary"

    monkeypatch.setattr(batch_analyze, "stream_jobs", spy_stream)
    monkeypatch.setattr(batch_analyze, "plan_jobs", spy_plan)
    monkeypatch.setattr(batch_analyze, "run_batch", fake_run)
    spec = ExecutorSpec(kind=kind, workers=1 if kind == "dask" else None)  # type: ignore[arg-type]
    assert analyze_batch(paths, tmp_path / "ds", executor=spec) == "summary"
    assert calls[0] == ("stream" if streamed else "plan") and calls[-1] == f"ran {len(paths)}"
