"""The batch framework on its own: content keys, executors, the dataset, the driver.

These tests use a small analytic task (the RMS of a sine given by its parameters) instead of
the recording analysis, so they check the machinery against closed-form values; the end-to-end
batch over real recordings is in ``test_batch_analyze.py``.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.dataset as pads
import pytest

from gearbench.batch.dataset import (
    FEATURE_FIELDS,
    RUN_FIELDS,
    check_manifest,
    done_keys,
    file_schema,
    read_dataset,
    write_run,
)
from gearbench.batch.executors import ExecutorSpec, InProcessExecutor, Pool, run_unordered
from gearbench.batch.hashing import content_hash, params_hash
from gearbench.batch.runner import Job, RunRows, run_batch
from gearbench.errors import UsageError


def test_content_hash_is_blake2b_of_the_whole_file(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    # 2.5 MiB spans three 1 MiB reads: the streamed digest must equal the one-shot digest of
    # the same bytes (an independent computation with hashlib), exactly.
    data = rng.integers(0, 256, size=(5 << 19), dtype=np.uint8).tobytes()
    p = tmp_path / "x.bin"
    p.write_bytes(data)
    assert content_hash(p) == hashlib.blake2b(data, digest_size=16).hexdigest()
    p.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))  # one bit flipped at the very end
    assert content_hash(p) != hashlib.blake2b(data, digest_size=16).hexdigest()


def test_params_hash_ignores_key_order_only() -> None:
    a = {"operating_point": {"speed_rpm": 800.0, "load_torque_nm": 165.0}, "model": "lumped"}
    b = {"model": "lumped", "operating_point": {"load_torque_nm": 165.0, "speed_rpm": 800.0}}
    assert params_hash(a) == params_hash(b)
    c = {"model": "lumped", "operating_point": {"load_torque_nm": 165.0, "speed_rpm": 800.5}}
    assert params_hash(a) != params_hash(c)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"kind": "spark"}, "executor must be one of local, dask, got 'spark'"),
        ({"kind": "dask", "workers": 0}, "workers must be a positive integer, got 0"),
        ({"kind": "local", "workers": 2}, "need executor 'dask'"),
        ({"kind": "dask", "scheduler": "localhost:8786"}, "address like tcp://host:8786"),
        ({"kind": "dask", "scheduler": "tcp://h:1", "workers": 2}, "existing scheduler"),
    ],
)
def test_executor_spec_rejects_bad_combinations(kwargs: dict[str, object], fragment: str) -> None:
    with pytest.raises(UsageError, match=re.escape(fragment)):
        ExecutorSpec(**kwargs)  # type: ignore[arg-type]


def _square_or_fail(x: int) -> int:
    if x == 3:
        raise ValueError("three is not allowed")
    return x * x


def test_run_unordered_in_process_is_lazy_and_keeps_exceptions() -> None:
    calls: list[int] = []

    def task(x: int) -> int:
        calls.append(x)
        return _square_or_fail(x)

    pool = Pool(InProcessExecutor(), "local", 1, 1)
    seen = []
    for job, fut in run_unordered(pool, task, range(5), lambda j: (j,)):
        # window 1 in-process: job j has run, job j+1 has not yet been started
        assert calls == list(range(job + 1))
        if job == 3:
            with pytest.raises(ValueError, match="three is not allowed"):
                fut.result()
        else:
            seen.append((job, fut.result()))
    assert seen == [(0, 0), (1, 1), (2, 4), (4, 16)]


def test_run_unordered_bounds_tasks_in_flight() -> None:
    # A thread pool stands in for a cluster: never more than `window` submitted, unfinished.
    import threading

    lock = threading.Lock()
    in_flight = [0]
    peak = [0]
    release = threading.Event()

    def task(x: int) -> int:
        with lock:
            in_flight[0] += 1
            peak[0] = max(peak[0], in_flight[0])
        release.wait(0.01)
        with lock:
            in_flight[0] -= 1
        return x

    with cf.ThreadPoolExecutor(8) as ex:
        pool = Pool(ex, "threads", 8, 3)
        out = sorted(f.result() for _, f in run_unordered(pool, task, range(20), lambda j: (j,)))
    assert out == list(range(20))
    assert peak[0] <= 3


def _rows(run_id: str, key: str, values: dict[str, float]) -> pd.DataFrame:
    n = len(values)
    run = {
        "run_id": run_id,
        "content_hash": key,
        "source_path": f"/data/{run_id}.mcap",
        "start_time": pd.Timestamp("2026-12-14T06:00:00Z") + pd.Timedelta(minutes=int(key[:2], 16)),
        "speed_rpm": 800.0,
        "load_torque_nm": 165.0,
        "measured_speed_rpm": 801.0,
        "teeth_pinion": 55,
        "teeth_gear": 75,
        "seed": None,
        "duration_s": 1.0,
        "fs_hz": 8192.0,
        "recorded_with": "0.1.0",
        "analysed_with": "0.1.0",
    }
    df = pd.DataFrame({k: [v] * n for k, v in run.items()})
    df["channel"] = "pinion_x"
    df["feature"] = list(values)
    df["value"] = list(values.values())
    df["unit"] = "m/s^2"
    df["method"] = "test"
    df["window"] = ""
    df["averages"] = 0
    df["band_lo_hz"] = math.nan
    df["band_hi_hz"] = math.nan
    return df


def test_dataset_round_trip_through_pyarrow_and_pandas(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    k1, k2 = "0a" * 16, "1b" * 16
    write_run(
        root, _rows("r1", k1, {"a": 1.5, "b": -2.0}), key=k1, source="measured", fault="healthy"
    )
    write_run(root, _rows("r2", k2, {"a": 3.25}), key=k2, source="measured", fault="tooth_crack")
    (root / "source=measured" / "fault=healthy" / f".part-{'2c' * 16}.parquet.tmp").write_bytes(
        b"half a file"
    )  # an interrupted write: neither counted as done nor read
    assert done_keys(root) == {k1, k2}

    df = read_dataset(root)
    assert list(df["run_id"]) == ["r1", "r1", "r2"]
    assert list(df["fault"]) == ["healthy", "healthy", "tooth_crack"]
    assert list(df["source"]) == ["measured"] * 3
    np.testing.assert_array_equal(df["value"], [1.5, -2.0, 3.25])  # exact: stored as float64
    assert df["seed"].isna().all()
    assert str(df["start_time"].dt.tz) == "UTC"

    # the same through the plain tools a user would reach for
    by_pandas = pd.read_parquet(root)
    assert sorted(by_pandas["fault"].astype(str)) == ["healthy", "healthy", "tooth_crack"]
    crack = pads.dataset(root, partitioning="hive").to_table(
        filter=pads.field("fault") == "tooth_crack"
    )
    assert crack.column("value").to_pylist() == [3.25]
    import duckdb

    got = duckdb.sql(
        f"SELECT fault, count(*) AS n, sum(value) AS s FROM read_parquet('{root}/**/*.parquet', "
        "hive_partitioning = true) GROUP BY fault ORDER BY fault"
    ).fetchall()
    assert got == [("healthy", 2, -0.5), ("tooth_crack", 1, 3.25)]  # exact binary fractions
    expected = [f.name for f in RUN_FIELDS + FEATURE_FIELDS]
    assert file_schema().names == expected


def test_partition_values_and_keys_are_checked(tmp_path: Path) -> None:
    rows = _rows("r", "ab" * 16, {"a": 1.0})
    with pytest.raises(UsageError, match="fault 'tooth crack' cannot be a partition value"):
        write_run(tmp_path, rows, key="ab" * 16, source="measured", fault="tooth crack")
    with pytest.raises(UsageError, match=re.escape("run key must be 8..64 lowercase hex")):
        write_run(tmp_path, rows, key="../x", source="measured", fault="healthy")


def test_manifest_refuses_other_options_and_foreign_directories(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    check_manifest(root, "analyze", {"validate": False})
    check_manifest(root, "analyze", {"validate": False})  # same options: fine
    assert json.loads((root / "_batch.json").read_text())["kind"] == "analyze"
    msg = "options.validate: dataset has False, now True"
    with pytest.raises(UsageError, match=re.escape(msg)):
        check_manifest(root, "analyze", {"validate": True})
    with pytest.raises(UsageError, match="kind: dataset has 'analyze', now 'sweep'"):
        check_manifest(root, "sweep", {"validate": False})
    other = tmp_path / "photos"
    other.mkdir()
    (other / "cat.jpg").write_bytes(b"\xff\xd8")
    with pytest.raises(UsageError, match=re.escape("not empty and has no _batch.json")):
        check_manifest(other, "analyze", {})


def sine_rms_task(amplitude: float, key: str) -> RunRows:
    """RMS of a sampled sine, A/sqrt(2) for whole periods; fails for a negative amplitude."""
    if amplitude < 0:
        raise ValueError(f"amplitude must be >= 0, got {amplitude}")
    t = np.arange(8192) / 8192.0
    x = amplitude * np.sin(2 * np.pi * 50.0 * t)
    rows = _rows(f"sine{amplitude:g}", key, {"rms": float(np.sqrt(np.mean(x * x)))})
    return RunRows(source="measured", fault="healthy", rows=rows)


def _sine_jobs(amplitudes: list[float]) -> list[Job]:
    jobs = []
    for a in amplitudes:
        key = params_hash({"amplitude": a})
        jobs.append(Job(item=f"sine {a:g}", key=key, args=(a, key)))
    return jobs


def test_run_batch_reports_failures_and_skips_what_is_done(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    jobs = _sine_jobs([1.0, -1.0, 2.0, 1.0])  # a failing job and a repeat of the first
    first = run_batch("test", jobs, sine_rms_task, root)
    assert first.done == ("sine 1", "sine 2")
    assert first.skipped == ("sine 1",)  # the repeat: same key as an earlier job
    assert [f.item for f in first.failed] == ["sine -1"]
    assert first.failed[0].error == "ValueError: amplitude must be >= 0, got -1.0"
    df = read_dataset(root)
    # A sine over whole periods has RMS A/sqrt(2); the discrete mean over 50 whole periods is
    # exact up to rounding (1e-12 relative).
    got = df.set_index("run_id")["value"]
    np.testing.assert_allclose(
        got[["sine1", "sine2"]], [1 / math.sqrt(2), 2 / math.sqrt(2)], rtol=1e-12
    )

    again = run_batch("test", _sine_jobs([1.0, 2.0, 3.0, -1.0]), sine_rms_task, root)
    assert again.done == ("sine 3",)
    assert again.skipped == ("sine 1", "sine 2")
    assert [f.item for f in again.failed] == ["sine -1"]  # failures are retried, not recorded
    assert again.rows_written == 1
    assert len(read_dataset(root)) == 3


def test_chunk_size_is_one_in_process_and_bounded_on_dask() -> None:
    from gearbench.batch.runner import MAX_CHUNK, chunk_size

    local = Pool(InProcessExecutor(), "local", 1, 1)
    assert chunk_size(1000, local) == 1
    dask2 = Pool(InProcessExecutor(), "dask", 2, 4, scheduler_address="tcp://127.0.0.1:1")
    assert chunk_size(20, dask2) == 5  # 2 chunks per worker thread at least (2 threads)
    assert chunk_size(40, dask2) == MAX_CHUNK
    assert chunk_size(10_000, dask2) == MAX_CHUNK
    assert chunk_size(3, dask2) == 1


def test_chunks_shrink_towards_the_end_with_several_workers() -> None:
    """Guided chunks: every item once, in order; sizes never grow; the tail is single items;
    one worker thread (or an unknown count) keeps the fixed size."""
    from gearbench.batch.runner import _chunks

    def sizes(n: int, size: int, left: int | None = None, threads: int = 1) -> list[int]:
        items: list[Any] = list(range(n))  # stand-ins for jobs: _chunks only counts them
        got = list(_chunks(iter(items), size, left=left, threads=threads))
        assert [x for c in got for x in c] == items
        return [len(c) for c in got]

    two = sizes(40, 5, left=40, threads=2)
    assert two[0] == 5 and two == sorted(two, reverse=True)
    assert two[-4:] == [1, 1, 1, 1]  # the last chunks: 4 x (1 per thread) single items
    assert len(two) < 40 // 2  # still far fewer tasks than items
    assert sizes(40, 8, left=40, threads=1) == [8] * 5
    assert sizes(13, 5) == [5, 5, 3]
    assert sizes(1000, 8, left=1000, threads=2)[:50] == [8] * 50  # long batches: full chunks
    # the two-worker batch of the benchmark: 11 tasks (18 with 4 chunks per thread)
    assert sizes(40, 8, left=40, threads=2) == [8, 8, 6, 5, 4, 3, 2, 1, 1, 1, 1]


def test_chunked_batch_fails_only_the_bad_item_and_retries_a_dead_chunk_singly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Several items per task: a raising item is a Failure of its own; a chunk that dies as
    a whole (a crashed worker, simulated) is run again item by item."""
    import gearbench.batch.runner as runner

    monkeypatch.setattr(runner, "chunk_size", lambda n, pool: 3)
    amplitudes = [1.0, -1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    out = run_batch("test", _sine_jobs(amplitudes), sine_rms_task, tmp_path / "a")
    assert sorted(out.done) == sorted(f"sine {a:g}" for a in amplitudes if a >= 0)
    assert [(f.item, f.error) for f in out.failed] == [
        ("sine -1", "ValueError: amplitude must be >= 0, got -1.0")
    ]

    calls: list[int] = []
    real = runner.run_chunk

    def dies_on_4(task, arg_lists):  # type: ignore[no-untyped-def]
        calls.append(len(arg_lists))
        if any(a[0] == 4.0 for a in arg_lists):
            raise RuntimeError("worker died")
        return real(task, arg_lists)

    monkeypatch.setattr(runner, "run_chunk", dies_on_4)
    out = run_batch("test", _sine_jobs(amplitudes), sine_rms_task, tmp_path / "b")
    assert calls == [3, 3, 1, 1, 1, 1]  # chunk (3, 4, 5) died: its items again one by one
    assert sorted(out.done) == sorted(f"sine {a:g}" for a in amplitudes if a not in (-1.0, 4.0))
    assert sorted((f.item, f.error) for f in out.failed) == [
        ("sine -1", "ValueError: amplitude must be >= 0, got -1.0"),
        ("sine 4", "RuntimeError: worker died"),
    ]
    got = read_dataset(tmp_path / "b").set_index("run_id")["value"]
    np.testing.assert_allclose(got["sine5"], 5 / math.sqrt(2), rtol=1e-12)
