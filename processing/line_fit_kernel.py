"""The compiled frequency search of :func:`processing.mesh.fit_line` (numba).

``fit_line`` minimises, over the line's centre ``c`` (bins), the least-squares misfit of the
window's kernel to the power in the main-lobe bins around ``c``. scipy's bounded Brent search
(``minimize_scalar(method="bounded")``) ran that in Python, with a dozen small numpy calls per
evaluation (the shifted Dirichlet kernels of :func:`processing.spectra.window_kernel` and the
sums of ``processing.mesh._ls_amplitude2``): ~1.4 ms per line, 17 lines per analysed
recording, 8-9 % of the analysis. :func:`bounded_centre` is the same search — scipy's
algorithm statement by statement, the same steps, tolerances and evaluation count — on the
same arithmetic in scalar loops (the complex exponentials as a cosine and a sine): ~0.09 ms
per line.

The kernel's sines and cosines come from the C library here and from numpy's vectorised loops
there, which may differ in the last bit; so may the search's path where two misfits tie to
rounding. The centres agree to ~1e-13 bin, far inside the search tolerance (``xatol``, 1e-5
bin); :func:`processing.mesh.fit_line` then evaluates the fit at the centre found with the
numpy functions, as before (``tests/test_processing_fast_paths.py`` compares the searches).
Imported (and compiled, or loaded from numba's cache) on the first line fit of a process.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True, nogil=True)
def _misfit(
    power: NDArray[np.float64],
    coeffs: NDArray[np.float64],
    n: int,
    half: int,
    noise: float,
    c: float,
    scratch: NDArray[np.float64],
) -> float:  # pragma: no cover - compiled
    """``processing.mesh._ls_amplitude2``'s residual at centre ``c`` (bins).

    The kernel is :func:`processing.spectra.window_kernel`'s sum of shifted Dirichlet kernels
    ``D(v) = exp(-j pi v (n - 1) / n) sin(pi v) / sin(pi v / n)`` in its order (shift 0, then
    -k and +k together), in real arithmetic. ``scratch`` ``(2, 2 half + 1)`` holds the bins'
    squared kernels and excess powers (no allocation per evaluation).
    """
    n_bins = power.shape[0]
    k0 = round(c)
    m = coeffs.shape[0]
    s_ek = 0.0  # sum excess * k^2
    s_k4 = 0.0  # sum k^4
    n_fit = 0
    for b in range(k0 - half, k0 + half + 1):
        if b < 0 or b >= n_bins:
            continue
        u = b - c
        re = im = 0.0
        for k in range(m):
            pr = pi = 0.0  # D(u - k) + D(u + k), or D(u) for k = 0
            for v in (u - k, u + k):
                s_small = math.sin(math.pi * v / n)
                ratio = float(n) if abs(s_small) < 1e-14 else math.sin(math.pi * v) / s_small
                phase = -(math.pi * v * (n - 1) / n)
                pr += math.cos(phase) * ratio
                pi += math.sin(phase) * ratio
                if k == 0:
                    break
            if k == 0:
                re, im = coeffs[0] * pr, coeffs[0] * pi
            else:
                f = (coeffs[k] if k % 2 == 0 else -coeffs[k]) / 2.0
                re, im = re + f * pr, im + f * pi
        kern = math.hypot(re, im) / (n * coeffs[0])
        k2 = kern * kern
        e = power[b] - noise
        scratch[0, n_fit] = k2
        scratch[1, n_fit] = e
        s_ek += e * k2
        s_k4 += k2 * k2
        n_fit += 1
    a2 = max(s_ek / max(s_k4, 1e-300), 0.0)
    res = 0.0
    for j in range(n_fit):
        r = scratch[1, j] - a2 * scratch[0, j]
        res += r * r
    return res


@njit(cache=True, nogil=True)
def bounded_centre(
    power: NDArray[np.float64],
    coeffs: NDArray[np.float64],
    n: int,
    half: int,
    noise: float,
    lo: float,
    hi: float,
    xatol: float,
    scratch: NDArray[np.float64],
) -> float:  # pragma: no cover - compiled
    """The centre (bins) in ``[lo, hi]`` minimising the kernel misfit: scipy's bounded Brent.

    ``scipy.optimize._optimize._minimize_scalar_bounded`` with ``maxiter=500``, line by line;
    ``scratch`` as :func:`_misfit`'s.
    """
    maxfun = 500
    sqrt_eps = math.sqrt(2.2e-16)
    golden_mean = 0.5 * (3.0 - math.sqrt(5.0))
    a, b = lo, hi
    fulc = a + golden_mean * (b - a)
    nfc, xf = fulc, fulc
    rat = e = 0.0
    x = xf
    fx = _misfit(power, coeffs, n, half, noise, x, scratch)
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = sqrt_eps * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        if abs(e) > tol1:  # parabolic fit
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = rat
            if (abs(p) < abs(0.5 * q * r)) and (p > q * (a - xf)) and (p < q * (b - xf)):
                rat = (p + 0.0) / q
                x = xf + rat
                if ((x - a) < tol2) or ((b - x) < tol2):
                    si = 1.0 if xm - xf >= 0 else -1.0  # np.sign(d) + (d == 0)
                    rat = tol1 * si
            else:
                golden = True
        if golden:
            e = a - xf if xf >= xm else b - xf
            rat = golden_mean * e
        si = 1.0 if rat >= 0 else -1.0
        x = xf + si * max(abs(rat), tol1)
        fu = _misfit(power, coeffs, n, half, noise, x, scratch)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if (fu <= fnfc) or (nfc == xf):
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif fu <= ffulc or fulc in (xf, nfc):
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = sqrt_eps * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxfun:
            break
    return xf
