"""Pieces of the compiled step against plain-numpy formulations of the same algebra.

The kernel's pad fold applies the DST-II matrix by its mirror symmetry (half the rows, odd and
even harmonics apart) and the slab's ΦᵀΦ term through the pad space; the vehicle forces use
the dense [K C]; the rail's velocity and cross-section rotation at the output samples run
four interleaved recurrences per rail.  Each is compared here with the dense product it
replaces (the previous formulation: B = TᵀΦ, ΦᵀΦ, the CSR rows, one recurrence per wheel)
on random states, to 1e-12 of the largest entry (only the order of the sums differs)."""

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
