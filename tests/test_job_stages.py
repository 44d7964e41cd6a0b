"""Stages: timing, failure records, and the heap trimmed between stages."""

from __future__ import annotations

import ctypes.util
import sys

import numpy as np
import pytest

import gearbench.job as job
from gearbench.job import Stages, release_freed_memory


def test_each_finished_stage_trims_the_heap_and_a_failed_one_is_recorded(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls: list[int] = []
    monkeypatch.setattr(job, "release_freed_memory", lambda: calls.append(1) or True)
    said: list[str] = []
    st = Stages(said.append, 2)
    with st.stage("one"):
        pass
    with pytest.raises(RuntimeError), st.stage("two"):
        raise RuntimeError("boom")
    assert [d[:2] for d in st.done] == [("one", "ok"), ("two", "failed")]
    assert calls == [1]  # after the stage that finished
    assert said[0] == "[1/2] one ..." and said[-1] == "[2/2] two ..."


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or ctypes.util.find_library("c") is None,
    reason="malloc_trim is glibc's",
)
def test_release_freed_memory_returns_freed_heap_pages_on_glibc() -> None:
    def rss_kb() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 // 1024

    # glibc raises its mmap threshold to the size of a freed mmapped block: after one 4 MB
    # array, 1 MB arrays come from the heap. Each is followed by a small array that stays, so
    # the freed ones are holes between live blocks, which free() cannot give back by itself.
    del_first = np.ones(4_000_000 // 8)
    del del_first
    big: list[np.ndarray] = []
    pins: list[np.ndarray] = []
    for _ in range(64):
        big.append(np.ones(1_000_000 // 8))  # 64 MB in all, touched
        pins.append(np.ones(8_192))
    del big
    before = rss_kb()
    if not release_freed_memory():
        pytest.skip("this C library has no malloc_trim")
    after = rss_kb()
    assert len(pins) == 64
    assert before - after > 32_000, (before, after)  # at least half of the 64 MB given back
