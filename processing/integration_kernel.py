"""The compiled kernel of :class:`processing.integration.TimeIntegrator` (numba).

``integrate_pair`` runs the velocity cascade and, sample by sample, the displacement cascade
on its output: the same arithmetic, in the same order, as two ``scipy.signal.sosfilt`` calls
(scipy's direct form II transposed, ``_sosfilt.pyx``), so the results are bit-identical
(``tests/test_integration.py`` checks it), but one pass over the data with the channels'
independent recursions interleaved: 2.3x less CPU than the two ``sosfilt`` calls here
(22 against 51 ms per minute of 4 channels at 8192 Hz). ``integrate_pair3`` is the same for
the analysis' cascade of three sections (trapezoid + order-4 high-pass), with the six filter
states of each stage held in registers: 1.5x less again (18 against 28 ms on the same
machine, `tests/test_processing_integration.py` holds both to ``sosfilt``). Imported (and
compiled, or loaded from numba's cache) on the first integration of a process.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True, nogil=True)
def integrate_pair(
    sos: NDArray[np.float64],
    x: NDArray[np.floating],
    zi_v: NDArray[np.float64],
    zi_d: NDArray[np.float64],
    v: NDArray[np.float64],
    d: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled (numba does not run the Python body)
    """``v = sosfilt(sos, x, zi=zi_v)``, ``d = sosfilt(sos, v, zi=zi_d)`` in place.

    Parameters
    ----------
    sos : ndarray, shape (n_sections, 6)
        Second-order sections (``a0 == 1``).
    x : ndarray, shape (n_channels, n)
        Input (float32 or float64; each sample is widened to float64 exactly).
    zi_v, zi_d : ndarray, shape (n_sections, n_channels, 2)
        Filter states (``sosfilt``'s ``zi`` layout), updated in place.
    v, d : ndarray, shape (n_channels, n)
        Outputs (float64), written.
    """
    n_channels, n = x.shape
    n_sections = sos.shape[0]
    for k in range(n):
        for c in range(n_channels):
            x_cur = 1.0 * x[c, k]
            for s in range(n_sections):
                x_new = sos[s, 0] * x_cur + zi_v[s, c, 0]
                zi_v[s, c, 0] = sos[s, 1] * x_cur - sos[s, 4] * x_new + zi_v[s, c, 1]
                zi_v[s, c, 1] = sos[s, 2] * x_cur - sos[s, 5] * x_new
                x_cur = x_new
            v[c, k] = x_cur
            for s in range(n_sections):
                x_new = sos[s, 0] * x_cur + zi_d[s, c, 0]
                zi_d[s, c, 0] = sos[s, 1] * x_cur - sos[s, 4] * x_new + zi_d[s, c, 1]
                zi_d[s, c, 1] = sos[s, 2] * x_cur - sos[s, 5] * x_new
                x_cur = x_new
            d[c, k] = x_cur


@njit(inline="always")
def _section(
    b0: float, b1: float, b2: float, a1: float, a2: float, x: float, z0: float, z1: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """One second-order section of ``sosfilt`` (``a0 == 1``): ``(y, z0', z1')``."""
    y = b0 * x + z0
    return y, b1 * x - a1 * y + z1, b2 * x - a2 * y


@njit(inline="always")
def _states(
    zi: NDArray[np.float64], c: int
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """Channel ``c``'s six states of a three-section cascade (``sosfilt``'s ``zi`` layout)."""
    return zi[0, c, 0], zi[0, c, 1], zi[1, c, 0], zi[1, c, 1], zi[2, c, 0], zi[2, c, 1]


@njit(inline="always")
def _put_states(
    zi: NDArray[np.float64], c: int, a: float, b: float, e: float, f: float, g: float, h: float
) -> None:  # pragma: no cover - compiled
    """Store channel ``c``'s six states (the inverse of :func:`_states`)."""
    zi[0, c, 0], zi[0, c, 1], zi[1, c, 0], zi[1, c, 1], zi[2, c, 0], zi[2, c, 1] = a, b, e, f, g, h


@njit(cache=True, nogil=True)
def integrate_pair3(
    sos: NDArray[np.float64],
    x: NDArray[np.floating],
    zi_v: NDArray[np.float64],
    zi_d: NDArray[np.float64],
    v: NDArray[np.float64],
    d: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled (numba does not run the Python body)
    """:func:`integrate_pair` for exactly three sections (``sos.shape == (3, 6)``).

    Channel by channel, the twelve states in local variables (registers) for the block; each
    section's arithmetic is ``sosfilt``'s, in its order, so the results are bit-identical.
    """
    n_channels, n = x.shape
    s0, s1, s2 = sos[0], sos[1], sos[2]
    for c in range(n_channels):
        p0, q0, p1, q1, p2, q2 = _states(zi_v, c)
        r0, t0, r1, t1, r2, t2 = _states(zi_d, c)
        for k in range(n):
            y = 1.0 * x[c, k]
            y, p0, q0 = _section(s0[0], s0[1], s0[2], s0[4], s0[5], y, p0, q0)
            y, p1, q1 = _section(s1[0], s1[1], s1[2], s1[4], s1[5], y, p1, q1)
            y, p2, q2 = _section(s2[0], s2[1], s2[2], s2[4], s2[5], y, p2, q2)
            v[c, k] = y
            y, r0, t0 = _section(s0[0], s0[1], s0[2], s0[4], s0[5], y, r0, t0)
            y, r1, t1 = _section(s1[0], s1[1], s1[2], s1[4], s1[5], y, r1, t1)
            y, r2, t2 = _section(s2[0], s2[1], s2[2], s2[4], s2[5], y, r2, t2)
            d[c, k] = y
        _put_states(zi_v, c, p0, q0, p1, q1, p2, q2)
        _put_states(zi_d, c, r0, t0, r1, t1, r2, t2)


CHUNK = 1024  # processing.moments_kernel's: the sums below round the same way


@njit(cache=True, nogil=True)
def integrate_pair3_sums(
    sos: NDArray[np.float64],
    x: NDArray[np.floating],
    zi_v: NDArray[np.float64],
    zi_d: NDArray[np.float64],
    skip: int,
    out: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled (numba does not run the Python body)
    """:func:`integrate_pair3` keeping only what the analysis reads of velocity/displacement.

    For the samples from ``skip`` on, ``out[q, :, c]`` is (sum, sum of squares, min, max) of
    quantity ``q`` (0 velocity, 1 displacement) of channel ``c``, summed as
    :func:`processing.moments_kernel.block_moments` sums the stored slice (chunks of
    :data:`CHUNK` from ``skip``, in order): the same doubles, without writing and reading
    back two float64 arrays of the block.
    """
    n_channels, n = x.shape
    s0, s1, s2 = sos[0], sos[1], sos[2]
    for c in range(n_channels):
        p0, q0, p1, q1, p2, q2 = _states(zi_v, c)
        r0, t0, r1, t1, r2, t2 = _states(zi_d, c)
        tv = tv2 = td = td2 = 0.0  # running totals
        sv = sv2 = sd = sd2 = 0.0  # the chunk's sums
        lov = lod = np.inf
        hiv = hid = -np.inf
        for k in range(n):
            y = 1.0 * x[c, k]
            y, p0, q0 = _section(s0[0], s0[1], s0[2], s0[4], s0[5], y, p0, q0)
            y, p1, q1 = _section(s1[0], s1[1], s1[2], s1[4], s1[5], y, p1, q1)
            y, p2, q2 = _section(s2[0], s2[1], s2[2], s2[4], s2[5], y, p2, q2)
            v = y
            y, r0, t0 = _section(s0[0], s0[1], s0[2], s0[4], s0[5], y, r0, t0)
            y, r1, t1 = _section(s1[0], s1[1], s1[2], s1[4], s1[5], y, r1, t1)
            y, r2, t2 = _section(s2[0], s2[1], s2[2], s2[4], s2[5], y, r2, t2)
            if k < skip:
                continue
            j = k - skip
            if j > 0 and j % CHUNK == 0:
                tv += sv
                tv2 += sv2
                td += sd
                td2 += sd2
                sv = sv2 = sd = sd2 = 0.0
            sv += v
            sv2 += v * v
            sd += y
            sd2 += y * y
            lov = min(lov, v)
            hiv = max(hiv, v)
            lod = min(lod, y)
            hid = max(hid, y)
        out[0, 0, c], out[0, 1, c], out[0, 2, c], out[0, 3, c] = tv + sv, tv2 + sv2, lov, hiv
        out[1, 0, c], out[1, 1, c], out[1, 2, c], out[1, 3, c] = td + sd, td2 + sd2, lod, hid
        _put_states(zi_v, c, p0, q0, p1, q1, p2, q2)
        _put_states(zi_d, c, r0, t0, r1, t1, r2, t2)
