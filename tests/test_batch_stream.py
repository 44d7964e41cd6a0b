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


EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "recordings").glob("example_*.mcap"))


def test_a_fresh_dataset_leaves_the_hashing_to_the_workers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On a cluster, into a dataset without runs, a recording whose metadata names a run id
    nobody else claims goes out unhashed (its task hashes it); a copy makes its id claimed
    twice, so both copies are hashed here, as is everything once the dataset has runs."""
    import shutil

    recs = [shutil.copy(p, tmp_path / p.name) for p in EXAMPLES]
    copy = shutil.copy(EXAMPLES[0], tmp_path / "again.mcap")
    paths = [Path(p) for p in (*recs, copy)]
    hashed: list[Path] = []
    real_hash = batch_analyze.content_hash

    def counting(p: Path) -> str:
        hashed.append(Path(p))
        return real_hash(p)

    monkeypatch.setattr(batch_analyze, "content_hash", counting)
    jobs = list(stream_jobs(paths, AnalyzeOptions(), tmp_path / "ds", defer_keys=True))
    assert [j.key is None for j in jobs] == [False, True, True, False]
    assert sorted(hashed) == sorted([paths[0], paths[3]])
    # the deferred ones keep their recorded run id, unchanged by any key
    assert [j.args[3] for j in jobs[1:3]] == [
        "synthetic-healthy-constant-seed0",
        "synthetic-tooth_crack-constant-seed0",
    ]
    assert jobs[0].key == jobs[3].key == _blake(paths[0])
    # a dataset with runs: every key is known before its job (skips are decided up front)
    monkeypatch.setattr(batch_analyze, "done_keys", lambda ds: {"0" * 32})
    again = list(stream_jobs(paths, AnalyzeOptions(), tmp_path / "ds", defer_keys=True))
    assert all(isinstance(j, Job) and j.key is not None for j in again)
    # without defer_keys (in-process and plan_jobs) nothing changes
    assert all(j.key is not None for j in stream_jobs(paths, AnalyzeOptions()))  # type: ignore[union-attr]


def test_a_task_keyed_job_is_written_under_its_returned_key_and_a_repeat_is_skipped(
    tmp_path: Path,
) -> None:
    jobs = [Job(item=f"r{i}", key=None, args=(i,)) for i in range(4)]
    summary = run_batch("analyze", jobs, _keyed_task, tmp_path / "ds")
    # r1 and r2 report the same content: the second result is a skip; r3 has no key
    assert summary.done == ("r0", "r1") and summary.skipped == ("r2",)
    [failure] = summary.failed
    assert failure.item == "r3" and "no content key" in failure.error
    files = sorted(p.name for p in (tmp_path / "ds").rglob("*.parquet"))
    assert files == [f"part-{'a' * 32}.parquet", f"part-{'b' * 32}.parquet"]


def _keyed_task(i: int) -> RunRows:
    key = {0: "a" * 32, 1: "b" * 32, 2: "b" * 32, 3: None}[i]
    return RunRows(source="measured", fault="none", rows=None, parquet=b"PAR1", n_rows=1, key=key)
