"""The compiled kernel of :meth:`processing.metrics.MomentAccumulator.update` (numba).

``block_moments`` gives a block's mean and central moment sums 2..4 per channel in two passes
over the samples (the mean, then the powers of the deviations) with no temporary arrays; the
numpy form made the deviations, their squares and two ``einsum`` products, six passes over
float64 copies of the block: 8 -> 3 ms per minute of 4 channels (acceleration, velocity and
displacement). The sums run in chunks of 1024 samples added to a running total, so rounding
grows with ``1024 + n / 1024`` rather than ``n`` (numpy's pairwise sums: ``log n``); the
results agree with numpy's to ~1e-15 relative (``tests/test_processing_metrics.py``).
Imported (and compiled, or loaded from numba's cache) on the first update of a process.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

CHUNK = 1024


@njit(cache=True, nogil=True)
def block_moments(
    x: NDArray[np.floating], higher: bool, out: NDArray[np.float64]
) -> None:  # pragma: no cover - compiled (numba does not run the Python body)
    """``out[:, c] = (mean, m2, m3, m4)`` of row ``c`` of ``x`` ``(n_channels, n)``, n > 0.

    ``m_k`` is the sum of the k-th powers of the deviations from the block's mean. With
    ``higher`` False, ``m3 = m4 = 0`` and ``m2 = max(sum x^2 - n mean^2, 0)`` from one pass
    (fine for zero-mean signals such as high-passed velocity).
    """
    n_channels, n = x.shape
    for c in range(n_channels):
        total = 0.0
        total2 = 0.0
        for a in range(0, n, CHUNK):
            s = 0.0
            s2 = 0.0
            for k in range(a, min(a + CHUNK, n)):
                v = 1.0 * x[c, k]
                s += v
                s2 += v * v
            total += s
            total2 += s2
        mean = total / n
        out[0, c] = mean
        if not higher:
            out[1, c] = max(total2 - n * mean * mean, 0.0)
            out[2, c] = 0.0
            out[3, c] = 0.0
            continue
        m2 = 0.0
        m3 = 0.0
        m4 = 0.0
        for a in range(0, n, CHUNK):
            p2 = 0.0
            p3 = 0.0
            p4 = 0.0
            for k in range(a, min(a + CHUNK, n)):
                d = x[c, k] - mean
                d2 = d * d
                p2 += d2
                p3 += d2 * d
                p4 += d2 * d2
            m2 += p2
            m3 += p3
            m4 += p4
        out[1, c] = m2
        out[2, c] = m3
        out[3, c] = m4
