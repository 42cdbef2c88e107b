"""Hertz contact vs closed forms and the empirical constant (physics.md §3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.sim.contact import (
    empirical_hertz_constant,
    hertz_constant,
    hertz_contact,
    hertz_force,
    hertz_stiffness,
    static_approach,
)
from wheelpoly_core.sim.scenario import Contact


def test_circular_limit_matches_sphere_on_plane():
    # Equal curvatures (rail crown radius = wheel radius, straight tread): sphere of radius R
    # on a plane, Johnson eq. 4.22-4.23: a = (3PR/(4E*))^(1/3), δ = a²/R; rel 1e-9.
    R, P = 0.43, 6e4
    c = Contact(rail_transverse_radius=R)
    hc = hertz_contact(P, R, c)
    e_star = c.youngs_modulus / (2 * (1 - c.poisson_ratio**2))
    a = (3 * P * R / (4 * e_star)) ** (1 / 3)
    assert hc.a == pytest.approx(a, rel=1e-9) and hc.b == pytest.approx(a, rel=1e-9)
    assert hc.delta == pytest.approx(a * a / R, rel=1e-9)


def test_nearly_circular_ellipse_converges_to_circle():
    # Continuity of the elliptic solution at e -> 0 (rel 1e-4).
    R, P = 0.43, 6e4
    circ = hertz_contact(P, R, Contact(rail_transverse_radius=R))
    near = hertz_contact(P, R, Contact(rail_transverse_radius=R * (1 - 1e-6)))
    assert near.delta == pytest.approx(circ.delta, rel=1e-4)
    assert near.a == pytest.approx(circ.a, rel=1e-4)


def test_default_ellipse_is_consistent():
    # Default wheel R = 0.43 m on a 0.30 m crown: a along x (A = 1/0.86 < B = 1/0.6), the
    # load integral P = 2/3 π a b p0 and δ ∝ P^(2/3) (rel 1e-9); C_H independent of load.
    c = Contact()
    h1, h2 = hertz_contact(6e4, 0.43, c), hertz_contact(1.2e5, 0.43, c)
    assert h1.a > h1.b
    assert 2 / 3 * math.pi * h1.a * h1.b * h1.p0 == pytest.approx(6e4, rel=1e-9)
    assert h2.delta / h1.delta == pytest.approx(2 ** (2 / 3), rel=1e-9)
    assert h1.c_h == pytest.approx(h2.c_h, rel=1e-9)
    # published order of magnitude for a high-speed wheel: a few mm semi-axes, ~1 GPa
    assert 3e-3 < h1.b < h1.a < 9e-3 and 0.7e9 < h1.p0 < 1.4e9


def test_cross_check_with_empirical_constant():
    # G = 4.57 R^-0.149 1e-8 (new conical tread) vs Hertz theory with a 300 mm crown: the
    # two C_H agree within 15 % (they are 7 % apart for R = 0.43 m).
    c_h = hertz_constant(0.43, Contact())
    c_e = empirical_hertz_constant(0.43)
    assert c_e == pytest.approx((4.57 * 0.43**-0.149 * 1e-8) ** -1.5, rel=1e-12)
    assert c_h == pytest.approx(c_e, rel=0.15)


def test_force_law_and_loss_of_contact():
    c_h = 9e10
    d = np.array([-1e-5, 0.0, 1e-5, 5e-5])
    p = hertz_force(d, c_h)
    assert p[0] == 0.0 and p[1] == 0.0
    np.testing.assert_allclose(p[2:], c_h * d[2:] ** 1.5, rtol=1e-14)
    assert static_approach(6e4, c_h) == pytest.approx((6e4 / c_h) ** (2 / 3))
    # linear stiffness = numerical derivative (rel 1e-6)
    dd = static_approach(6e4, c_h)
    num = (hertz_force(dd * (1 + 1e-7), c_h) - hertz_force(dd * (1 - 1e-7), c_h)) / (2e-7 * dd)
    assert hertz_stiffness(6e4, c_h) == pytest.approx(float(num), rel=1e-6)


def test_override_and_errors():
    assert hertz_constant(0.43, Contact(hertz_constant=1e11)) == 1e11
    with pytest.raises(InvalidParameter, match="load"):
        hertz_contact(0.0, 0.43, Contact())
    with pytest.raises(InvalidParameter, match=r"contact\.poisson_ratio"):
        Contact(poisson_ratio=0.6)
