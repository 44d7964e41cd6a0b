"""The compiled kernel of :func:`processing.orders.tsa_constant_rate` (numba).

``revolution_sums`` evaluates the record's uniform cubic spline at a constant shaft rate and
sums the revolutions, without the resampled values ever being stored: the arithmetic of
:meth:`processing.orders.UniformCubicSpline.__call__` followed by ``reshape(...).sum(axis=1)``
over pieces of revolutions, term by term in the same order, so the averages are bit-identical
(``tests/test_processing_fast_paths.py`` checks it). A piece's sample indices and weights are
computed once for all channels, and no resampled values are stored: 11.5 -> 4-6 ms of CPU for
both shafts of 20 s of 4 channels at 8192 Hz (median of 7, ``tsa_constant_rate``).
Imported (and compiled, or loaded from numba's cache) on the first time-domain TSA of a process.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True, nogil=True)
def revolution_sums(
    y: NDArray[np.float64],
    m6: NDArray[np.float64],
    step: float,
    samples_per_rev: int,
    first_rev: int,
    end_rev: int,
    piece: int,
    out: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled (numba does not run the Python body)
    """Add the spline's revolutions ``first_rev .. end_rev - 1`` to ``out`` in place.

    Parameters
    ----------
    y, m6 : ndarray, shape (n_channels, n)
        The spline's samples and its second derivatives over six
        (:class:`processing.orders.UniformCubicSpline`'s ``y`` and ``m6``).
    step : float
        Samples per radian of the shaft, ``2 pi shaft_hz / fs``: point ``k`` of the
        resampled record is at ``u = 2 pi k / samples_per_rev / step`` (sample units).
    samples_per_rev : int
    first_rev, end_rev : int
        The revolutions summed.
    piece : int
        Revolutions summed together (in order) before they are added to ``out``, as the
        numpy implementation evaluates them.
    out : ndarray, shape (n_channels, samples_per_rev)
        The sums, updated.
    """
    n_channels, n = y.shape
    p = samples_per_rev
    m = piece * p
    idx = np.empty(m, dtype=np.int64)
    ws = np.empty((4, m))  # the weights of y_i, y_i+1, m6_i, m6_i+1 at each point
    tmp = np.empty(p)
    two_pi = 2 * np.pi
    for a in range(first_rev, end_rev, piece):
        b = min(a + piece, end_rev)
        for q in range((b - a) * p):
            u = two_pi * (a * p + q) / p / step
            i = min(max(math.floor(u), 0), n - 2)
            s = u - i
            w = 1.0 - s
            idx[q] = i
            ws[0, q] = w
            ws[1, q] = s
            ws[2, q] = w * w * w - w
            ws[3, q] = s * s * s - s
        for c in range(n_channels):
            yc, mc = y[c], m6[c]
            for r in range(b - a):  # revolution a first, the others added in order
                for j in range(p):
                    q = r * p + j
                    i = idx[q]
                    v = yc[i] * ws[0, q]
                    v += yc[i + 1] * ws[1, q]
                    v += mc[i] * ws[2, q]
                    v += mc[i + 1] * ws[3, q]
                    if r == 0:
                        tmp[j] = v
                    else:
                        tmp[j] += v
            for j in range(p):
                out[c, j] += tmp[j]
