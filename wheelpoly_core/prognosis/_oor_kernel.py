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
def _column(e_r, e_i, th, n_ord, reseed):  # pragma: no cover - compiled
    """e^{inθ} for n = 1 … n_ord at one angle θ into *e_r*, *e_i* (the recurrence)."""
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
        e_r[k] = er
        e_i[k] = ei


@numba.njit(cache=True, nogil=True)
def fill_segment(blocks, g, n_seg, starts, ends, theta, xr, xi, reseed):  # pragma: no cover
    """Segment g of every track into *blocks* (T·n_seg, J, s): ``blocks[t·n_seg + g, n, i]``
    = B_n at local angle ``starts[g] + i`` of track t."""
    n_ord, n_tracks = xr.shape
    e_r = np.empty(n_ord)
    e_i = np.empty(n_ord)
    for i in range(ends[g] - starts[g]):
        _column(e_r, e_i, theta[starts[g] + i], n_ord, reseed)
        for t in range(n_tracks):
            for k in range(n_ord):
                blocks[t * n_seg + g, k, i] = xr[k, t] * e_r[k] - xi[k, t] * e_i[k]


@numba.njit(cache=True, nogil=True)
def centre_rows(centres, theta, xr, xi, reseed):  # pragma: no cover - compiled
    """(J, 2·T·G): B_n at the G centres of each track (column t·G + g), then its
    θ-derivative −n·Im(x_n e^{inθ}) (column T·G + t·G + g)."""
    n_ord, n_tracks = xr.shape
    n_c = centres.size
    out = np.empty((n_ord, 2 * n_tracks * n_c))
    e_r = np.empty(n_ord)
    e_i = np.empty(n_ord)
    for g in range(n_c):
        _column(e_r, e_i, theta[centres[g]], n_ord, reseed)
        for t in range(n_tracks):
            for k in range(n_ord):
                out[k, t * n_c + g] = xr[k, t] * e_r[k] - xi[k, t] * e_i[k]
                d = xr[k, t] * e_i[k] + xi[k, t] * e_r[k]
                out[k, (n_tracks + t) * n_c + g] = -(k + 1) * d
    return out


@numba.njit(cache=True, nogil=True)
def peak_to_peak(fac, qd, blocks, done, theta, xr, xi, reseed, p0, n_tracks, n_seg, centres,
                 starts, ends, delta, half_d2, maxp0, minp0, amp, amp_n2, amp_max,
                 p0_scale):  # fmt: skip  # pragma: no cover - compiled
    """Largest peak-to-peak over the tracks (µm) of each row of *fac* (R, J); NaN for a row
    with a non-finite factor.  *qd* (R, 2·T·n_seg): q and q' at the segments' centres
    (:func:`centre_rows`' columns; any product to ≈ 1e-13 relative: they only bound, every
    extreme comes from a sum evaluated here).  *blocks* (T·n_seg, J, s): the basis segment
    by segment (:func:`fill_segment`), filled where ``done`` (per segment, all tracks) and
    here where needed; *theta*, *xr*, *xi*, *reseed*: its inputs.  Segments
    g = 0 … n_seg − 1: local angles ``starts[g] … ends[g] − 1``, centre ``centres[g]``;
    *delta*/*half_d2*: each segment's half-width δ [rad] and δ²/2; *maxp0*/*minp0*
    (T·n_seg): p₀'s extremes per segment; *amp*, *amp_n2* (J, T): a_n and a_n·n²;
    *amp_max* (T,); *p0_scale*: max |p₀|."""
    n_rows, n_ord = fac.shape
    n_kept = theta.size
    tg = n_tracks * n_seg
    out = np.empty(n_rows)
    acc = np.empty(blocks.shape[2])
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
            hi = -np.inf
            lo = np.inf
            for g in range(n_seg):
                gg = g0 + g
                q = qd[r, gg]
                slack = abs(qd[r, tg + gg]) * delta[g] + s2 * half_d2[g] + margin
                if q + slack + maxp0[gg] < max(thr_hi, hi) and q - slack + minp0[gg] > min(
                    thr_lo, lo
                ):
                    continue  # neither extreme can be in this segment
                if not done[g]:
                    fill_segment(blocks, g, n_seg, starts, ends, theta, xr, xi, reseed)
                    done[g] = 1
                m = ends[g] - starts[g]
                for i in range(m):
                    acc[i] = 0.0
                for k in range(n_ord):
                    f = fac[r, k]
                    for i in range(m):
                        acc[i] += f * blocks[gg, k, i]
                a0 = c0 + starts[g]
                for i in range(m):
                    v = acc[i] + p0[a0 + i]
                    if v > hi:
                        hi = v
                    if v < lo:
                        lo = v
            if hi - lo > worst:
                worst = hi - lo
        out[r] = worst
    return out
