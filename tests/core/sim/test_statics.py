"""Static equilibrium of the coupled system (physics.md §4 statics checks)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.core.sim import naive
from wheelpoly_core.sim import Scenario
from wheelpoly_core.sim.integrate import build_system, static_equilibrium
from wheelpoly_core.sim.track import winkler_deflection


def _static(scenario):
    system = build_system(scenario, speed_kmh=100.0, revolutions=1.0)
    u, p = static_equilibrium(system, 0.0)
    return system, u, p


def _weight(system):
    v = system.scenario.vehicle
    m = system.vehicle.mass
    wheelset = m[system.vehicle.dof_names.index("wheelset1.z")]
    return (v.car_body_mass + 2 * v.bogie_mass + 4 * wheelset) * v.gravity


@pytest.mark.parametrize("rigid_slab", [True, False])
def test_wheel_loads_match_weight_distribution(rigid_slab):
    # Symmetric car: every wheel carries W/8 (rel 5e-3: pad positions under the wheels differ,
    # the primary springs redistribute a few N); the loads sum to W (rel 1e-9).
    scenario = Scenario().with_overrides(
        {"track.rail_length": 36.54, "track.rigid_slab": rigid_slab, "numerics.end_margin": 4.0}
    )
    system, _u, p = _static(scenario)
    w = _weight(system)
    assert p.sum() == pytest.approx(w, rel=1e-9)
    np.testing.assert_allclose(p, w / 8, rtol=5e-3)
    assert w / 8 == pytest.approx(60e3, rel=1e-3)  # physics.md default static wheel load


def test_hertz_approach_in_static_state():
    # wheel contact point minus rail = (P/C_H)^(2/3) with P = W/8 (rel 5e-3 · 2/3).
    system, u, _p = _static(
        Scenario().with_overrides({"track.rail_length": 36.54, "numerics.end_margin": 4.0})
    )
    nt = system.n_track
    z_wheel = system.vehicle.B_contact @ u[nt:]
    x = system.wheel_positions(0.0)
    z_rail = np.array([system.track.contact_row(x[j], j % 2) @ u[:nt] for j in range(8)])
    delta_ref = (_weight(system) / 8 / system.c_h) ** (2 / 3)
    np.testing.assert_allclose(z_wheel - z_rail, delta_ref, rtol=4e-3)


def test_rail_deflection_vs_discrete_support_fe_and_winkler():
    # Rigid slab: modal rail deflection under each wheel vs (a) an exact-element Timoshenko FE
    # of the same rail on the same discrete pads with the same four loads (rel 3 %: modal
    # truncation at 3 kHz), (b) the Winkler estimate w0 = Pβ/(2k) (rel 10 %: discrete
    # supports, shear, the neighbouring wheel 2.5 m away).
    scenario = Scenario().with_overrides(
        {"track.rail_length": 36.54, "track.rigid_slab": True, "numerics.end_margin": 4.0}
    )
    system, u, p = _static(scenario)
    nt = system.n_track
    x = system.wheel_positions(0.0)
    z_rail = np.array([system.track.contact_row(x[j], j % 2) @ u[:nt] for j in range(8)])
    xn, w = naive.timoshenko_static_fe(scenario.track, {x[j]: p[j] for j in range(0, 8, 2)})
    fe_under = np.array([w[np.argmin(np.abs(xn - x[j]))] for j in range(0, 8, 2)])
    np.testing.assert_allclose(z_rail[0::2], fe_under, rtol=3e-2)
    w0 = winkler_deflection(60e3, scenario.track)
    np.testing.assert_allclose(z_rail, w0, rtol=0.10)
    assert 0.5e-3 < w0 < 1.5e-3


def test_statics_one_step_away_with_the_factor_of_t0_is_the_same_root():
    """initial_state's ±Δt solves reuse the factor of t = 0 (inexact Newton matrix, exact
    residual): same root as an own-factor solve to the step tolerance (u: 1e-12 of its
    largest entry, P: 1e-10 relative), and a time far from the factor's falls back to an own
    factor (identical result)."""
    from wheelpoly_core.sim import WheelRoughness
    from wheelpoly_core.sim.integrate import _static_solve

    rng = np.random.default_rng(3)
    rough = WheelRoughness(rng.normal(0, 5e-6, (8, 720)), rng.uniform(0, 2 * np.pi, 8))
    scenario = Scenario().with_overrides({"track.rail_length": 36.54, "numerics.end_margin": 4.0})
    system = build_system(scenario, speed_kmh=300.0, revolutions=1.0, roughness=rough)
    dt = scenario.numerics.dt
    u0, _p0, factor = _static_solve(system, 0.0, None)
    for t in (dt, -dt, 2000 * dt):  # one step either way; 0.17 m away (the fallback)
        ref_u, ref_p = static_equilibrium(system, t, u0)
        u, p, used = _static_solve(system, t, u0, factor)
        assert (used is factor) == (abs(t) == dt)
        assert np.max(np.abs(u - ref_u)) <= 1e-12 * np.max(np.abs(ref_u))
        np.testing.assert_allclose(p, ref_p, rtol=1e-10)


@pytest.mark.parametrize("rigid_slab", [True, False])
def test_block_solver_is_the_dense_solve_of_the_statics_matrix(rigid_slab, monkeypatch):
    """The statics' solver (the track's own factor, vehicle eliminated, push-through for the
    contacts) against numpy's dense solve of A = K + Gᵀk₀G (rel 1e-11), and the static state
    with it against the same with a plain Cholesky factor of A (the fallback; rel 1e-10)."""
    from wheelpoly_core.sim import integrate

    scenario = Scenario().with_overrides(
        {"track.rail_length": 36.54, "track.rigid_slab": rigid_slab, "numerics.end_margin": 4.0}
    )
    system = build_system(scenario, speed_kmh=300.0, revolutions=1.0)
    g = system.contact_matrix(0.0)
    solve, w, _s, _g, k, k0 = integrate._static_factor(system, g)
    a = system.stiffness() + g.T @ (k0[:, None] * g)
    u_test = np.random.default_rng(6).normal(size=system.size)  # the block K u of the factor
    ku = system.stiffness() @ u_test
    np.testing.assert_allclose(k @ u_test, ku, rtol=0, atol=1e-13 * np.abs(ku).max())
    rhs = np.random.default_rng(5).normal(size=(system.size, 3))
    ref = np.linalg.solve(a, rhs)
    assert np.max(np.abs(solve(rhs) - ref)) <= 1e-11 * np.max(np.abs(ref))
    ref_w = np.linalg.solve(a, g.T)
    assert np.max(np.abs(w - ref_w)) <= 1e-11 * np.max(np.abs(ref_w))
    u, p = static_equilibrium(system, 0.0)
    monkeypatch.setattr(integrate, "_track_factor", lambda track: None)
    u_ref, p_ref = static_equilibrium(system, 0.0)
    assert np.max(np.abs(u - u_ref)) <= 1e-10 * np.max(np.abs(u_ref))
    np.testing.assert_allclose(p, p_ref, rtol=1e-10)


@pytest.mark.parametrize("length", [36.54, 85.05])
def test_track_block_solver_is_the_dense_cholesky_solve(length):
    """The track's solver by its blocks (the two rails' equal blocks R, the slab's Schur
    complement; ``integrate._TrackSolver``) against the dense Cholesky solve of K_t it
    replaces, and its K_t u against the dense product, on random right-hand sides: rel 1e-13
    (measured ~4e-16 at the study's 85.05 m, N = 1 364).  A rigid slab (no slab block) keeps
    the dense factor."""
    import scipy.linalg

    from wheelpoly_core.sim import integrate

    sc = Scenario().with_overrides({"track.rail_length": length, "numerics.end_margin": 4.0})
    system = build_system(sc, speed_kmh=300.0, revolutions=1.0)
    kt = system.track.K
    solver = integrate._TrackSolver.build(system.track)
    assert solver is not None
    assert isinstance(integrate._track_factor(system.track), integrate._TrackSolver)
    y = np.random.default_rng(3).normal(size=(kt.shape[0], 4))
    ref = scipy.linalg.cho_solve(scipy.linalg.cho_factor(kt), y)
    for got, want in ((solver.solve(y), ref), (solver.solve(y[:, 1]), ref[:, 1])):
        assert np.max(np.abs(got - want)) <= 1e-13 * np.max(np.abs(want))
    ku = kt @ y[:, 2]
    assert np.max(np.abs(solver @ y[:, 2] - ku)) <= 1e-13 * np.max(np.abs(ku))
    rigid = Scenario().with_overrides(
        {"track.rail_length": length, "track.rigid_slab": True, "numerics.end_margin": 4.0}
    )
    rs = build_system(rigid, speed_kmh=300.0, revolutions=1.0)
    assert integrate._TrackSolver.build(rs.track) is None
    assert isinstance(integrate._track_factor(rs.track), integrate._DenseTrackSolver)
