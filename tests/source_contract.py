"""The contract every source meets; each source's tests call :func:`check_source_contract`.

Modelled on MNE's shared ``_test_raw_reader``: one set of checks, run against the synthetic
card, the replay of a recording, array sources and (later) hardware.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from acquisition import Block, RunMetadata, Source, StreamDescription


def collect(source: Source) -> tuple[list[Block], np.ndarray]:
    with source as s:
        blocks = list(s.blocks())
    data = np.concatenate([b.data for b in blocks], axis=1) if blocks else np.zeros((0, 0))
    return blocks, data


def check_source_contract(
    make_source: Callable[..., Source],
    *,
    block_sizes: tuple[int, ...] = (1024, 333),
    expect_samples: int | None = None,
) -> np.ndarray:
    """Check ``make_source(block_size=N)``; return the concatenated samples.

    - it is a :class:`Source` and a context manager; stream and metadata are typed;
    - blocks are (n_channels, n) float32, consecutive in first_sample and sequence;
    - each block's start time is ``stream.sample_time_ns(first_sample)`` (integer ns);
    - two sources from the same factory give bit-identical samples;
    - the samples do not depend on the block size.
    """
    reference: np.ndarray | None = None
    for bs in block_sizes:
        src = make_source(block_size=bs)
        assert isinstance(src, Source)
        assert isinstance(src.stream, StreamDescription)
        assert isinstance(src.metadata, RunMetadata)
        blocks, data = collect(src)
        assert blocks, "a source must yield at least one block"
        stream = src.stream
        expected_first = 0
        for i, b in enumerate(blocks):
            assert isinstance(b, Block)
            assert b.data.dtype == np.float32
            assert b.data.shape[0] == stream.n_channels
            assert 0 < b.n_samples <= bs
            assert b.sequence == i, f"block {i} has sequence {b.sequence}"
            assert b.first_sample == expected_first
            assert b.start_time_ns == stream.sample_time_ns(b.first_sample)
            assert isinstance(b.start_time_ns, int)
            expected_first = b.end_sample
        assert np.all(np.isfinite(data))
        if expect_samples is not None:
            assert data.shape[1] == expect_samples
        if reference is None:
            reference = data
            _, again = collect(make_source(block_size=bs))
            assert np.array_equal(again.view(np.uint32), data.view(np.uint32)), "not deterministic"
        else:
            assert np.array_equal(reference.view(np.uint32), data.view(np.uint32)), (
                f"samples depend on block size ({bs})"
            )
    assert reference is not None
    return reference
