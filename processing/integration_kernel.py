"""The compiled kernel of :class:`processing.integration.TimeIntegrator` (numba).

``integrate_pair`` runs the velocity cascade and, sample by sample, the displacement cascade
on its output: the same arithmetic, in the same order, as two ``scipy.signal.sosfilt`` calls
(scipy's direct form II transposed, ``_sosfilt.pyx``), so the results are bit-identical
(``tests/test_integration.py`` checks it), but one pass over the data with the channels'
independent recursions interleaved: 2.3x less CPU than the two ``sosfilt`` calls here
(22 against 51 ms per minute of 4 channels at 8192 Hz). ``integrate_pair3`` is the same for
the analysis' cascade of three sections (trapezoid + order-4 high-pass), with the six filter
states of each stage held in registers: 1.5x less again (18 against 28 ms on the same
machine, `tests/test_processing_integration.py` holds both to ``sosfilt``).
``integrate_pair3_sums`` keeps only the power sums the analysis reads, and
``integrate_pair3_sums4`` does that for four channels side by side, compiled with LLVM's SLP
vectorizer so that the four recursions share vector registers: 3x less CPU again (5.4 against
15-19 ms per minute of 4 channels, the float32 samples widened first), the same doubles.
Imported (and compiled, or loaded from numba's cache) on the first integration of a process.
"""

from __future__ import annotations

from collections.abc import Callable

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


@njit(cache=True, nogil=True)
def _cascade(
    sos: NDArray[np.float64],
    x: float,
    p0: float,
    q0: float,
    p1: float,
    q1: float,
    p2: float,
    q2: float,
) -> tuple[float, float, float, float, float, float, float]:  # pragma: no cover - compiled
    """The three sections of ``sos`` on one sample: ``(y, six states')``."""
    y, p0, q0 = _section(sos[0, 0], sos[0, 1], sos[0, 2], sos[0, 4], sos[0, 5], x, p0, q0)
    y, p1, q1 = _section(sos[1, 0], sos[1, 1], sos[1, 2], sos[1, 4], sos[1, 5], y, p1, q1)
    y, p2, q2 = _section(sos[2, 0], sos[2, 1], sos[2, 2], sos[2, 4], sos[2, 5], y, p2, q2)
    return y, p0, q0, p1, q1, p2, q2


LANES = 4  # channels integrated side by side by integrate_pair3_sums4


@njit(cache=True, nogil=True)
def integrate_pair3_sums4(
    sos: NDArray[np.float64],
    x0: NDArray[np.floating],
    x1: NDArray[np.floating],
    x2: NDArray[np.floating],
    x3: NDArray[np.floating],
    z: NDArray[np.float64],
    skip: int,
    out: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled (numba does not run the Python body)
    """:func:`integrate_pair3_sums` of four channels side by side (the same doubles).

    ``x0..x3`` are the four channels' samples (1-D, the same length); ``z[q, j, lane]`` their
    states (``q`` 0 velocity, 1 displacement; ``j = 2 s + i`` for ``zi[s, c, i]``), updated;
    ``out[q, :, lane]`` as :func:`integrate_pair3_sums`'s ``out[q, :, c]``. The four
    recursions are independent and written out one beside the other, with the chunked sums
    in straight loops, so that LLVM's SLP vectorizer packs them into vector registers when
    the kernel is compiled with it (:func:`sums4_kernel`): about 3x less CPU than the
    channel-by-channel kernel (4.8 against 15 ms per minute of 4 channels at 8192 Hz), each
    channel's arithmetic unchanged (no reassociation, no fused multiply-adds), so the results
    are bit-identical (tests).
    """
    n = x0.shape[0]
    a0, a1, a2, a3, a4, a5 = z[0, 0, 0], z[0, 1, 0], z[0, 2, 0], z[0, 3, 0], z[0, 4, 0], z[0, 5, 0]
    b0, b1, b2, b3, b4, b5 = z[0, 0, 1], z[0, 1, 1], z[0, 2, 1], z[0, 3, 1], z[0, 4, 1], z[0, 5, 1]
    c0, c1, c2, c3, c4, c5 = z[0, 0, 2], z[0, 1, 2], z[0, 2, 2], z[0, 3, 2], z[0, 4, 2], z[0, 5, 2]
    d0, d1, d2, d3, d4, d5 = z[0, 0, 3], z[0, 1, 3], z[0, 2, 3], z[0, 3, 3], z[0, 4, 3], z[0, 5, 3]
    e0, e1, e2, e3, e4, e5 = z[1, 0, 0], z[1, 1, 0], z[1, 2, 0], z[1, 3, 0], z[1, 4, 0], z[1, 5, 0]
    f0, f1, f2, f3, f4, f5 = z[1, 0, 1], z[1, 1, 1], z[1, 2, 1], z[1, 3, 1], z[1, 4, 1], z[1, 5, 1]
    g0, g1, g2, g3, g4, g5 = z[1, 0, 2], z[1, 1, 2], z[1, 2, 2], z[1, 3, 2], z[1, 4, 2], z[1, 5, 2]
    h0, h1, h2, h3, h4, h5 = z[1, 0, 3], z[1, 1, 3], z[1, 2, 3], z[1, 3, 3], z[1, 4, 3], z[1, 5, 3]
    # per lane: the chunk's sums (s*), the running totals (t*), min (l*) and max (h*)
    sva = svb = svc = svd = s2va = s2vb = s2vc = s2vd = 0.0
    sda = sdb = sdc = sdd = s2da = s2db = s2dc = s2dd = 0.0
    tva = tvb = tvc = tvd = t2va = t2vb = t2vc = t2vd = 0.0
    tda = tdb = tdc = tdd = t2da = t2db = t2dc = t2dd = 0.0
    lva = lvb = lvc = lvd = lda = ldb = ldc = ldd = np.inf
    hva = hvb = hvc = hvd = hda = hdb = hdc = hdd = -np.inf
    k = 0
    while k < n:
        summing = k >= skip
        if not summing:
            stop = min(skip, n)
        else:
            stop = min(n, k + CHUNK)
            if k > skip:  # a new chunk: the last one's sums join the totals
                tva += sva
                tvb += svb
                tvc += svc
                tvd += svd
                t2va += s2va
                t2vb += s2vb
                t2vc += s2vc
                t2vd += s2vd
                tda += sda
                tdb += sdb
                tdc += sdc
                tdd += sdd
                t2da += s2da
                t2db += s2db
                t2dc += s2dc
                t2dd += s2dd
                sva = svb = svc = svd = s2va = s2vb = s2vc = s2vd = 0.0
                sda = sdb = sdc = sdd = s2da = s2db = s2dc = s2dd = 0.0
        for i in range(k, stop):
            va, a0, a1, a2, a3, a4, a5 = _cascade(sos, 1.0 * x0[i], a0, a1, a2, a3, a4, a5)
            vb, b0, b1, b2, b3, b4, b5 = _cascade(sos, 1.0 * x1[i], b0, b1, b2, b3, b4, b5)
            vc, c0, c1, c2, c3, c4, c5 = _cascade(sos, 1.0 * x2[i], c0, c1, c2, c3, c4, c5)
            vd, d0, d1, d2, d3, d4, d5 = _cascade(sos, 1.0 * x3[i], d0, d1, d2, d3, d4, d5)
            da, e0, e1, e2, e3, e4, e5 = _cascade(sos, va, e0, e1, e2, e3, e4, e5)
            db, f0, f1, f2, f3, f4, f5 = _cascade(sos, vb, f0, f1, f2, f3, f4, f5)
            dc, g0, g1, g2, g3, g4, g5 = _cascade(sos, vc, g0, g1, g2, g3, g4, g5)
            dd, h0, h1, h2, h3, h4, h5 = _cascade(sos, vd, h0, h1, h2, h3, h4, h5)
            if summing:
                sva += va
                svb += vb
                svc += vc
                svd += vd
                s2va += va * va
                s2vb += vb * vb
                s2vc += vc * vc
                s2vd += vd * vd
                sda += da
                sdb += db
                sdc += dc
                sdd += dd
                s2da += da * da
                s2db += db * db
                s2dc += dc * dc
                s2dd += dd * dd
                lva, lvb, lvc, lvd = min(lva, va), min(lvb, vb), min(lvc, vc), min(lvd, vd)
                hva, hvb, hvc, hvd = max(hva, va), max(hvb, vb), max(hvc, vc), max(hvd, vd)
                lda, ldb, ldc, ldd = min(lda, da), min(ldb, db), min(ldc, dc), min(ldd, dd)
                hda, hdb, hdc, hdd = max(hda, da), max(hdb, db), max(hdc, dc), max(hdd, dd)
        k = stop
    out[0, 0, 0], out[0, 0, 1], out[0, 0, 2], out[0, 0, 3] = (
        tva + sva,
        tvb + svb,
        tvc + svc,
        tvd + svd,
    )
    out[0, 1, 0], out[0, 1, 1] = t2va + s2va, t2vb + s2vb
    out[0, 1, 2], out[0, 1, 3] = t2vc + s2vc, t2vd + s2vd
    out[0, 2, 0], out[0, 2, 1], out[0, 2, 2], out[0, 2, 3] = lva, lvb, lvc, lvd
    out[0, 3, 0], out[0, 3, 1], out[0, 3, 2], out[0, 3, 3] = hva, hvb, hvc, hvd
    out[1, 0, 0], out[1, 0, 1], out[1, 0, 2], out[1, 0, 3] = (
        tda + sda,
        tdb + sdb,
        tdc + sdc,
        tdd + sdd,
    )
    out[1, 1, 0], out[1, 1, 1] = t2da + s2da, t2db + s2db
    out[1, 1, 2], out[1, 1, 3] = t2dc + s2dc, t2dd + s2dd
    out[1, 2, 0], out[1, 2, 1], out[1, 2, 2], out[1, 2, 3] = lda, ldb, ldc, ldd
    out[1, 3, 0], out[1, 3, 1], out[1, 3, 2], out[1, 3, 3] = hda, hdb, hdc, hdd
    z[0, 0, 0], z[0, 1, 0], z[0, 2, 0], z[0, 3, 0], z[0, 4, 0], z[0, 5, 0] = a0, a1, a2, a3, a4, a5
    z[0, 0, 1], z[0, 1, 1], z[0, 2, 1], z[0, 3, 1], z[0, 4, 1], z[0, 5, 1] = b0, b1, b2, b3, b4, b5
    z[0, 0, 2], z[0, 1, 2], z[0, 2, 2], z[0, 3, 2], z[0, 4, 2], z[0, 5, 2] = c0, c1, c2, c3, c4, c5
    z[0, 0, 3], z[0, 1, 3], z[0, 2, 3], z[0, 3, 3], z[0, 4, 3], z[0, 5, 3] = d0, d1, d2, d3, d4, d5
    z[1, 0, 0], z[1, 1, 0], z[1, 2, 0], z[1, 3, 0], z[1, 4, 0], z[1, 5, 0] = e0, e1, e2, e3, e4, e5
    z[1, 0, 1], z[1, 1, 1], z[1, 2, 1], z[1, 3, 1], z[1, 4, 1], z[1, 5, 1] = f0, f1, f2, f3, f4, f5
    z[1, 0, 2], z[1, 1, 2], z[1, 2, 2], z[1, 3, 2], z[1, 4, 2], z[1, 5, 2] = g0, g1, g2, g3, g4, g5
    z[1, 0, 3], z[1, 1, 3], z[1, 2, 3], z[1, 3, 3], z[1, 4, 3], z[1, 5, 3] = h0, h1, h2, h3, h4, h5


def sums4_kernel() -> Callable[..., None] | None:
    """:func:`integrate_pair3_sums4` for float64 samples, compiled with SLP vectorization.

    numba compiles without LLVM's SLP vectorizer by default (numba#8705: a miscompilation it
    once caused); it is switched on for this kernel only, under numba's compiler lock, while
    its one signature is compiled (or loaded from numba's cache, where it then stays; 1.8 s
    the first time). One signature: float32 samples are widened first (exactly), which costs
    less than a second compilation on a first run. The kernel is held bit for bit to
    :func:`integrate_pair3_sums` and to ``sosfilt`` by the tests. None where numba has no
    such switch (then the channel-by-channel kernel serves).
    """
    if _SUMS4:
        return _SUMS4[0]
    from numba import types
    from numba.core import config
    from numba.core.compiler_lock import global_compiler_lock

    with global_compiler_lock:
        if _SUMS4:
            return _SUMS4[0]
        if not hasattr(config, "SLP_VECTORIZE") or not hasattr(integrate_pair3_sums4, "compile"):
            _SUMS4.append(None)  # an older numba, or NUMBA_DISABLE_JIT (plain Python)
            return None
        row = types.Array(types.float64, 1, "C")
        a3 = types.Array(types.float64, 3, "C")
        sig = (types.Array(types.float64, 2, "C"), row, row, row, row, a3, types.int64, a3)
        old = config.SLP_VECTORIZE
        config.SLP_VECTORIZE = 1
        try:
            integrate_pair3_sums4.compile(sig)
        finally:
            config.SLP_VECTORIZE = old
        _SUMS4.append(integrate_pair3_sums4)
    return integrate_pair3_sums4


_SUMS4: list[Callable[..., None] | None] = []  # the compiled kernel, once looked for
