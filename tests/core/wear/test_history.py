"""The compiled FASTSIM + Archard history kernel against the per-sample numpy functions, and
the wear of a round wheel under steady creepage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.core.wear.naive import distribution_reference, history_reference
from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.wear import JENDEL_2002, wear_from_history

A0, B0, P0, R, V = 5.9e-3, 4.6e-3, 60e3, 0.43, 300 / 3.6


def _series(m: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    t = np.arange(m) / 1e4
    theta = 0.3 + V * t / R
    force = P0 * (1 + 0.6 * np.sin(2 * np.pi * 400 * t)) + rng.normal(0, 3e3, m)
    force[5:8] = 0.0  # a loss of contact
    force[9] = -10.0
    cx = 1e-3 * np.sin(2 * np.pi * 37 * t) + rng.normal(0, 2e-4, m)
    cy = -4e-4 + rng.normal(0, 3e-4, m)
    phi = 0.06 + rng.normal(0, 0.05, m)
    return theta, force, cx, cy, phi


@pytest.mark.parametrize(
    ("grid", "wear_map", "m"),
    [(12, None, 120), (12, JENDEL_2002, 120), (30, None, 25), (16, None, 60)],
)
def test_kernel_equals_numpy_reference(grid, wear_map, m):
    # (without the wear map the kernel runs its two-pass rows over strips padded to a
    # multiple of 8: grids 12 and 30 padded, 16 not)
    theta, force, cx, cy, phi = _series(m)
    kw = {"speed": V, "a0": A0, "b0": B0, "p0_force": P0, "grid": grid, "mu": 0.3}
    res = wear_from_history(theta, force, cx, cy, phi, radius=R, wear_map=wear_map, **kw)
    ref = history_reference(theta, force, cx, cy, phi, wear_map=wear_map, **kw)
    got = np.array(
        [
            res.depth,
            res.fx,
            res.fy,
            res.mz,
            res.slip_area_fraction,
            res.frictional_power,
            res.volume_per_metre,
        ]
    )
    # round-off: 1e-12 of each series' largest magnitude (the kernel sums in another order)
    for g, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-12 * np.max(np.abs(r)))
    assert np.all(got[:, [5, 6, 7, 9]] == 0.0)  # no contact: no force, no wear
    assert 0.05 < res.slip_area_fraction.mean() < 0.95  # partial slip is exercised
    grid_ref = distribution_reference(theta, ref[0], 3600)
    np.testing.assert_allclose(res.depth_on_grid, grid_ref, rtol=0, atol=1e-12 * grid_ref.max())


def test_steady_creepage_on_round_wheel_wears_uniformly():
    # constant load and creepages over exactly two revolutions: every point passes twice,
    # so the wear is uniform and no order N >= 1 rises above round-off of the mean
    m = round(2 * 2 * math.pi * R / V * 1e4)
    theta = np.linspace(1.0, 1.0 + 4 * math.pi, m)
    res = wear_from_history(
        theta, np.full(m, P0), 1e-3, -5e-4, 0.058, speed=V, radius=R, a0=A0, b0=B0, p0_force=P0
    )
    mean = res.depth_on_grid.mean()
    assert mean == pytest.approx(2 * res.depth[0], rel=1e-12)
    orders = np.abs(np.fft.rfft(res.depth_on_grid))[1:] / res.depth_on_grid.size
    assert orders.max() < 1e-13 * mean
    # the worn volume is the volume rate times the distance, and the distance is 2 turns
    assert res.distance == pytest.approx(4 * math.pi * R, rel=1e-12)
    assert res.worn_volume == pytest.approx(res.volume_per_metre[0] * res.distance, rel=1e-12)


def test_reversed_running_gives_the_same_uniform_wear():
    m = 3000
    theta = np.linspace(2.0, 2.0 - 4 * math.pi, m)
    kw = {"speed": V, "radius": R, "a0": A0, "b0": B0, "p0_force": P0}
    fwd = wear_from_history(theta[::-1], np.full(m, P0), 1e-3, 0.0, 0.0, **kw)
    rev = wear_from_history(theta, np.full(m, P0), 1e-3, 0.0, 0.0, **kw)
    np.testing.assert_allclose(rev.depth_on_grid, fwd.depth_on_grid, rtol=1e-12)


def test_semi_axes_follow_the_load():
    # at 8x the reference load the ellipse doubles (P^(1/3)); full slip then gives mu P
    theta = np.array([0.0, 1e-3])
    res = wear_from_history(
        theta, [8 * P0, 8 * P0], 0.05, 0.0, 0.0, speed=V, radius=R, a0=A0, b0=B0, p0_force=P0
    )
    assert res.fx[0] == pytest.approx(-0.3 * 8 * P0, rel=1e-12)
    assert res.settings["grid"] == 30
    assert set(res.summary()) >= {"wear_depth_mean_um", "distance_m", "worn_volume_m3"}
    assert list(res.to_pandas().columns)[:3] == ["wheel_angle_rad", "normal_force_n", "depth_m"]


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"speed": 0.0}, "speed"),
        ({"radius": -1.0}, "radius"),
        ({"a0": 0.0}, "a0"),
        ({"grid": 1}, "grid"),
        ({"creepage_x": np.zeros(3)}, "creepage_x"),
        ({"normal_force": [1.0, np.nan]}, "normal_force"),
    ],
)
def test_bad_inputs_name_the_field(kwargs, name):
    args = {
        "wheel_angle": [0.0, 1e-3],
        "normal_force": [P0, P0],
        "creepage_x": 0.0,
        "creepage_y": 0.0,
        "spin": 0.0,
        "speed": V,
        "radius": R,
        "a0": A0,
        "b0": B0,
        "p0_force": P0,
    }
    args.update(kwargs)
    with pytest.raises(InvalidParameter) as err:
        wear_from_history(**args)
    assert err.value.field == name
