"""Compiled kernel of the predicted profiles' peak-to-peak (private; used by
:func:`wheelpoly_core.prognosis.trajectory.oor_of_offsets`).

For each row r of the factors F (R, J) and each track t, the predicted profile at the kept
angles j is p_r(j) = (Σ_n F_rn·B_n(j)) + p₀(j), the sum taken over n = 1 … J in order (one
rounding per product and per addition, whatever angles are evaluated together), and its
peak-to-peak max_j p − min_j p is wanted.  The angles are cut into segments of a few samples
around a centre c; q = Σ_n F_n·B_n is a trigonometric polynomial, so over a segment of
half-width δ (Taylor, |q''| ≤ Σ_n |F_n|·a_n·n², a_n = (2/N)|X_n| the order's amplitude):

    q(θ) ≤ q(c) + |q'(c)|·δ + ½·δ²·Σ_n |F_n| a_n n²      (and ≥ the same with minus signs)

q(c) and q'(c) at the centres come from one matrix product (any rounding: they only
bound).  A segment whose bound (plus p₀'s largest sample in it and a margin of 10⁻⁹ of the
amplitudes, far above the rounding of q, of the product and of the recurrence-built basis)
stays below the largest centre value (less the margin) cannot hold the maximum and is not
evaluated; likewise for the minimum.  The segment holding the maximum is always evaluated,
and every value compared is a sum evaluated here, so the peak-to-peak is the one of the
profile evaluated at every angle — exactly (tested against the evaluation at every angle,
and against the matrix product).

The basis B_n(j) = Re(x_n e^{inθ_j}) is made only where it is used (the centres at once, a
segment the first time it is evaluated; ≈ 2–5 % of a forecast's angles), each column by
the recurrence of :func:`wheelpoly_core.prognosis.trajectory.oor_basis`: e^{i(n+1)θ} =
e^{inθ}·e^{iθ}, re-seeded by cos and sin of (n+1)θ every ``reseed`` orders.

Tested in ``tests/core/prognosis/test_forecast_cost.py``; runs (slowly) with
``NUMBA_DISABLE_JIT=1``.  Compiled on first use (``cache=True``: a fresh process, e.g. a new
Dask worker, loads the compiled code from ``__pycache__`` in ≈ 0.1 s).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def fill_columns(out, cols, theta, xr, xi, reseed, with_derivative, deriv):  # pragma: no cover
    """Columns ``cols`` (local angle indices) of the basis into *out* (J, T·N'), track t's
    column t·N' + j (and, with *with_derivative*, the θ-derivative −n·Im(x_n e^{inθ}) into
    *deriv* (J, T·len(cols)), column t·len(cols) + i)."""
    n_ord, n_tracks = xr.shape
    n_kept = theta.size
    n_cols = cols.size
    for i in range(n_cols):
        j = cols[i]
        th = theta[j]
        c1 = np.cos(th)
        s1 = np.sin(th)
        er = c1
        ei = s1
        for k in range(n_ord):
            if k % reseed == 0:
                if k == 0:
                    er, ei = c1, s1
                else:
                    ph = (k + 1) * th
                    er, ei = np.cos(ph), np.sin(ph)
            else:
                er, ei = er * c1 - ei * s1, er * s1 + ei * c1
            for t in range(n_tracks):
                out[k, t * n_kept + j] = xr[k, t] * er - xi[k, t] * ei
                if with_derivative:
                    deriv[k, t * n_cols + i] = -(k + 1) * (xr[k, t] * ei + xi[k, t] * er)


@numba.njit(cache=True, nogil=True)
def peak_to_peak(fac, qd, basis, done, theta, xr, xi, reseed, p0, n_tracks, n_seg, centres,
                 starts, ends, delta, half_d2, maxp0, minp0, amp, amp_n2, amp_max,
                 p0_scale):  # fmt: skip  # pragma: no cover - compiled
    """Largest peak-to-peak over the tracks (µm) of each row of *fac* (R, J); NaN for a row
    with a non-finite factor.  *qd* (R, 2·T·n_seg): q and q' at the segments' centres
    (track t's at t·n_seg + g, then the derivatives; any product to ≈ 1e-13 relative: they
    only bound, every extreme comes from a column evaluated here).  *basis* (J, T·N'): the
    basis, column t·N' + j of track t, filled where ``done`` (per segment, all tracks) and
    here where needed; *theta*, *xr*, *xi*, *reseed*: :func:`fill_columns`'s.  Segments
    g = 0 … n_seg − 1: local angles ``starts[g] … ends[g] − 1``, centre ``centres[g]``;
    *delta*/*half_d2*: each segment's half-width δ [rad] and δ²/2; *maxp0*/*minp0*
    (T·n_seg): p₀'s extremes per segment; *amp*, *amp_n2* (J, T): a_n and a_n·n²;
    *amp_max* (T,); *p0_scale*: max |p₀|."""
    n_rows, n_ord = fac.shape
    n_kept = theta.size
    tg = n_tracks * n_seg
    out = np.empty(n_rows)
    acc = np.empty(n_kept)
    run = np.empty(n_seg, np.bool_)
    for r in range(n_rows):
        finite = True
        for k in range(n_ord):
            if not np.isfinite(fac[r, k]):
                finite = False
        if not finite:
            out[r] = np.nan
            continue
        worst = -np.inf
        for t in range(n_tracks):
            g0 = t * n_seg
            c0 = t * n_kept
            s1 = 0.0
            s2 = 0.0
            sf = 0.0
            for k in range(n_ord):
                af = abs(fac[r, k])
                s1 += af * amp[k, t]
                s2 += af * amp_n2[k, t]
                sf += af
            margin = 1e-9 * (s1 + sf * amp_max[t] + p0_scale)
            # lower bounds of the largest value and upper of the smallest, from the centres
            thr_hi = -np.inf
            thr_lo = np.inf
            for g in range(n_seg):
                v = qd[r, g0 + g] + p0[c0 + centres[g]]
                if v > thr_hi:
                    thr_hi = v
                if v < thr_lo:
                    thr_lo = v
            thr_hi -= margin
            thr_lo += margin
            for g in range(n_seg):
                gg = g0 + g
                q = qd[r, gg]
                slack = abs(qd[r, tg + gg]) * delta[g] + s2 * half_d2[g] + margin
                run[g] = q + slack + maxp0[gg] >= thr_hi or q - slack + minp0[gg] <= thr_lo
            hi = -np.inf
            lo = np.inf
            g = 0
            while g < n_seg:
                if not run[g]:
                    g += 1
                    continue
                h = g
                while h < n_seg and run[h]:
                    if not done[h]:
                        fill_columns(basis, np.arange(starts[h], ends[h]), theta, xr, xi,
                                     reseed, False, basis)  # fmt: skip
                        done[h] = 1
                    h += 1
                a0 = c0 + starts[g]
                m = ends[h - 1] - starts[g]
                for i in range(m):
                    acc[i] = 0.0
                for k in range(n_ord):
                    f = fac[r, k]
                    for i in range(m):
                        acc[i] += f * basis[k, a0 + i]
                for i in range(m):
                    v = acc[i] + p0[a0 + i]
                    if v > hi:
                        hi = v
                    if v < lo:
                        lo = v
                g = h
            if hi - lo > worst:
                worst = hi - lo
        out[r] = worst
    return out
