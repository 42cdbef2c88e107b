"""Compiled kernels of :mod:`wheelpoly_core.wear` (private; validated by the public wrappers
:func:`wheelpoly_core.wear.archard.distribute_on_grid` and
:func:`wheelpoly_core.wear.history.wear_from_history`).

The FASTSIM marching here is the same algorithm as :func:`wheelpoly_core.wear.fastsim.fastsim`
(cell-centred, three flexibilities for tractions and slip, slip-onset frictional work, last half
step to the trailing edge, parabolic bound; see that module), written per cell, with
the Archard wear of :mod:`wheelpoly_core.wear.archard` folded into the same loop. The
plain-numpy reference it is tested against calls those public functions sample by sample
(``tests/core/wear/naive.py``).

Without a wear map, each row of cells but the last runs in two passes over the strips: the
adhering cells of all strips at once (branch-free, over strips padded to a multiple of 8, so
that it vectorises), then the sliding cells one by one with the general loop's arithmetic —
the same results to round-off (sums in another order), 1.6x less CPU on the study's runs
(about 3 % of the cells slide there).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["distribute", "history"]

_JIT = {"cache": True, "nogil": True, "fastmath": True}


@nb.njit(**_JIT)
def distribute(theta, depth, grid):
    """Add the trapezoid depth of every arc [θ_m, θ_{m+1}] to ``grid`` (in place), point k
    standing for [θ_k − Δθ/2, θ_k + Δθ/2), each in proportion to overlap."""
    n = grid.size
    inv_h = n / (2.0 * math.pi)
    for m in range(theta.size - 1):
        d = 0.5 * (depth[m] + depth[m + 1])
        if d == 0.0:
            continue
        u0 = theta[m] * inv_h + 0.5
        u1 = theta[m + 1] * inv_h + 0.5
        if u1 < u0:
            u0, u1 = u1, u0
        k0 = math.floor(u0)
        k1 = math.floor(u1)
        i0 = int(k0) % n
        if k0 == k1:
            grid[i0] += d * (u1 - u0)
            continue
        grid[i0] += d * (k0 + 1.0 - u0)
        i = i0
        for _ in range(int(k1 - k0) - 1):
            i += 1
            if i == n:
                i = 0
            grid[i] += d
        grid[int(k1) % n] += d * (u1 - k1)


@nb.njit(**_JIT)
def history(
    y_hat,
    dx_hat,
    area_hat,
    x_hat_t,
    step_hat_t,
    xm_step_hat_t,
    shape_t,
    pressure_scale,
    a0,
    b0,
    p_ref,
    l10,
    l20,
    l30,
    force,
    cx,
    cy,
    phi,
    speed,
    mu,
    k_w,
    hardness,
    use_map,
    wear_map,
    out_depth,
    out_fx,
    out_fy,
    out_mz,
    out_slip,
    out_power,
    out_volume,
):
    """FASTSIM + Archard for every sample m of one wheel.

    Unit-grid arrays as :class:`wheelpoly_core.wear.fastsim.UnitGrid`, the (n, n) ones
    **transposed** (row = cell index i from the leading edge, column = strip j) so that
    the inner loop runs over independent strips; ``xm_step_hat_t`` = (x_mid·step)ᵀ.
    a0, b0, l10, l20, l30 at the reference load p_ref; the semi-axes and the flexibilities
    scale with s = (P/p_ref)^{1/3}. Slip S = L·(p − p_H) per step, frictional work
    −½(p* + p)·S from the slip onset p*, the last half step to the trailing edge added to
    the last cell, Archard Δz = k w_f/(μH) (:mod:`wheelpoly_core.wear.fastsim`).
    Outputs per sample: passing-point depth (lateral mean of the strip sums) [m], Fx, Fy [N],
    Mz [N m], slip-area fraction, frictional power [W], worn volume per metre rolled [m³/m].
    """
    n = y_hat.size
    # the strips padded to a multiple of 8 for the two-pass rows below: a padded strip has
    # no area, no step and a positive bound, so it adheres at zero traction throughout
    n8 = (n + 7) // 8 * 8
    px = np.zeros(n8)
    py = np.zeros(n8)
    gp = np.zeros(n8)
    qp = np.zeros(n8)  # |p_prev|² if the previous centre adhered, −1 if it slid (onset t = 0)
    ax = np.zeros(n8)
    strips = np.zeros(n8)
    counts = np.zeros(n8)
    sl = np.zeros(n8)  # 1 where the cell slides (two-pass rows)
    y8 = np.zeros(n8)
    area8 = np.zeros(n8)
    step8 = np.zeros((n, n8))
    xm8 = np.zeros((n, n8))
    shape8 = np.ones((n, n8))
    x8 = np.zeros((n, n8))
    for j in range(n):
        y8[j] = y_hat[j]
        area8[j] = area_hat[j]
    for i in range(n):
        for j in range(n):
            step8[i, j] = step_hat_t[i, j]
            xm8[i, j] = xm_step_hat_t[i, j]
            shape8[i, j] = shape_t[i, j]
            x8[i, j] = x_hat_t[i, j]
    lsx = np.empty(n)
    lsy = np.empty(n)
    lw = np.empty(n)
    total_area = 0.0
    for j in range(n):
        total_area += n * area_hat[j]
    for m in range(force.size):
        p = force[m]
        if not p > 0.0:
            out_depth[m] = 0.0
            out_fx[m] = 0.0
            out_fy[m] = 0.0
            out_mz[m] = 0.0
            out_slip[m] = 0.0
            out_power[m] = 0.0
            out_volume[m] = 0.0
            continue
        s = (p / p_ref) ** (1.0 / 3.0)
        a = a0 * s
        b = b0 * s
        l1 = l10 * s
        l2 = l20 * s
        l3 = l30 * s
        xi = cx[m]
        eta = cy[m]
        sp = phi[m]
        g0 = mu * p / (a * b) * pressure_scale  # traction bound = g0 · shape
        ay_c = eta / l2 * a
        ay_s = sp / l3 * a * a
        wear_scale = 1.0 / (mu * hardness)  # Δz = k · w_f · wear_scale
        for j in range(n8):
            ax[j] = (xi / l1 - sp * b * y8[j] / l3) * a
            px[j] = 0.0
            py[j] = 0.0
            gp[j] = 0.0
            qp[j] = 0.0
            strips[j] = 0.0
            counts[j] = 0.0
        fx = 0.0
        fy = 0.0
        mx = 0.0
        my = 0.0
        slip_area = 0.0
        work = 0.0
        last = n - 1
        i_first = 0
        if not use_map:
            # the rows before the last without the wear map in two passes: the adhering
            # cells of all (padded) strips at once (selects, no square root or division:
            # the pass vectorises), then the sliding ones, if any, one by one (the
            # arithmetic of the general loop below)
            i_first = last
            for i in range(last):
                st = step8[i]
                xs = xm8[i]
                sh = shape8[i]
                xh = x8[i]
                n_slip = 0.0
                for j in range(n8):
                    hh = st[j]
                    hx = px[j] - ax[j] * hh
                    hy = py[j] - (ay_c * hh + ay_s * xs[j])
                    g = g0 * sh[j]
                    m2 = hx * hx + hy * hy
                    slides = m2 > g * g
                    sl[j] = 1.0 if slides else 0.0
                    n_slip += sl[j]
                    hx = 0.0 if slides else hx
                    hy = 0.0 if slides else hy
                    px[j] = px[j] if slides else hx
                    py[j] = py[j] if slides else hy
                    qp[j] = qp[j] if slides else m2
                    gp[j] = gp[j] if slides else g
                    wa = area8[j]
                    fx += hx * wa
                    fy += hy * wa
                    mx += xh[j] * hy * wa
                    my += y8[j] * hx * wa
                if n_slip == 0.0:
                    continue
                for j in range(n):
                    if sl[j] == 0.0:
                        continue
                    hh = st[j]
                    hx = px[j] - ax[j] * hh
                    hy = py[j] - (ay_c * hh + ay_s * xs[j])
                    g = g0 * sh[j]
                    m2 = hx * hx + hy * hy
                    mag = math.sqrt(m2)
                    r = g / mag
                    nx = hx * r
                    ny = hy * r
                    ssx = l1 * (nx - hx)
                    ssy = l2 * (ny - hy)
                    if qp[j] < 0.0:
                        ox = px[j]
                        oy = py[j]
                    else:
                        e0 = min(math.sqrt(qp[j]) - gp[j], 0.0)
                        t = -e0 / (mag - g - e0)
                        ox = px[j] + t * (hx - px[j])
                        oy = py[j] + t * (hy - py[j])
                    w = -0.5 * ((ox + nx) * ssx + (oy + ny) * ssy)
                    counts[j] += 1.0
                    qp[j] = -1.0
                    if w != 0.0:
                        strips[j] += k_w * w
                        work += w
                    px[j] = nx
                    py[j] = ny
                    gp[j] = g
                    wa = area_hat[j]
                    fx += nx * wa
                    fy += ny * wa
                    mx += xh[j] * ny * wa
                    my += y_hat[j] * nx * wa
        for i in range(i_first, n):
            for j in range(n):
                hh = step_hat_t[i, j]
                hx = px[j] - ax[j] * hh
                hy = py[j] - (ay_c * hh + ay_s * xm_step_hat_t[i, j])
                g = g0 * shape_t[i, j]
                m2 = hx * hx + hy * hy
                ssx = 0.0
                ssy = 0.0
                w = 0.0
                if m2 > g * g:
                    mag = math.sqrt(m2)
                    r = g / mag
                    nx = hx * r
                    ny = hy * r
                    ssx = l1 * (nx - hx)
                    ssy = l2 * (ny - hy)
                    if qp[j] < 0.0:
                        ox = px[j]
                        oy = py[j]
                    else:
                        e0 = min(math.sqrt(qp[j]) - gp[j], 0.0)
                        t = -e0 / (mag - g - e0)
                        ox = px[j] + t * (hx - px[j])
                        oy = py[j] + t * (hy - py[j])
                    w = -0.5 * ((ox + nx) * ssx + (oy + ny) * ssy)
                    hx = nx
                    hy = ny
                    counts[j] += 1.0
                    qp[j] = -1.0
                else:
                    qp[j] = m2
                if i < last:
                    if w != 0.0:
                        k = k_w
                        if use_map:
                            k = _map_coefficient(
                                wear_map,
                                speed * math.sqrt(ssx * ssx + ssy * ssy) / (a * dx_hat[j]),
                                g,
                                mu,
                                hardness,
                            )
                        strips[j] += k * w
                        work += w
                else:
                    lsx[j] = ssx
                    lsy[j] = ssy
                    lw[j] = w
                px[j] = hx
                py[j] = hy
                gp[j] = g
                wa = area_hat[j]
                fx += hx * wa
                fy += hy * wa
                mx += x_hat_t[i, j] * hy * wa
                my += y_hat[j] * hx * wa
        # last half step of every strip, from the last centre to the trailing edge (bound 0)
        for j in range(n):
            hh = 0.5 * dx_hat[j]
            hx = px[j] - ax[j] * hh
            hy = py[j] - (ay_c * hh + ay_s * hh * (x_hat_t[last, j] - 0.25 * dx_hat[j]))
            mag = math.sqrt(hx * hx + hy * hy)
            if mag > 0.0:
                ssx = -l1 * hx
                ssy = -l2 * hy
                if qp[j] < 0.0:
                    t = 0.0
                else:
                    e0 = min(math.sqrt(qp[j]) - gp[j], 0.0)
                    t = -e0 / (mag - e0)
                ox = px[j] + t * (hx - px[j])
                oy = py[j] + t * (hy - py[j])
                lsx[j] += ssx
                lsy[j] += ssy
                lw[j] += -0.5 * (ox * ssx + oy * ssy)
            if lw[j] != 0.0:
                k = k_w
                if use_map:
                    k = _map_coefficient(
                        wear_map,
                        speed * math.sqrt(lsx[j] * lsx[j] + lsy[j] * lsy[j]) / (a * dx_hat[j]),
                        g0 * shape_t[last, j],
                        mu,
                        hardness,
                    )
                strips[j] += k * lw[j]
                work += lw[j]
        ab = a * b
        vol = 0.0
        dy = 2.0 * b / n
        for j in range(n):
            slip_area += counts[j] * area_hat[j]
            vol += strips[j] * wear_scale * dy
        out_depth[m] = vol / (2.0 * b)
        out_fx[m] = fx * ab
        out_fy[m] = fy * ab
        out_mz[m] = (a * mx - b * my) * ab
        out_slip[m] = min(slip_area / total_area, 1.0)
        out_power[m] = work * dy * speed
        out_volume[m] = vol


@nb.njit(**_JIT)
def _map_coefficient(wear_map, slip_velocity, bound, mu, hardness):
    """k_w of a cell from the wear map (p_z = bound/μ; WearMap.coefficient)."""
    if bound > mu * wear_map[0] * hardness:
        return wear_map[3]
    if slip_velocity <= wear_map[1]:
        return wear_map[4]
    if slip_velocity <= wear_map[2]:
        return wear_map[5]
    return wear_map[6]
