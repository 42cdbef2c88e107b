"""The compiled time-stepping kernel of the coupled vehicle/track system (numba).

One flat state vector X = [rail0 q (K), rail0 w (K), rail1 q, rail1 w, slab η (n_seg·n_s),
vehicle x (n_v)] with velocities V and accelerations A.  Zhai's explicit two-step method
[Zhai, W. (1996) Two simple fast integration methods for large-scale dynamic problems in
engineering. Int. J. Numer. Meth. Engng 39, 4199-4214]:

    X_{n+1} = X_n + V_n Δt + (1/2 + ψ) A_n Δt² − ψ A_{n−1} Δt²
    V_{n+1} = V_n + (1 + φ) A_n Δt − φ A_{n−1} Δt
    A_{n+1} = f(X_{n+1}, V_{n+1}, t_{n+1})

(ψ = φ = 0 on the first step).  For ψ = φ = 1/2 an undamped mode is stable for ωΔt ≤ 2.
:func:`accelerations` evaluates f: rail modal forces, pad forces gathered/scattered through
the mode-shape matrix at the pads (:func:`_pads_general`) or, when the pads lie on the rail's
half-bay grid, through the exact pad-harmonic fold (:func:`_pads_folded`), slab modes,
nonlinear Hertz contact at the moving wheels
(in :func:`run` the rail shapes at the wheels c sin((k+1)θ_j) and c cos((k+1)θ_j) are
advanced each step by the exact rotation of the wheels' travel, independently per mode, and
re-seeded directly every ``SEED_STEPS`` steps; a single call of :func:`accelerations`
evaluates them by the Chebyshev recurrence sin((k+1)θ) = 2 cos θ sin(kθ) − sin((k−1)θ)),
and the linear vehicle.
``integrate.py`` holds a plain-numpy transcription of the same step (test reference).

The lateral model's pieces (``creep_forces``, ``lateral_contact``, ``vehicle_lateral``) live
in this module too: numba's cache of :func:`accelerations` embeds the functions it calls and
is not invalidated when only another module changes.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["accelerations", "creep_forces", "rigid_track_lateral_rhs", "run"]

_JIT = {"cache": True, "fastmath": True, "nogil": True}
SEED_STEPS = 1024  # steps between direct evaluations of the shapes at the wheels (``run``)


# --------------------------------------------------------------------------------------
# The lateral model (``model.lateral``), called from :func:`accelerations`.
# --------------------------------------------------------------------------------------
# Compiled pieces of the lateral model inside the time-stepping kernel (numba).
#
# Called from :func:`wheelpoly_core.sim._kernels.accelerations` when the lateral model is on;
# the plain-numpy reference of the same step is in :mod:`wheelpoly_core.sim.integrate`
# (``accelerations_numpy``), with FASTSIM from :func:`wheelpoly_core.wear.fastsim.fastsim`.
#
# Per wheel j (rail r = j mod 2, side s = −1 left / +1 right, wheelset w = j // 2), with the
# track frame x (track), y (right), z (down), signed speed v (|v| = V, d = sign v):
#
# - rail head at the contact: lateral y_h = y_r + e θ_r + a(x) (a: lateral irregularity),
#   material lateral velocity ẏ_r + e θ̇_r (Σ Z_k(x) of the modal coordinates and velocities);
# - the wheel's displacement relative to its rail y_rel = y_w − y_h selects the contact
#   geometry (table column of side s): rolling radius r0 + Δr, contact angle δ, sin δ_w, the
#   contact's lateral arm y_c, its offset from the crown centre u, the touching displacement
#   z_geo, Hertz a, b, L1..3 at the reference load, C_H;
# - penetration δ_n = z_w − (z_r + u θ_r) + r(θ) + h(x) − z_geo (vertical; the rail's torsion
#   lifts a contact offset by u from the rail's axis), P = C_H δ^{3/2} (the normal force's
#   vertical component); approach rate ȧ = (3δ_n − 4δ_{n−1} + δ_{n−2}) / (2Δt) from the
#   previous steps (the material vertical velocity at the contact, rolling terms included);
# - relative velocities (wheel − rail material) and creepages in the travel frame
#   (x_t = d x, y_t = d y, z down):
#
#       Δv_x = −v (Δr + r(θ))/r0 − y_c ψ̇_w
#       Δv_y = ẏ_w − v ψ_w − R β̇_j − (ẏ_r + e θ̇_r)       (β_j: wheel-seat rotation, roll + modes)
#       Δv_t = Δv_y cos δ − s (ȧ + z_geo'·ẏ_rel) sin δ     (lateral, in the tilted contact plane:
#                                                          ȧ + z_geo'·ẏ_rel is the vertical
#                                                          material velocity, z down)
#       ξx = d Δv_x / V + ξx,steady,   ξy = d Δv_t / V,
#       φ = ψ̇_w cos δ / V − s (v/V) sin δ_w / R0
#
# - FASTSIM (:func:`creep_forces`, the same discretisation as the package's FASTSIM) gives the
#   rail-on-wheel Fx_t, Fy_t, Mz at N = P / cos δ; in the track: Fx = d Fx_t, F_c = d Fy_t
#   along the contact tangent t = (cos δ, −s sin δ) (y, z down);
# - on the wheel: lateral F_lat = F_c cos δ − s P tan δ (normal force), vertical (up)
#   F_up = P + s F_c sin δ, yaw moment −y_c Fx + Mz cos δ; the lateral force at the contact
#   (R below the axle) loads the wheelset's roll and bending modes with −R F_lat·(seat rotation
#   row); the rail takes the opposite forces, and the torque u F_up − e F_lat.
# rows of the per-wheel result buffer (and of the lateral output histories)
R_CX, R_CY, R_SPIN, R_FX, R_FY, R_MZ, R_FLAT, R_YWS, R_YAW, R_YREL, R_DELTA, R_PEN = range(12)
N_RES = 12


@nb.njit(**_JIT)
def creep_forces(a, b, nf, cx, cy, sp, l1, l2, l3, mu, ug_y, ug_x, ug_xm, ug_step, ug_shape,
                 ug_area, pscale, px, py):  # fmt: skip
    """(Fx, Fy, Mz) of FASTSIM on an a × b ellipse at normal force ``nf`` (rail on wheel):
    cell-centred marching from the leading edge, parabolic traction bound μ p_z scaled so that
    Σ p_z ΔA = N (the unit-grid arrays of :func:`wheelpoly_core.wear.fastsim.unit_grid`:
    row = strip, column = cell; ``ug_area`` per strip)."""
    n = ug_y.size
    g0 = mu * nf / (a * b) * pscale
    for j in range(n):
        px[j] = 0.0
        py[j] = 0.0
    fx = 0.0
    fy = 0.0
    mz = 0.0
    cyl = cy / l2
    spl = sp / l3
    cxl = cx / l1
    for i in range(n):
        for j in range(n):
            h = a * ug_step[j, i]
            hx = px[j] - (cxl - spl * b * ug_y[j]) * h
            hy = py[j] - (cyl + spl * a * ug_xm[j, i]) * h
            g = g0 * ug_shape[j, i]
            m2 = hx * hx + hy * hy
            if m2 > g * g:
                r = g / math.sqrt(m2)
                hx *= r
                hy *= r
            px[j] = hx
            py[j] = hy
            w = ug_area[j]
            fx += hx * w
            fy += hy * w
            mz += (a * ug_x[j, i] * hy - b * ug_y[j] * hx) * w
    ab = a * b
    return fx * ab, fy * ab, mz * ab


@nb.njit(**_JIT)
def _interp_table(tab, col, side, i0, fr):
    return tab[col, i0, side] * (1.0 - fr) + tab[col, i0 + 1, side] * fr


@nb.njit(**_JIT)
def lateral_contact(
    X, V, t, P, Pz, zr, zw_buf, rd, hd, fv_buf, res,
    veh0, nv, bc, br, c_dummy, wheel_x0, speed, radius, rough, theta0, irr, irr_dx,
    li, lf, tab, xi_st, lat_irr, ug_y, ug_x, ug_xm, ug_step, ug_shape, ug_area, dhist,
    fl, px, py, A, gbuf, k_lat_arr, k_tor_arr, n_fold, fdiag, fold_j, fold_sign, zp, fbuf,
):  # fmt: skip
    """Contact of the 8 wheels with the lateral model (module docstring): fills P (normal
    force, vertical component), Pz (vertical force on the wheel, up), r(θ) and h(x) at the
    contacts, subtracts the contact forces from the vertical vehicle loads ``fv_buf``, adds
    them to the car's lateral loads ``fl`` (14,), sets the accelerations of the rails'
    lateral and torsion modes (internal, fastening and contact forces) and stores the
    per-wheel results in ``res`` (N_RES, 8)."""
    k_lat = li[0]
    k_tor = li[1]
    lat0 = li[2]
    e_head = lf[5]
    ty0 = lf[6]
    tinv = lf[7]
    mu = lf[8]
    ref = lf[9]
    pscale = lf[10]
    lat_dx = lf[13]
    dt = lf[14]
    mu_t = lf[4]
    n_tab = tab.shape[1]
    n_r = rough.shape[1]
    n_h = irr.shape[1]
    n_a = lat_irr.shape[1]
    vabs = abs(speed)
    dsg = 1.0 if speed >= 0.0 else -1.0
    vl0 = lat0 + 2 * (k_lat + k_tor)
    for i in range(14):
        fl[i] = 0.0
    # rail lateral and torsional displacement and material velocity under the wheels (and the
    # fastenings' harmonic sums): one pass per rail and family, four wheels at a time
    g = gbuf
    for r in range(2):
        rl = lat0 + r * (k_lat + k_tor)
        rt = rl + k_lat
        _rail_family_gather(X, V, rl, k_lat, r, zw_buf, g, 0, lf[0], lf[1], n_fold, fold_j,
                            fold_sign, fbuf[2 * r])  # fmt: skip
        _rail_family_gather(X, V, rt, k_tor, r, zw_buf, g, 2, lf[2], lf[3], n_fold, fold_j,
                            fold_sign, fbuf[2 * r + 1])  # fmt: skip
    for j in range(8):
        r = j % 2
        w = j // 2
        s = -1.0 if r == 0 else 1.0
        x = wheel_x0[j] + speed * t
        yr = g[0, j]
        ydr = g[1, j]
        th = g[2, j]
        thd = g[3, j]
        ax = x / lat_dx
        a_irr = 0.0
        a_slope = 0.0
        if ax >= 0.0 and ax < n_a - 1:
            a0 = int(ax)
            fa = ax - a0
            a_irr = lat_irr[r, a0] * (1.0 - fa) + lat_irr[r, a0 + 1] * fa
            # slope interpolated between the nodes' central differences (continuous in x)
            # (as numpy.gradient: one-sided at the ends)
            if a0 > 0:
                s0 = (lat_irr[r, a0 + 1] - lat_irr[r, a0 - 1]) / (2.0 * lat_dx)
            else:
                s0 = (lat_irr[r, 1] - lat_irr[r, 0]) / lat_dx
            if a0 + 2 < n_a:
                s1 = (lat_irr[r, a0 + 2] - lat_irr[r, a0]) / (2.0 * lat_dx)
            else:
                s1 = (lat_irr[r, a0 + 1] - lat_irr[r, a0]) / lat_dx
            a_slope = s0 * (1.0 - fa) + s1 * fa
        yws = X[vl0 + 2 * w]
        yaw = X[vl0 + 2 * w + 1]
        ydot = V[vl0 + 2 * w]
        yawd = V[vl0 + 2 * w + 1]
        yrel = yws - (yr + e_head * th + a_irr)
        u = (yrel - ty0) * tinv
        if u < 0.0:
            u = 0.0
        if u > n_tab - 1.000001:
            u = n_tab - 1.000001
        i0 = int(u)
        fr = u - i0
        rr = _interp_table(tab, 0, r, i0, fr)
        dl = _interp_table(tab, 1, r, i0, fr)
        sdw = _interp_table(tab, 2, r, i0, fr)
        arm = _interp_table(tab, 3, r, i0, fr)
        roff = _interp_table(tab, 4, r, i0, fr)
        zg = _interp_table(tab, 5, r, i0, fr)
        a_ref = _interp_table(tab, 6, r, i0, fr)
        b_ref = _interp_table(tab, 7, r, i0, fr)
        l1r = _interp_table(tab, 8, r, i0, fr)
        l2r = _interp_table(tab, 9, r, i0, fr)
        l3r = _interp_table(tab, 10, r, i0, fr)
        ch = _interp_table(tab, 11, r, i0, fr)
        z_w = 0.0
        betad = 0.0
        for i in range(nv):
            z_w += bc[j, i] * X[veh0 + i]
            betad += br[j, i] * V[veh0 + i]
        ang = theta0[j] + speed * t / radius
        pos = ang / (2.0 * math.pi) * n_r
        pos = pos - math.floor(pos / n_r) * n_r
        ir = int(pos)
        if ir >= n_r:
            ir = n_r - 1
        frr = pos - ir
        ir1 = ir + 1
        if ir1 == n_r:
            ir1 = 0
        rdev = rough[j, ir] * (1.0 - frr) + rough[j, ir1] * frr
        hx = x / irr_dx
        h = 0.0
        if hx >= 0.0 and hx < n_h - 1:
            h0 = int(hx)
            fh = hx - h0
            h = irr[r, h0] * (1.0 - fh) + irr[r, h0 + 1] * fh
        rd[j] = rdev
        hd[j] = h
        pen = z_w - (zr[j] + roff * th) + rdev + h - zg  # torsion lifts an offset contact
        p = 0.0
        if pen > 0.0:
            p = ch * pen * math.sqrt(pen)
        if dhist[2, j] == 0.0:  # no history yet (a flag: fastmath assumes no NaN)
            ar = 0.0
        else:
            ar = (3.0 * pen - 4.0 * dhist[0, j] + dhist[1, j]) / (2.0 * dt)
        cdl = math.cos(dl)
        sdl = math.sin(dl)
        dvx = -speed * (rr + rdev) / radius - arm * yawd
        dvy = ydot - speed * yaw - radius * betad - (ydr + e_head * thd)
        # vertical material velocity: penetration rate + the geometric lift of the contact
        zg_slope = _interp_table(tab, 12, r, i0, fr)
        yrel_dot = ydot - (ydr + e_head * thd + speed * a_slope)
        dvt = dvy * cdl - s * (ar + zg_slope * yrel_dot) * sdl
        cx = dsg * dvx / vabs + xi_st[j]
        cy = dsg * dvt / vabs
        sp = yawd * cdl / vabs - s * dsg * sdw / radius
        fxt = 0.0
        fyt = 0.0
        mz = 0.0
        if p > 0.0:
            nf = p / cdl
            sc = (nf / ref) ** (1.0 / 3.0)
            fxt, fyt, mz = creep_forces(
                a_ref * sc, b_ref * sc, nf, cx, cy, sp, l1r * sc, l2r * sc, l3r * sc, mu,
                ug_y, ug_x, ug_xm, ug_step, ug_shape, ug_area, pscale, px, py,
            )  # fmt: skip
        fx = dsg * fxt
        fc = dsg * fyt
        flat = fc * cdl - s * p * sdl / cdl
        fup = p + s * fc * sdl
        P[j] = p
        Pz[j] = fup
        for i in range(nv):
            fv_buf[i] -= bc[j, i] * fup + radius * flat * br[j, i]
        fl[2 * w] += flat
        fl[2 * w + 1] += -arm * fx + mz * cdl
        g[4, j] = -flat
        g[5, j] = (roff * fup - e_head * flat) / mu_t
        res[R_CX, j] = cx
        res[R_CY, j] = cy
        res[R_SPIN, j] = sp
        res[R_FX, j] = fxt
        res[R_FY, j] = fyt
        res[R_MZ, j] = mz
        res[R_FLAT, j] = flat
        res[R_YWS, j] = yws
        res[R_YAW, j] = yaw
        res[R_YREL, j] = yrel
        res[R_DELTA, j] = dl
        res[R_PEN, j] = pen
    # internal, fastening and contact forces of the rails' lateral and torsion modes
    for r in range(2):
        rl = lat0 + r * (k_lat + k_tor)
        rt = rl + k_lat
        _rail_family_apply(X, V, A, rl, k_lat, r, zw_buf, g, 4, k_lat_arr, 1.0, lf[0], lf[1],
                           n_fold, fdiag, fold_j, fold_sign, zp, fbuf[2 * r])  # fmt: skip
        _rail_family_apply(X, V, A, rt, k_tor, r, zw_buf, g, 5, k_tor_arr, 1.0 / mu_t, lf[2],
                           lf[3], n_fold, fdiag, fold_j, fold_sign, zp,
                           fbuf[2 * r + 1])  # fmt: skip


@nb.njit(**_JIT)
def _rail_family_gather(X, V, off, nk, r, zw_buf, g, row, kp, cp, n_fold, fold_j, fold_sign,
                        buf):  # fmt: skip
    """One pass over a rail's modal family at ``off``: displacement and material velocity
    under the rail's four wheels into g[row], g[row + 1], and (fold) the harmonic sums
    U_j = Σ σ_k (k_p x_k + c_p v_k) into ``buf``."""
    m = buf.shape[0]
    if n_fold > 0:
        for j in range(m):
            buf[j] = 0.0
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    a3 = 0.0
    b0 = 0.0
    b1 = 0.0
    b2 = 0.0
    b3 = 0.0
    for k in range(nk):
        xk = X[off + k]
        vk = V[off + k]
        z0 = zw_buf[r, k]
        z1 = zw_buf[r + 2, k]
        z2 = zw_buf[r + 4, k]
        z3 = zw_buf[r + 6, k]
        a0 += z0 * xk
        a1 += z1 * xk
        a2 += z2 * xk
        a3 += z3 * xk
        b0 += z0 * vk
        b1 += z1 * vk
        b2 += z2 * vk
        b3 += z3 * vk
        if n_fold > 0:
            buf[fold_j[k]] += fold_sign[k] * (kp * xk + cp * vk)
    g[row, r] = a0
    g[row, r + 2] = a1
    g[row, r + 4] = a2
    g[row, r + 6] = a3
    g[row + 1, r] = b0
    g[row + 1, r + 2] = b1
    g[row + 1, r + 4] = b2
    g[row + 1, r + 6] = b3


@nb.njit(**_JIT)
def _rail_family_apply(X, V, A, off, nk, r, zw_buf, g, row, kmod, scale, kp, cp, n_fold, fdiag,
                       fold_j, fold_sign, zp, buf):  # fmt: skip
    """A of a rail's modal family: −(internal + fastening) forces·``scale`` (1/modal mass) plus
    the contact loads g[row] of its four wheels (already per unit modal mass)."""
    f0 = g[row, r]
    f1 = g[row, r + 2]
    f2 = g[row, r + 4]
    f3 = g[row, r + 6]
    if n_fold > 0:
        for k in range(nk):
            jk = fold_j[k]
            A[off + k] = (
                -scale * (kmod[k] * X[off + k] + fold_sign[k] * fdiag[jk] * buf[jk])
                + f0 * zw_buf[r, k] + f1 * zw_buf[r + 2, k] + f2 * zw_buf[r + 4, k]
                + f3 * zw_buf[r + 6, k]
            )  # fmt: skip
    else:
        for k in range(nk):
            A[off + k] = (
                -scale * kmod[k] * X[off + k]
                + f0 * zw_buf[r, k] + f1 * zw_buf[r + 2, k] + f2 * zw_buf[r + 4, k]
                + f3 * zw_buf[r + 6, k]
            )  # fmt: skip
        n_pad = zp.shape[0]
        for s_ in range(n_pad):
            f = 0.0
            for k in range(nk):
                f += zp[s_, k] * (kp * X[off + k] + cp * V[off + k])
            f *= scale
            for k in range(nk):
                A[off + k] -= f * zp[s_, k]


@nb.njit(**_JIT)
def vehicle_lateral(X, V, A, li, lf, minv, kl, cl, fl):
    """The car's 14 lateral/yaw accelerations from the suspension, the yaw dampers (Maxwell:
    moment k_s(ψ_b − ψ_c − v_b) = c v̇_b on each bogie) and the contact loads ``fl``; the
    strokes' rates go to V (first-order states), their A to 0."""
    k_lat = li[0]
    k_tor = li[1]
    lat0 = li[2]
    has_yd = li[3]
    kyd = lf[11]
    cyd = lf[12]
    vl0 = lat0 + 2 * (k_lat + k_tor)
    st0 = vl0 + 14
    if has_yd > 0:
        for b in range(2):
            jb = 9 + 2 * b
            mom = kyd * (X[vl0 + jb] - X[vl0 + 13] - X[st0 + b])
            fl[jb] -= mom
            fl[13] += mom
            V[st0 + b] = mom / cyd
            A[st0 + b] = 0.0
    else:
        for b in range(2):
            V[st0 + b] = 0.0
            A[st0 + b] = 0.0
    for i in range(14):
        acc = fl[i]
        for k in range(14):
            acc -= kl[i, k] * X[vl0 + k] + cl[i, k] * V[vl0 + k]
        A[vl0 + i] = acc * minv[i]


@nb.njit(**_JIT)
def rigid_track_lateral_rhs(z, v, r0, load, mu, tab, ty0, tinv, roll_slope, mass, kk, cc, kyd,
                            cyd, ug_y, ug_x, ug_xm, ug_step, ug_shape, ug_area, pscale, px, py,
                            out):  # fmt: skip
    """dz/dt of the car's lateral/yaw coordinates on rigid tangent track with the nonlinear
    profile-table contact and FASTSIM (``wheelpoly_core.sim.stability.nonlinear_check``):
    z = (q (14), q̇ (14), yaw-damper strokes (2)); ``roll_slope`` is dφ/dy on the table grid."""
    n = 14
    n_tab = tab.shape[1]
    f = np.zeros(n)
    for w in range(4):
        y = z[2 * w]
        psi = z[2 * w + 1]
        ydot = z[n + 2 * w]
        psid = z[n + 2 * w + 1]
        u = (y - ty0) * tinv
        if u < 0.0:
            u = 0.0
        if u > n_tab - 1.000001:
            u = n_tab - 1.000001
        i0 = int(u)
        fr = u - i0
        sigma = roll_slope[i0] * (1.0 - fr) + roll_slope[i0 + 1] * fr
        for r in range(2):
            s = -1.0 if r == 0 else 1.0
            rr = _interp_table(tab, 0, r, i0, fr)
            dl = _interp_table(tab, 1, r, i0, fr)
            sdw = _interp_table(tab, 2, r, i0, fr)
            arm = _interp_table(tab, 3, r, i0, fr)
            cdl = math.cos(dl)
            sdl = math.sin(dl)
            cx = -rr / r0 - arm * psid / v
            cy = (ydot * (1.0 - r0 * sigma) - v * psi) / (v * cdl)
            sp = psid * cdl / v - s * sdw / r0
            nf = load / cdl
            fx, fy, mz = creep_forces(
                _interp_table(tab, 6, r, i0, fr), _interp_table(tab, 7, r, i0, fr), nf, cx, cy,
                sp, _interp_table(tab, 8, r, i0, fr), _interp_table(tab, 9, r, i0, fr),
                _interp_table(tab, 10, r, i0, fr), mu, ug_y, ug_x, ug_xm, ug_step, ug_shape,
                ug_area, pscale, px, py,
            )  # fmt: skip
            f[2 * w] += fy * cdl - s * load * sdl / cdl
            f[2 * w + 1] += -arm * fx + mz * cdl
    for b in range(2):
        out[2 * n + b] = 0.0
        if cyd > 0.0:
            mom = kyd * (z[9 + 2 * b] - z[13] - z[2 * n + b])
            f[9 + 2 * b] -= mom
            f[13] += mom
            out[2 * n + b] = mom / cyd
    for i in range(n):
        out[i] = z[n + i]
        acc = f[i]
        for k in range(n):
            acc -= kk[i, k] * z[k] + cc[i, k] * z[n + k]
        out[n + i] = acc / mass[i]


@nb.njit(**_JIT)
def _slab_at_pad(X, V, php, pseg, s, slab0, ns, kp, cp):
    """k_pad z_slab + c_pad ż_slab at pad s."""
    o = slab0 + pseg[s] * ns
    zs = 0.0
    for n in range(ns):
        zs += php[s, n] * (kp * X[o + n] + cp * V[o + n])
    return zs


@nb.njit(**_JIT)
def _slab_load(A, php, pseg, s, slab0, ns, f):
    """Add the pad force f (both rails) to the slab modal accelerations."""
    o = slab0 + pseg[s] * ns
    for n in range(ns):
        A[o + n] += f * php[s, n]


@nb.njit(**_JIT)
def _pads_general(X, V, A, K, zp, php, pseg, kp, cp, ns, slab0, u_buf):
    """Pad forces through the (N_pads × K) mode-shape matrix at the pads (any pad layout)."""
    n_pad = zp.shape[0]
    # pads: F_s = k (z_r - z_s) + c (z_r' - z_s'); both rails share the pad shape rows
    o0 = 0
    o1 = 2 * K
    u0 = u_buf[0]
    u1 = u_buf[1]
    a0 = u_buf[2]
    a1r = u_buf[3]
    for k in range(K):
        u0[k] = kp * X[o0 + k] + cp * V[o0 + k]
        u1[k] = kp * X[o1 + k] + cp * V[o1 + k]
        a0[k] = 0.0
        a1r[k] = 0.0
    # pads in blocks of 4 rows (register blocking: u and a are loaded once per block)
    n_full = n_pad - n_pad % 4
    for s0 in range(0, n_full, 4):
        z0 = zp[s0]
        z1 = zp[s0 + 1]
        z2 = zp[s0 + 2]
        z3 = zp[s0 + 3]
        g00 = 0.0
        g01 = 0.0
        g02 = 0.0
        g03 = 0.0
        g10 = 0.0
        g11 = 0.0
        g12 = 0.0
        g13 = 0.0
        for k in range(K):
            x0 = u0[k]
            x1 = u1[k]
            g00 += z0[k] * x0
            g01 += z1[k] * x0
            g02 += z2[k] * x0
            g03 += z3[k] * x0
            g10 += z0[k] * x1
            g11 += z1[k] * x1
            g12 += z2[k] * x1
            g13 += z3[k] * x1
        if ns > 0:
            zs0 = _slab_at_pad(X, V, php, pseg, s0, slab0, ns, kp, cp)
            zs1 = _slab_at_pad(X, V, php, pseg, s0 + 1, slab0, ns, kp, cp)
            zs2 = _slab_at_pad(X, V, php, pseg, s0 + 2, slab0, ns, kp, cp)
            zs3 = _slab_at_pad(X, V, php, pseg, s0 + 3, slab0, ns, kp, cp)
            g00 -= zs0
            g10 -= zs0
            g01 -= zs1
            g11 -= zs1
            g02 -= zs2
            g12 -= zs2
            g03 -= zs3
            g13 -= zs3
            _slab_load(A, php, pseg, s0, slab0, ns, g00 + g10)
            _slab_load(A, php, pseg, s0 + 1, slab0, ns, g01 + g11)
            _slab_load(A, php, pseg, s0 + 2, slab0, ns, g02 + g12)
            _slab_load(A, php, pseg, s0 + 3, slab0, ns, g03 + g13)
        for k in range(K):
            a0[k] -= g00 * z0[k] + g01 * z1[k] + g02 * z2[k] + g03 * z3[k]
            a1r[k] -= g10 * z0[k] + g11 * z1[k] + g12 * z2[k] + g13 * z3[k]
    for s in range(n_full, n_pad):
        z = zp[s]
        f0 = 0.0
        f1 = 0.0
        for k in range(K):
            f0 += z[k] * u0[k]
            f1 += z[k] * u1[k]
        if ns > 0:
            zs = _slab_at_pad(X, V, php, pseg, s, slab0, ns, kp, cp)
            f0 -= zs
            f1 -= zs
            _slab_load(A, php, pseg, s, slab0, ns, f0 + f1)
        for k in range(K):
            a0[k] -= f0 * z[k]
            a1r[k] -= f1 * z[k]
    for k in range(K):
        A[o0 + k] += a0[k]
        A[o1 + k] += a1r[k]


@nb.njit(**_JIT)
def _half_dst_rows(t, u, z, y, hr):
    """y = t·u and hr += tᵀ·z for one parity block of the half DST (rows in blocks of 8:
    u and hr are loaded once per block)."""
    h = t.shape[0]
    m = t.shape[1]
    n_full = h - h % 8
    for s0 in range(0, n_full, 8):
        r0 = t[s0]
        r1 = t[s0 + 1]
        r2 = t[s0 + 2]
        r3 = t[s0 + 3]
        r4 = t[s0 + 4]
        r5 = t[s0 + 5]
        r6 = t[s0 + 6]
        r7 = t[s0 + 7]
        p0 = z[s0]
        p1 = z[s0 + 1]
        p2 = z[s0 + 2]
        p3 = z[s0 + 3]
        p4 = z[s0 + 4]
        p5 = z[s0 + 5]
        p6 = z[s0 + 6]
        p7 = z[s0 + 7]
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        g3 = 0.0
        g4 = 0.0
        g5 = 0.0
        g6 = 0.0
        g7 = 0.0
        for q in range(m):
            x = u[q]
            g0 += r0[q] * x
            g1 += r1[q] * x
            g2 += r2[q] * x
            g3 += r3[q] * x
            g4 += r4[q] * x
            g5 += r5[q] * x
            g6 += r6[q] * x
            g7 += r7[q] * x
            hr[q] += (
                r0[q] * p0 + r1[q] * p1 + r2[q] * p2 + r3[q] * p3
                + r4[q] * p4 + r5[q] * p5 + r6[q] * p6 + r7[q] * p7
            )  # fmt: skip
        y[s0] = g0
        y[s0 + 1] = g1
        y[s0 + 2] = g2
        y[s0 + 3] = g3
        y[s0 + 4] = g4
        y[s0 + 5] = g5
        y[s0 + 6] = g6
        y[s0 + 7] = g7
    for s in range(n_full, h):
        r = t[s]
        p = z[s]
        g = 0.0
        for q in range(m):
            g += r[q] * u[q]
            hr[q] += r[q] * p
        y[s] = g


@nb.njit(**_JIT)
def _pads_folded(X, V, A, K, fdiag, fold_j, fold_sign, t_odd, t_even, php, pseg, kp, cp, n_seg,
                 ns, slab0, f_buf):  # fmt: skip
    """Pad forces on an aligned pad grid (rail length N·d, pads at half bays).

    Z_k(x_s) = σ_k T_{s j_k} with T_{sj} = c sin(jπ(s + ½)/N), j = 1 … M = min(K, N), so with
    u_k = k_pad q_k + c_pad q̇_k, the fold U_j = Σ_{k: j_k = j} σ_k u_k, the slab coordinates'
    e_i = k_pad η_i + c_pad η̇_i, Φ (N_pads × n_slab) the slab shapes at the pads (``php``:
    pad s's ns shapes of its segment ``pseg[s]``) and z = Φ e (per pad):

        F_s = (T U)_s − z_s                              pad force, per rail
        Σ_s F_s Z_k(x_s) = σ_k [D_j U_j − (Tᵀ z)_j]      rail modal load, j = j_k
        Σ_s (F⁰_s + F¹_s) Φ_si = (Φᵀ (T(U⁰ + U¹) − 2 z))_i   slab modal load

    with TᵀT = D = diag(``fdiag``) exactly (discrete orthogonality of the DST-II: c² N/2, and
    c² N for j = N).  T is applied by its mirror symmetry T_{N−1−s, j} = (−1)^{j+1} T_{sj}:
    only the rows s < ⌈N/2⌉ are stored, split by the parity of j (``t_odd``: j = 1, 3, …;
    ``t_even``: j = 2, 4, …), so that with z^± = z_s ± z_{N−1−s} (z_s alone on the middle
    row of an odd N) and E, O the odd and even parts of T U:

        (T U)_s = E_s + O_s,   (T U)_{N−1−s} = E_s − O_s,
        (Tᵀ z)_j = Σ_{s < ⌈N/2⌉} T_{sj} z^{+ (j odd) / − (j even)}_s

    — N·M multiply-adds per step for both products (one pass over the half matrix) instead
    of the 2·n_slab·M of the dense B = TᵀΦ, and the slab's ΦᵀΦ e folded into Φᵀ(… − 2z).
    Equal to the dense formulation to round-off (re-ordered sums; tested).
    """
    m = fdiag.shape[0]
    n_pad = php.shape[0]
    h = t_odd.shape[0]
    mo = t_odd.shape[1]
    o1 = 2 * K
    uf0 = f_buf[0]
    uf1 = f_buf[1]
    hf = f_buf[2]
    u0 = f_buf[14]
    u1 = f_buf[15]
    xq0 = X[:K]
    vq0 = V[:K]
    xq1 = X[o1 : o1 + K]
    vq1 = V[o1 : o1 + K]
    for k in range(K):
        u0[k] = kp * xq0[k] + cp * vq0[k]
        u1[k] = kp * xq1[k] + cp * vq1[k]
    for j in range(m):
        uf0[j] = 0.0
        uf1[j] = 0.0
    for k in range(K):
        jk = fold_j[k]
        sg = fold_sign[k]
        uf0[jk] += sg * u0[k]
        uf1[jk] += sg * u1[k]
    if ns > 0:
        u_odd = f_buf[3]
        u_even = f_buf[4]
        z = f_buf[5]
        zpl = f_buf[6]
        zmi = f_buf[7]
        y_odd = f_buf[8]
        y_even = f_buf[9]
        h_odd = f_buf[10]
        h_even = f_buf[11]
        e = f_buf[12]
        gs = f_buf[13]
        n_sl = n_seg * ns
        for q in range(mo):
            u_odd[q] = uf0[2 * q] + uf1[2 * q]
            h_odd[q] = 0.0
        for q in range(m - mo):
            u_even[q] = uf0[2 * q + 1] + uf1[2 * q + 1]
            h_even[q] = 0.0
        xs = X[slab0 : slab0 + n_sl]
        vs = V[slab0 : slab0 + n_sl]
        for i in range(n_sl):
            e[i] = kp * xs[i] + cp * vs[i]
            gs[i] = 0.0
        for s in range(n_pad):  # z = Φ e
            o = pseg[s] * ns
            es = e[o : o + ns]
            r = php[s]
            acc = 0.0
            for n in range(ns):
                acc += r[n] * es[n]
            z[s] = acc
        for s in range(h):
            sm = n_pad - 1 - s
            if sm != s:
                zpl[s] = z[s] + z[sm]
                zmi[s] = z[s] - z[sm]
            else:
                zpl[s] = z[s]
                zmi[s] = z[s]
        _half_dst_rows(t_odd, u_odd, zpl, y_odd, h_odd)
        _half_dst_rows(t_even, u_even, zmi, y_even, h_even)
        # slab modal loads Φᵀ (T U − 2 z), pad by pad (a pad and its mirror)
        for s in range(h):
            sm = n_pad - 1 - s
            f = y_odd[s] + y_even[s] - 2.0 * z[s]
            o = pseg[s] * ns
            g = gs[o : o + ns]
            r = php[s]
            for n in range(ns):
                g[n] += r[n] * f
            if sm != s:
                f = y_odd[s] - y_even[s] - 2.0 * z[sm]
                o = pseg[sm] * ns
                g = gs[o : o + ns]
                r = php[sm]
                for n in range(ns):
                    g[n] += r[n] * f
        a_s = A[slab0 : slab0 + n_sl]
        for i in range(n_sl):
            a_s[i] += gs[i]
        for q in range(mo):
            hf[2 * q] = h_odd[q]
        for q in range(m - mo):
            hf[2 * q + 1] = h_even[q]
    else:
        for j in range(m):
            hf[j] = 0.0
    # the rail modal loads per harmonic first, D_j U_j − (Tᵀz)_j (into uf), then per mode
    # (once per harmonic instead of once per mode that aliases to it)
    for j in range(m):
        uf0[j] = fdiag[j] * uf0[j] - hf[j]
        uf1[j] = fdiag[j] * uf1[j] - hf[j]
    aq0 = A[:K]
    aq1 = A[o1 : o1 + K]
    for k in range(K):
        jk = fold_j[k]
        sg = fold_sign[k]
        aq0[k] -= sg * uf0[jk]
        aq1[k] -= sg * uf1[jk]


@nb.njit(**_JIT)
def _vehicle_forces(kc, xv, fg, out):
    """out[:nv] = fg − kc·xv with the dense [K C] (nv × 2nv) of the vehicle, rows four at a
    time (xv loaded once per block; the vehicle's 57 DOFs make dense rows cheaper than a
    sparse gather)."""
    nv = kc.shape[0]
    m = kc.shape[1]
    n_full = nv - nv % 4
    for i in range(0, n_full, 4):
        r0 = kc[i]
        r1 = kc[i + 1]
        r2 = kc[i + 2]
        r3 = kc[i + 3]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for j in range(m):
            x = xv[j]
            a0 += r0[j] * x
            a1 += r1[j] * x
            a2 += r2[j] * x
            a3 += r3[j] * x
        out[i] = fg[i] - a0
        out[i + 1] = fg[i + 1] - a1
        out[i + 2] = fg[i + 2] - a2
        out[i + 3] = fg[i + 3] - a3
    for i in range(n_full, nv):
        acc = 0.0
        for j in range(m):
            acc += kc[i, j] * xv[j]
        out[i] = fg[i] - acc


@nb.njit(**_JIT)
def _rail_rotation(X, V, ow, K, theta):
    """(Σ_k cos(kθ) w_k, Σ_k cos(kθ) ẇ_k) over the K rotation coordinates w_k at offset
    ``ow`` (θ = πx/L), cos(kθ) by the recurrence cos((k+1)θ) = 2 cos θ cos(kθ) − cos((k−1)θ).
    Evaluated at the output samples only."""
    c2 = 2.0 * math.cos(theta)
    prev = 1.0
    cur = 0.5 * c2
    psi = 0.0
    psid = 0.0
    for k in range(K):
        psi += cur * X[ow + k]
        psid += cur * V[ow + k]
        nxt = c2 * cur - prev
        prev = cur
        cur = nxt
    return psi, psid


@nb.njit(**_JIT)
def _rail_sums4(X, V, K, r, zw_buf, a1, x0, shift, out):
    """For the four wheels j = r, r + 2, r + 4, r + 6 on rail r: out[0, j] = Σ_k Z_k(x_j) q̇_k
    (``zw_buf``), out[1, j], out[2, j] = Σ_k cos(k a1 x_j) (w_k, ẇ_k) (as
    :func:`_rail_rotation`, the four recurrences interleaved), x_j = x0[j] + shift."""
    oq = 2 * K * r
    ow = oq + K
    vq = V[oq : oq + K]
    xw = X[ow : ow + K]
    vw = V[ow : ow + K]
    c0 = 2.0 * math.cos(a1 * (x0[r] + shift))
    c1 = 2.0 * math.cos(a1 * (x0[r + 2] + shift))
    c2 = 2.0 * math.cos(a1 * (x0[r + 4] + shift))
    c3 = 2.0 * math.cos(a1 * (x0[r + 6] + shift))
    p0 = 1.0
    p1 = 1.0
    p2 = 1.0
    p3 = 1.0
    u0 = 0.5 * c0
    u1 = 0.5 * c1
    u2 = 0.5 * c2
    u3 = 0.5 * c3
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    v3 = 0.0
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    d0 = 0.0
    d1 = 0.0
    d2 = 0.0
    d3 = 0.0
    for k in range(K):
        qd = vq[k]
        w = xw[k]
        wd = vw[k]
        v0 += zw_buf[r, k] * qd
        v1 += zw_buf[r + 2, k] * qd
        v2 += zw_buf[r + 4, k] * qd
        v3 += zw_buf[r + 6, k] * qd
        s0 += u0 * w
        s1 += u1 * w
        s2 += u2 * w
        s3 += u3 * w
        d0 += u0 * wd
        d1 += u1 * wd
        d2 += u2 * wd
        d3 += u3 * wd
        n0 = c0 * u0 - p0
        p0 = u0
        u0 = n0
        n1 = c1 * u1 - p1
        p1 = u1
        u1 = n1
        n2 = c2 * u2 - p2
        p2 = u2
        u2 = n2
        n3 = c3 * u3 - p3
        p3 = u3
        u3 = n3
    out[0, r] = v0
    out[0, r + 2] = v1
    out[0, r + 4] = v2
    out[0, r + 6] = v3
    out[1, r] = s0
    out[1, r + 2] = s1
    out[1, r + 4] = s2
    out[1, r + 6] = s3
    out[2, r] = d0
    out[2, r + 2] = d1
    out[2, r + 4] = d2
    out[2, r + 6] = d3


@nb.njit(**_JIT)
def _chebyshev_shapes(X, K, shape_scale, a1, wheel_x0, shift, zw_buf, zr):
    """zw_buf[j, k] = c sin((k + 1) a1 x_j) and zr[j] = Σ_k zw_buf[j, k] q_k (rail j mod 2) at
    x_j = wheel_x0[j] + shift, by 8 interleaved Chebyshev recurrences held in registers
    (wheels 0, 2, 4, 6 on rail 0; 1, 3, 5, 7 on rail 1); c = ``shape_scale``."""
    xq0 = X[:K]
    xq1 = X[2 * K : 3 * K]
    th0 = a1 * (wheel_x0[0] + shift)
    c0 = 2.0 * math.cos(th0)
    s0 = math.sin(th0)
    p0 = 0.0
    za0 = 0.0
    th1 = a1 * (wheel_x0[1] + shift)
    c1 = 2.0 * math.cos(th1)
    s1 = math.sin(th1)
    p1 = 0.0
    za1 = 0.0
    th2 = a1 * (wheel_x0[2] + shift)
    c2 = 2.0 * math.cos(th2)
    s2 = math.sin(th2)
    p2 = 0.0
    za2 = 0.0
    th3 = a1 * (wheel_x0[3] + shift)
    c3 = 2.0 * math.cos(th3)
    s3 = math.sin(th3)
    p3 = 0.0
    za3 = 0.0
    th4 = a1 * (wheel_x0[4] + shift)
    c4 = 2.0 * math.cos(th4)
    s4 = math.sin(th4)
    p4 = 0.0
    za4 = 0.0
    th5 = a1 * (wheel_x0[5] + shift)
    c5 = 2.0 * math.cos(th5)
    s5 = math.sin(th5)
    p5 = 0.0
    za5 = 0.0
    th6 = a1 * (wheel_x0[6] + shift)
    c6 = 2.0 * math.cos(th6)
    s6 = math.sin(th6)
    p6 = 0.0
    za6 = 0.0
    th7 = a1 * (wheel_x0[7] + shift)
    c7 = 2.0 * math.cos(th7)
    s7 = math.sin(th7)
    p7 = 0.0
    za7 = 0.0
    for k in range(K):
        q0 = xq0[k]
        q1 = xq1[k]
        zk0 = shape_scale * s0
        zk1 = shape_scale * s1
        zk2 = shape_scale * s2
        zk3 = shape_scale * s3
        zk4 = shape_scale * s4
        zk5 = shape_scale * s5
        zk6 = shape_scale * s6
        zk7 = shape_scale * s7
        zw_buf[0, k] = zk0
        zw_buf[1, k] = zk1
        zw_buf[2, k] = zk2
        zw_buf[3, k] = zk3
        zw_buf[4, k] = zk4
        zw_buf[5, k] = zk5
        zw_buf[6, k] = zk6
        zw_buf[7, k] = zk7
        za0 += zk0 * q0
        za1 += zk1 * q1
        za2 += zk2 * q0
        za3 += zk3 * q1
        za4 += zk4 * q0
        za5 += zk5 * q1
        za6 += zk6 * q0
        za7 += zk7 * q1
        n0 = c0 * s0 - p0
        p0 = s0
        s0 = n0
        n1 = c1 * s1 - p1
        p1 = s1
        s1 = n1
        n2 = c2 * s2 - p2
        p2 = s2
        s2 = n2
        n3 = c3 * s3 - p3
        p3 = s3
        s3 = n3
        n4 = c4 * s4 - p4
        p4 = s4
        s4 = n4
        n5 = c5 * s5 - p5
        p5 = s5
        s5 = n5
        n6 = c6 * s6 - p6
        p6 = s6
        s6 = n6
        n7 = c7 * s7 - p7
        p7 = s7
        s7 = n7
    zr[0] = za0
    zr[1] = za1
    zr[2] = za2
    zr[3] = za3
    zr[4] = za4
    zr[5] = za5
    zr[6] = za6
    zr[7] = za7


@nb.njit(**_JIT)
def _seed_shapes(K, shape_scale, a1, wheel_x0, shift, zs, zc):
    """zs[j, k] = c sin((k + 1) θ_j), zc[j, k] = c cos((k + 1) θ_j), θ_j = a1 (wheel_x0[j] +
    shift), evaluated directly (the seeds of :func:`_rotate_shapes`)."""
    for j in range(8):
        th = a1 * (wheel_x0[j] + shift)
        rs = zs[j]
        rc = zc[j]
        for k in range(K):
            ang = (k + 1) * th
            rs[k] = shape_scale * math.sin(ang)
            rc[k] = shape_scale * math.cos(ang)


@nb.njit(**_JIT)
def _rotate_shapes(X, K, zs, zc, rot_c, rot_s, zr):
    """Advance the shapes at the wheels by one step of the wheels' travel Δx = v Δt:
    with δ = a1 Δx, rot_c[k] = cos((k + 1) δ), rot_s[k] = sin((k + 1) δ),

        sin((k + 1)(θ + δ)) = sin((k + 1)θ) rot_c[k] + cos((k + 1)θ) rot_s[k]
        cos((k + 1)(θ + δ)) = cos((k + 1)θ) rot_c[k] − sin((k + 1)θ) rot_s[k]

    — independent across the modes k (one vectorisable pass per wheel, no recurrence over
    k) — and zr[j] = Σ_k zs[j, k] q_k (rail j mod 2) in the same pass."""
    xq0 = X[:K]
    xq1 = X[2 * K : 3 * K]
    for j in range(8):
        q = xq0 if j % 2 == 0 else xq1
        rs = zs[j]
        rc = zc[j]
        acc = 0.0
        for k in range(K):
            sv = rs[k]
            cv = rc[k]
            sn = sv * rot_c[k] + cv * rot_s[k]
            rc[k] = cv * rot_c[k] - sv * rot_s[k]
            rs[k] = sn
            acc += sn * q[k]
        zr[j] = acc


@nb.njit(**_JIT)
def _deflections(X, K, zs, zr):
    """zr[j] = Σ_k zs[j, k] q_k (rail j mod 2)."""
    for j in range(8):
        oq = 2 * K * (j % 2)
        q = X[oq : oq + K]
        rs = zs[j]
        acc = 0.0
        for k in range(K):
            acc += rs[k] * q[k]
        zr[j] = acc


@nb.njit(**_JIT)
def _rail_sums_given(X, V, K, zs, zc, out):
    """For the 8 wheels: out[0, j] = Σ_k zs[j, k] q̇_k, out[1, j], out[2, j] = Σ_k zc[j, k]
    (w_k, ẇ_k) on rail j mod 2 (the shapes of :func:`_rotate_shapes`: c sin, c cos)."""
    for j in range(8):
        oq = 2 * K * (j % 2)
        vq = V[oq : oq + K]
        xw = X[oq + K : oq + 2 * K]
        vw = V[oq + K : oq + 2 * K]
        rs = zs[j]
        rc = zc[j]
        a = 0.0
        b = 0.0
        c = 0.0
        for k in range(K):
            a += rs[k] * vq[k]
            b += rc[k] * xw[k]
            c += rc[k] * vw[k]
        out[0, j] = a
        out[1, j] = b
        out[2, j] = c


@nb.njit(**_JIT)
def accelerations(
    X, V, t, A, P, zr, zw_buf, rd, hd,
    K, kqq, kww, kqw, cq, shape_scale, a1,
    zp, php, pseg, kp, cp, n_seg, ns, slab_w2, slab_c,
    n_fold, fdiag, fold_j, fold_sign, t_odd, t_even,
    nv, inv_mass, kc, fg, bc,
    c_h, wheel_x0, speed, radius, rough, theta0, irr, irr_dx,
    u_buf, f_buf, fv_buf,
    lat_on, li, lf, k_lat_arr, k_tor_arr, tab, xi_st, lat_irr, ug_y, ug_x, ug_xm, ug_step,
    ug_shape, ug_area, dhist, vl_minv, vl_k, vl_c, lat_res, lat_fl, lat_px, lat_py, lat_buf,
    Pz, lat_br, lat_g, shapes_given,
):  # fmt: skip
    """A = f(X, V, t); also fills the contact forces P (8,), the rail deflections zr (8,),
    the rail shapes at the wheels ``zw_buf`` (8, K), the wheel radius deviation r(θ) ``rd``
    (8,) and the rail irregularity h(x) ``hd`` (8,) at the contacts.  With ``lat_on`` the
    lateral model (``lateral_contact`` above) takes over the contact: Pz
    then holds the vertical forces on the wheels and ``lat_res`` the per-wheel results.
    With ``shapes_given`` the caller has already filled ``zw_buf`` with the shapes at the
    wheels' positions at t and ``zr`` with the rail deflections under them
    (:func:`_rotate_shapes` in :func:`run`); else they are evaluated here by the Chebyshev
    recurrence."""
    slab0 = 4 * K
    veh0 = slab0 + n_seg * ns
    # (the loops run over views of the blocks of X, V, A: indices from 0 let the compiler
    # vectorise them)
    o1 = 2 * K
    aq0 = A[:K]
    aq1 = A[o1 : o1 + K]
    # rail internal forces
    for r in range(2):
        oq = 2 * K * r
        ow = oq + K
        xq = X[oq : oq + K]
        xw = X[ow : ow + K]
        vq = V[oq : oq + K]
        aq = A[oq : oq + K]
        aw = A[ow : ow + K]
        for k in range(K):
            q = xq[k]
            w = xw[k]
            aq[k] = -kqq[k] * q + kqw[k] * w - cq[k] * vq[k]
            aw[k] = -kww[k] * w + kqw[k] * q
    # slab internal forces
    xs = X[slab0:veh0]
    vs = V[slab0:veh0]
    a_s = A[slab0:veh0]
    for g in range(n_seg):
        for n in range(ns):
            i = g * ns + n
            a_s[i] = -slab_w2[n] * xs[i] - slab_c[n] * vs[i]
    if n_fold > 0:
        _pads_folded(X, V, A, K, fdiag, fold_j, fold_sign, t_odd, t_even, php, pseg, kp, cp,
                     n_seg, ns, slab0, f_buf)  # fmt: skip
    else:
        _pads_general(X, V, A, K, zp, php, pseg, kp, cp, ns, slab0, u_buf)
    # vehicle linear forces fg − [K C]·[x; v] (``fv_buf``: nv forces, then [x; v])
    xv = fv_buf[nv:]
    xveh = X[veh0 : veh0 + nv]
    vveh = V[veh0 : veh0 + nv]
    for i in range(nv):
        xv[i] = xveh[i]
        xv[nv + i] = vveh[i]
    _vehicle_forces(kc, xv, fg, fv_buf)
    n_r = rough.shape[1]
    n_h = irr.shape[1]
    if not shapes_given:
        _chebyshev_shapes(X, K, shape_scale, a1, wheel_x0, speed * t, zw_buf, zr)
    if lat_on:
        lateral_contact(
            X, V, t, P, Pz, zr, zw_buf, rd, hd, fv_buf, lat_res,
            veh0, nv, bc, lat_br, c_h, wheel_x0, speed, radius, rough, theta0, irr, irr_dx,
            li, lf, tab, xi_st, lat_irr, ug_y, ug_x, ug_xm, ug_step, ug_shape, ug_area, dhist,
            lat_fl, lat_px, lat_py, A, lat_g, k_lat_arr, k_tor_arr, n_fold, fdiag, fold_j,
            fold_sign, zp, lat_buf,
        )  # fmt: skip
        vehicle_lateral(X, V, A, li, lf, vl_minv, vl_k, vl_c, lat_fl)
    for j in range(8):
        if lat_on:
            break
        r = j % 2
        x = wheel_x0[j] + speed * t
        z_r = zr[j]
        z_w = 0.0
        for i in range(nv):
            z_w += bc[j, i] * xveh[i]
        # wheel radius deviation at the contact angle (periodic linear interpolation)
        ang = theta0[j] + speed * t / radius
        pos = ang / (2.0 * math.pi) * n_r
        pos = pos - math.floor(pos / n_r) * n_r
        i0 = int(pos)
        if i0 >= n_r:
            i0 = n_r - 1
        fr = pos - i0
        i1 = i0 + 1
        if i1 == n_r:
            i1 = 0
        rdev = rough[j, i0] * (1.0 - fr) + rough[j, i1] * fr
        # rail irregularity
        hx = x / irr_dx
        h = 0.0
        if hx >= 0.0 and hx < n_h - 1:
            h0 = int(hx)
            fh = hx - h0
            h = irr[r, h0] * (1.0 - fh) + irr[r, h0 + 1] * fh
        rd[j] = rdev
        hd[j] = h
        delta = z_w - z_r + rdev + h
        p = 0.0
        if delta > 0.0:
            p = c_h * delta * math.sqrt(delta)
        P[j] = p
        for i in range(nv):
            fv_buf[i] -= bc[j, i] * p
    Fz = Pz if lat_on else P
    for k in range(K):
        aq0[k] += (
            Fz[0] * zw_buf[0, k] + Fz[2] * zw_buf[2, k] + Fz[4] * zw_buf[4, k]
            + Fz[6] * zw_buf[6, k]
        )  # fmt: skip
        aq1[k] += (
            Fz[1] * zw_buf[1, k] + Fz[3] * zw_buf[3, k] + Fz[5] * zw_buf[5, k]
            + Fz[7] * zw_buf[7, k]
        )  # fmt: skip
    aveh = A[veh0 : veh0 + nv]
    for i in range(nv):
        aveh[i] = fv_buf[i] * inv_mass[i]


@nb.njit(**_JIT)
def run(
    X, V, n_steps, dt, psi, phi, decim,
    K, kqq, kww, kqw, cq, shape_scale, a1,
    zp, php, pseg, kp, cp, n_seg, ns, slab_w2, slab_c,
    n_fold, fdiag, fold_j, fold_sign, t_odd, t_even,
    nv, inv_mass, kc, fg, bc, bb, br,
    c_h, wheel_x0, speed, radius, rough, theta0, irr, irr_dx, rot_scale,
    out_force, out_box, out_angle, out_rail, out_relvel, out_rot, out_rotrate, out_rough,
    out_irr, out_psi, out_psirate, p_max, p_min, loss_steps, loss_events,
    lat_on, li, lf, k_lat_arr, k_tor_arr, tab, xi_st, lat_irr, ug_y, ug_x, ug_xm, ug_step,
    ug_shape, ug_area, vl_minv, vl_k, vl_c, lat_hist,
):  # fmt: skip
    """Advance ``n_steps`` steps from (X, V) at t = 0 (X, V updated in place); write every
    ``decim``-th step (including step 0) to the ``out_*`` arrays (n_out, 8).

    ``speed`` is signed (the velocity of the car along x; < 0 runs towards x = 0), so the
    wheel angles θ_j = θ_j0 + speed·t/R decrease when the car runs the other way.  Stored per
    wheel j: contact force, axle-box acceleration (``bb`` rows), wheel angle, rail deflection
    Σ_k Z_k(x_j) q_k, the vertical relative velocity ż_w − ż_r = ``bc``·ẋ_v − Σ_k Z_k(x_j) q̇_k
    (material velocities at the contact), the wheel-seat rotation about x (``br`` rows) and
    its rate, r(θ_j) and h(x_j), and the rail's cross-section rotation under the wheel
    ψ(x_j) = Σ_k Ψ_k(x_j) w_k and its material rate ∂ψ/∂t = Σ_k Ψ_k(x_j) ẇ_k at fixed x
    (Ψ_k = ``rot_scale``·cos(a_k x), by :func:`_rail_rotation`).  With ``lat_on`` the
    lateral model's per-wheel results (``lateral_contact``, rows
    R_CX … R_DELTA) go to ``lat_hist`` (11, n_out, 8) at the same samples."""
    n = X.size
    veh0 = 4 * K + n_seg * ns
    A = np.zeros(n)
    A_prev = np.zeros(n)
    P = np.zeros(8)
    zr = np.zeros(8)
    rd = np.zeros(8)
    hd = np.zeros(8)
    zw_buf = np.zeros((8, K))  # wheel-major: each wheel's K shapes contiguous
    u_buf = np.zeros((4, K))
    f_buf = np.zeros((16, max(K, php.shape[0], n_seg * ns, 1)))
    fv_buf = np.zeros(3 * nv)
    in_loss = np.zeros(8, dtype=np.bool_)
    dhist = np.zeros((3, 8))  # δ_{n−1}, δ_{n−2}, and a flag "history present"
    lat_res = np.zeros((N_RES, 8))
    lat_fl = np.zeros(14)
    lat_px = np.zeros(max(ug_y.size, 1))
    lat_py = np.zeros(max(ug_y.size, 1))
    lat_buf = np.zeros((4, max(fdiag.shape[0], 1)))
    Pz = np.zeros(8)
    lat_g = np.zeros((8, 8))
    o_buf = np.zeros((3, 8))
    # the shapes at the wheels, c sin((k + 1)θ_j) (``zw_buf``) and c cos((k + 1)θ_j) (``zc``),
    # advanced step by step by the exact rotation of the wheels' travel (_rotate_shapes),
    # re-seeded directly every SEED_STEPS steps (the rotation's round-off grows with the
    # steps: ~1e-13 of c after SEED_STEPS)
    zc = np.zeros((8, K))
    dth = a1 * speed * dt
    rot_c = np.empty(K)
    rot_s = np.empty(K)
    for k in range(K):
        rot_c[k] = math.cos((k + 1) * dth)
        rot_s[k] = math.sin((k + 1) * dth)
    _seed_shapes(K, shape_scale, a1, wheel_x0, 0.0, zw_buf, zc)
    _deflections(X, K, zw_buf, zr)
    accelerations(
        X, V, 0.0, A, P, zr, zw_buf, rd, hd, K, kqq, kww, kqw, cq, shape_scale, a1,
        zp, php, pseg, kp, cp, n_seg, ns, slab_w2, slab_c,
        n_fold, fdiag, fold_j, fold_sign, t_odd, t_even,
        nv, inv_mass, kc, fg, bc,
        c_h, wheel_x0, speed, radius, rough, theta0, irr, irr_dx, u_buf, f_buf, fv_buf,
        lat_on, li, lf, k_lat_arr, k_tor_arr, tab, xi_st, lat_irr, ug_y, ug_x, ug_xm, ug_step,
        ug_shape, ug_area, dhist, vl_minv, vl_k, vl_c, lat_res, lat_fl, lat_px, lat_py, lat_buf,
        Pz, br, lat_g, True,
    )  # fmt: skip
    if lat_on:
        for j in range(8):
            dhist[0, j] = lat_res[R_PEN, j]
            dhist[1, j] = lat_res[R_PEN, j]
            dhist[2, j] = 1.0
    i_out = 0
    dt2 = dt * dt
    xveh = X[veh0 : veh0 + nv]
    vveh = V[veh0 : veh0 + nv]
    aveh = A[veh0 : veh0 + nv]
    for step in range(n_steps + 1):
        # bookkeeping of the state at this step
        for j in range(8):
            p = P[j]
            if p > p_max[j]:
                p_max[j] = p
            if p < p_min[j]:
                p_min[j] = p
            if p == 0.0:
                loss_steps[j] += 1
                if not in_loss[j]:
                    loss_events[j] += 1
                    in_loss[j] = True
            else:
                in_loss[j] = False
        if step % decim == 0 and i_out < out_force.shape[0]:
            t = step * dt
            for j in range(8):
                out_force[i_out, j] = P[j]
                out_rail[i_out, j] = zr[j]
                out_angle[i_out, j] = theta0[j] + speed * t / radius
                acc = 0.0
                for i in range(nv):
                    acc += bb[j, i] * aveh[i]
                out_box[i_out, j] = acc
                vw = 0.0
                rot = 0.0
                rotd = 0.0
                for i in range(nv):
                    vw += bc[j, i] * vveh[i]
                    rot += br[j, i] * xveh[i]
                    rotd += br[j, i] * vveh[i]
                out_relvel[i_out, j] = vw
                out_rot[i_out, j] = rot
                out_rotrate[i_out, j] = rotd
                out_rough[i_out, j] = rd[j]
                out_irr[i_out, j] = hd[j]
            # the rail's material velocity and cross-section rotation under the wheels: one
            # pass per rail over its modes, its four wheels interleaved
            # (the cosines are those of zc: c cos((k + 1)θ_j), hence rot_scale / c)
            _rail_sums_given(X, V, K, zw_buf, zc, o_buf)
            rs_c = rot_scale / shape_scale
            for j in range(8):
                out_relvel[i_out, j] -= o_buf[0, j]
                # (not named psi: that is the integration parameter ψ of Zhai's method)
                out_psi[i_out, j] = rs_c * o_buf[1, j]
                out_psirate[i_out, j] = rs_c * o_buf[2, j]
                if lat_on:
                    for q in range(lat_hist.shape[0]):
                        lat_hist[q, i_out, j] = lat_res[q, j]
            i_out += 1
        if step == n_steps:
            break
        if step == 0:
            c_x1, c_x2, c_v1, c_v2 = 0.5 * dt2, 0.0, dt, 0.0
        else:
            c_x1, c_x2 = (0.5 + psi) * dt2, psi * dt2
            c_v1, c_v2 = (1.0 + phi) * dt, phi * dt
        for i in range(n):
            a_n = A[i]
            X[i] += V[i] * dt + c_x1 * a_n - c_x2 * A_prev[i]
            V[i] += c_v1 * a_n - c_v2 * A_prev[i]
            A_prev[i] = a_n
        if (step + 1) % SEED_STEPS == 0:
            _seed_shapes(K, shape_scale, a1, wheel_x0, speed * ((step + 1) * dt), zw_buf, zc)
            _deflections(X, K, zw_buf, zr)
        else:
            _rotate_shapes(X, K, zw_buf, zc, rot_c, rot_s, zr)
        accelerations(
            X, V, (step + 1) * dt, A, P, zr, zw_buf, rd, hd,
            K, kqq, kww, kqw, cq, shape_scale, a1,
            zp, php, pseg, kp, cp, n_seg, ns, slab_w2, slab_c,
            n_fold, fdiag, fold_j, fold_sign, t_odd, t_even,
            nv, inv_mass, kc, fg, bc,
            c_h, wheel_x0, speed, radius, rough, theta0, irr, irr_dx, u_buf, f_buf, fv_buf,
            lat_on, li, lf, k_lat_arr, k_tor_arr, tab, xi_st, lat_irr, ug_y, ug_x, ug_xm,
            ug_step, ug_shape, ug_area, dhist, vl_minv, vl_k, vl_c, lat_res, lat_fl, lat_px,
            lat_py, lat_buf, Pz, br, lat_g, True,
        )  # fmt: skip
        if lat_on:
            for j in range(8):
                dhist[1, j] = dhist[0, j]
                dhist[0, j] = lat_res[R_PEN, j]
    return i_out
