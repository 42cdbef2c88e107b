"""Pieces of the compiled step against plain-numpy formulations of the same algebra.

The kernel's pad fold applies the DST-II matrix by its mirror symmetry (half the rows, odd and
even harmonics apart) and the slab's ΦᵀΦ term through the pad space; the vehicle forces use
the dense [K C]; the rail's velocity and cross-section rotation at the output samples run
four interleaved recurrences per rail.  Each is compared here with the dense product it
replaces (the previous formulation: B = TᵀΦ, ΦᵀΦ, the CSR rows, one recurrence per wheel)
on random states, to 1e-12 of the largest entry (only the order of the sums differs).  The
run's rail shapes at the wheels, advanced by the per-step rotation of the wheels' travel and
re-seeded every SEED_STEPS steps, are compared with np.sin/np.cos, with the Chebyshev
recurrence they replace, and (a whole run across the re-seeds) with the plain-numpy step."""

from __future__ import annotations

import numpy as np
import pytest

from wheelpoly_core.sim import Scenario, _kernels
from wheelpoly_core.sim.integrate import build_system


def _system(length, n_modes=None, rigid=False):
    sc = Scenario().with_overrides(
        {"track.rail_length": length, "track.rigid_slab": rigid, "numerics.end_margin": 4.0}
    )
    return build_system(sc, speed_kmh=300.0, revolutions=1.0, n_rail_modes=n_modes)


def _dense_fold(ka, n_pad, X, V):
    """A of the rail bending and slab coordinates from the pads, dense (T, Φ in full)."""
    K, kp, cp, ns, n_seg = ka["K"], ka["kp"], ka["cp"], ka["ns"], ka["n_seg"]
    m = ka["fdiag"].size
    c = ka["shape_scale"]
    theta = np.pi * (np.arange(n_pad) + 0.5) / n_pad
    t = c * np.sin(np.outer(theta, np.arange(1, m + 1)))  # (N, M)
    phi = np.zeros((n_pad, n_seg * ns))
    for s in range(n_pad):
        o = ka["pseg"][s] * ns
        phi[s, o : o + ns] = ka["php"][s]
    np.testing.assert_allclose(t.T @ t, np.diag(ka["fdiag"]), atol=1e-12 * c * c * n_pad)
    slab0 = 4 * K
    e = kp * X[slab0 : slab0 + n_seg * ns] + cp * V[slab0 : slab0 + n_seg * ns]
    A = np.zeros_like(X)
    us = np.zeros(m)
    for r in range(2):
        o = 2 * K * r
        u = kp * X[o : o + K] + cp * V[o : o + K]
        U = np.zeros(m)
        np.add.at(U, ka["fold_j"], ka["fold_sign"] * u)
        us += U
        h = (t.T @ phi) @ e  # B e
        A[o : o + K] = -ka["fold_sign"] * (ka["fdiag"] * U - h)[ka["fold_j"]]
    if ns > 0:
        A[slab0 : slab0 + n_seg * ns] = (phi.T @ t) @ us - 2.0 * (phi.T @ phi) @ e
    return A


@pytest.mark.parametrize(
    ("length", "n_modes", "rigid"),
    [
        (36.54, None, False),  # N = 58 (even), M = N
        (37.17, None, False),  # N = 59 (odd: a middle pad row)
        (37.17, 40, False),  # M = K < N, odd M
        (36.54, 41, False),  # M = K < N, odd M, even N
        (36.54, None, True),  # rigid slab: no slab coordinates
    ],
)
def test_half_dst_fold_equals_the_dense_formulation(length, n_modes, rigid):
    system = _system(length, n_modes, rigid)
    n_pad = system.aligned_pads
    assert n_pad == round(length / 0.63)
    ka = system.kernel_arrays()
    rng = np.random.default_rng(3)
    n = system.size
    X = rng.standard_normal(n) * 1e-4
    V = rng.standard_normal(n) * 1e-2
    K, ns, n_seg = ka["K"], ka["ns"], ka["n_seg"]
    A = np.zeros(n)
    f_buf = np.zeros((16, max(K, n_pad, n_seg * ns, 1)))
    _kernels._pads_folded(X, V, A, K, ka["fdiag"], ka["fold_j"], ka["fold_sign"], ka["t_odd"],
                          ka["t_even"], ka["php"], ka["pseg"], ka["kp"], ka["cp"], n_seg, ns,
                          4 * K, f_buf)  # fmt: skip
    ref = _dense_fold(ka, n_pad, X, V)
    blocks = {"rail 0": slice(0, K), "rail 1": slice(2 * K, 3 * K)}
    if ns > 0:
        blocks["slab"] = slice(4 * K, 4 * K + n_seg * ns)
    for name, b in blocks.items():
        scale = np.abs(ref[b]).max()
        assert scale > 0, name
        np.testing.assert_allclose(A[b], ref[b], rtol=0, atol=1e-12 * scale, err_msg=name)
    # the rotation coordinates and the vehicle are not touched
    assert not np.any(A[K : 2 * K]) and not np.any(A[4 * K + n_seg * ns :])


def test_dense_vehicle_rows_equal_the_sparse_products():
    system = _system(36.54)
    ka = system.kernel_arrays()
    nv = ka["nv"]
    rng = np.random.default_rng(5)
    x, v = rng.standard_normal(nv), rng.standard_normal(nv)
    out = np.zeros(nv)
    _kernels._vehicle_forces(ka["kc"], np.r_[x, v], ka["fg"], out)
    ref = ka["fg"] - ka["kv"] @ x - ka["cv"] @ v
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_interleaved_rail_sums_equal_one_recurrence_per_wheel():
    # _rail_sums4 against the single-wheel recurrence _rail_rotation and against np.cos /
    # the stored shapes, at wheel positions spread over the rail (θ near 0 and near π too)
    K = 296
    rng = np.random.default_rng(7)
    X = rng.standard_normal(4 * K + 10)
    V = rng.standard_normal(4 * K + 10)
    a1 = np.pi / 85.05
    x0 = np.array([0.01, 3.0, 20.0, 42.5, 60.0, 77.0, 84.9, 85.04])
    shift = 0.37
    zw = rng.standard_normal((8, K))  # the kernel's wheel-major shapes
    out = np.zeros((3, 8))
    for r in range(2):
        _kernels._rail_sums4(X, V, K, r, zw, a1, x0, shift, out)
    k = np.arange(1, K + 1)
    for j in range(8):
        o = 2 * K * (j % 2)
        theta = a1 * (x0[j] + shift)
        psi, psid = _kernels._rail_rotation(X, V, o + K, K, theta)
        np.testing.assert_allclose(out[1, j], psi, rtol=0, atol=1e-13 * np.abs(X).sum())
        np.testing.assert_allclose(out[2, j], psid, rtol=0, atol=1e-13 * np.abs(V).sum())
        cos = np.cos(k * theta)
        np.testing.assert_allclose(out[1, j], cos @ X[o + K : o + 2 * K], atol=1e-11 * K)
        np.testing.assert_allclose(out[2, j], cos @ V[o + K : o + 2 * K], atol=1e-11 * K)
        np.testing.assert_allclose(out[0, j], zw[j] @ V[o : o + K], atol=1e-12 * K)


def _direct_shapes(c, a1, x0, shift, K):
    theta = a1 * (np.asarray(x0) + shift)
    k = np.arange(1, K + 1)
    return c * np.sin(np.outer(theta, k)), c * np.cos(np.outer(theta, k))


def test_rotated_shapes_equal_the_direct_sines_and_the_chebyshev_recurrence():
    # The run advances the shapes at the wheels c sin((k+1)θ_j), c cos((k+1)θ_j) by the exact
    # rotation of one step's travel (_rotate_shapes), re-seeded directly every SEED_STEPS
    # steps; the step formerly evaluated them by the Chebyshev recurrence in k
    # (_chebyshev_shapes, kept).  The study's K = 296 modes on 85.05 m, v Δt = 300 km/h ·
    # 2e-5 s, wheels spread over the rail (θ near 0 and π too): after SEED_STEPS rotations
    # both shapes and the deflections Σ_k Z_k q_k agree with np.sin/np.cos of the exact
    # positions to 1e-12 of c (measured 1.7e-13: the size of the reference's own rounding of
    # (k+1)θ), and the old recurrence agrees with np.sin to 1e-11 of c (measured 9e-14).
    K = 296
    c = 0.019692381581058557
    a1 = np.pi / 85.05
    dx = 300.0 / 3.6 * 2e-5
    x0 = np.array([0.01, 3.0, 20.0, 42.5, 60.0, 77.0, 84.9, 85.04])
    rng = np.random.default_rng(11)
    X = rng.standard_normal(4 * K + 10)
    zs = np.zeros((8, K))
    zc = np.zeros((8, K))
    _kernels._seed_shapes(K, c, a1, x0, 0.0, zs, zc)
    s_ref, c_ref = _direct_shapes(c, a1, x0, 0.0, K)
    np.testing.assert_allclose(zs, s_ref, rtol=0, atol=1e-15 * c)
    np.testing.assert_allclose(zc, c_ref, rtol=0, atol=1e-15 * c)
    k = np.arange(1, K + 1)
    rot_c = np.cos(k * a1 * dx)
    rot_s = np.sin(k * a1 * dx)
    zr = np.zeros(8)
    n = _kernels.SEED_STEPS
    for _ in range(n):
        _kernels._rotate_shapes(X, K, zs, zc, rot_c, rot_s, zr)
    s_ref, c_ref = _direct_shapes(c, a1, x0, n * dx, K)
    np.testing.assert_allclose(zs, s_ref, rtol=0, atol=1e-12 * c)
    np.testing.assert_allclose(zc, c_ref, rtol=0, atol=1e-12 * c)
    q = [X[:K], X[2 * K : 3 * K]]
    zr_ref = np.array([s_ref[j] @ q[j % 2] for j in range(8)])
    np.testing.assert_allclose(zr, zr_ref, rtol=0, atol=1e-12 * c * np.abs(X).sum())
    zr2 = np.zeros(8)
    _kernels._deflections(X, K, zs, zr2)
    np.testing.assert_allclose(zr2, zr, rtol=0, atol=1e-13 * c * np.abs(X).sum())
    # the formulation it replaces: the Chebyshev recurrence at the same positions
    zw_old = np.zeros((8, K))
    zr_old = np.zeros(8)
    _kernels._chebyshev_shapes(X, K, c, a1, x0, n * dx, zw_old, zr_old)
    np.testing.assert_allclose(zw_old, s_ref, rtol=0, atol=1e-11 * c)
    np.testing.assert_allclose(zs, zw_old, rtol=0, atol=1e-11 * c)
    np.testing.assert_allclose(zr, zr_old, rtol=0, atol=1e-11 * c * np.abs(X).sum())


def test_rail_sums_of_the_given_shapes_equal_the_interleaved_recurrences():
    # The output samples' rail velocity and rotation sums from the rotated shapes
    # (_rail_sums_given: dot products with c sin, c cos) against the recurrences they replace
    # (_rail_sums4) at the same positions, to 1e-11 (the recurrences' own round-off).
    K = 296
    c = 0.019692381581058557
    a1 = np.pi / 85.05
    x0 = np.array([0.01, 3.0, 20.0, 42.5, 60.0, 77.0, 84.9, 85.04])
    shift = 0.37
    rng = np.random.default_rng(5)
    X = rng.standard_normal(4 * K + 10)
    V = rng.standard_normal(4 * K + 10)
    zs = np.zeros((8, K))
    zc = np.zeros((8, K))
    _kernels._seed_shapes(K, c, a1, x0, shift, zs, zc)
    got = np.zeros((3, 8))
    _kernels._rail_sums_given(X, V, K, zs, zc, got)
    old = np.zeros((3, 8))
    for r in range(2):
        _kernels._rail_sums4(X, V, K, r, zs, a1, x0, shift, old)
    np.testing.assert_allclose(got[0], old[0], rtol=0, atol=1e-13 * c * np.abs(V).sum())
    np.testing.assert_allclose(got[1] / c, old[1], rtol=0, atol=1e-11 * np.abs(X).sum())
    np.testing.assert_allclose(got[2] / c, old[2], rtol=0, atol=1e-11 * np.abs(V).sum())


def test_run_across_the_shape_reseeds_matches_numpy():
    # The compiled run (rotated shapes, re-seeded at SEED_STEPS) against the plain-numpy step
    # (np.sin / np.cos of the wheels' exact positions every step) over 2.3 × SEED_STEPS steps
    # of an 85.05 m track (the study's 296 modes): every history to 1e-10 of its peak (the
    # numba/numpy comparisons' tolerance elsewhere: re-ordered sums), same contact losses.
    from wheelpoly_core.sim import harmonic, wheel_roughness
    from wheelpoly_core.sim.integrate import initial_state, run_compiled, run_numpy

    rough = wheel_roughness({"1L": harmonic(20, 3e-5), "1R": harmonic(23, 3e-5)})
    sc = Scenario().with_overrides({"track.rail_length": 85.05, "numerics.end_margin": 4.0})
    system = build_system(sc, speed_kmh=300.0, revolutions=2.0, roughness=rough)
    assert system.kernel_arrays()["K"] == 296
    n = int(2.3 * _kernels.SEED_STEPS)
    x0, v0, _ = initial_state(system)
    a, _ = run_compiled(system, x0.copy(), v0.copy(), n_steps=n)
    b, _, _ = run_numpy(system, x0.copy(), v0.copy(), n)
    assert np.ptp(b["out_force"][:, 0]) > 1e3
    keys = ("out_force", "out_box", "out_rail", "out_relvel", "out_rot", "out_rotrate")
    keys += ("out_psi", "out_psirate", "p_max", "p_min")
    for key in keys:
        scale = np.abs(b[key]).max()
        np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-10 * scale, err_msg=key)
    np.testing.assert_array_equal(a["loss_steps"], b["loss_steps"])
