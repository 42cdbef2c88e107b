"""Compiled kernel of the order tracking (private; validated by :mod:`wheelpoly_core.axlebox`).

Tested against the numpy formulation (``numpy.interp`` for the sample index, then
:func:`wheelpoly_core.axlebox.resample_at`) in ``tests/core/test_axlebox.py``; runs (slowly)
with ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def angle_resample(x, theta, m, n_out):  # pragma: no cover - compiled
    """x at the angles k/m (k = 0 … n_out−1) [revolutions], θ(t) strictly increasing.

    One merge-like pass: the sample index u of each angle by linear interpolation of θ, then
    the curvature-corrected linear interpolation of ``resample_at``:
    y = (1−f)x_i + f x_{i+1} − ½f(1−f)[(1−f)M_i + f M_{i+1}], M_i = x_{i−1} − 2x_i + x_{i+1}
    (M_0 = M_1, M_{n−1} = M_{n−2}).  Requires len(x) ≥ 3 and n_out/m ≤ θ[-1].
    """
    n = x.size
    out = np.empty(n_out)
    i = 0
    inv_m = 1.0 / m
    for k in range(n_out):
        phi = k * inv_m
        while i < n - 2 and theta[i + 1] <= phi:
            i += 1
        d = theta[i + 1] - theta[i]
        u = i + (phi - theta[i]) / d
        if u > n - 1:
            u = n - 1.0
        j = int(np.floor(u))
        if j > n - 2:
            j = n - 2
        f = u - j
        x0 = x[j]
        x1 = x[j + 1]
        jm = j if j >= 1 else 1  # M_0 = M_1
        m0 = x[jm - 1] - 2.0 * x[jm] + x[jm + 1]
        jp = j + 1 if j + 1 <= n - 2 else n - 2  # M_{n−1} = M_{n−2}
        m1 = x[jp - 1] - 2.0 * x[jp] + x[jp + 1]
        g = 1.0 - f
        out[k] = g * x0 + f * x1 - 0.5 * f * g * (g * m0 + f * m1)
    return out
