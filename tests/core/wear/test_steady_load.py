"""The steady creepages' wheel load (run.steady_load): the mean static contact force of a run
to 12 significant digits, so the traction inversion is computed once per condition and
direction of a loop, not once per run (its value varies in the 15th digit between runs)."""

from __future__ import annotations

import numpy as np

from wheelpoly_core.sim import WheelRoughness
from wheelpoly_core.trainset import car_type
from wheelpoly_core.wear import run as wr
from wheelpoly_core.wear.creepage import steady_creepages
from wheelpoly_core.wear.iteration import WearLoopConfig, fitted_rail

TRACTION = {"traction_per_motored_wheel": 5e3, "motored_axles": [1, 2, 3, 4]}


def test_steady_load_is_the_same_for_other_wheels_and_the_inversion_is_reused():
    sc = fitted_rail(car_type("motor").scenario(), WearLoopConfig(revolutions=1))
    rng = np.random.default_rng(0)
    runs = []
    for k in range(2):
        rough = WheelRoughness(rng.normal(0, 3e-6, (8, 3600)), rng.uniform(0, 6, 8))
        runs.append(
            wr.simulate_run(sc, rough, speed_kmh=300.0, revolutions=1.0, start_offset_m=0.1 * k)
        )
    means = [float(np.mean(r.static_contact_force)) for r in runs]
    loads = [wr.steady_load(r.static_contact_force) for r in runs]
    assert loads[0] == loads[1]
    assert abs(loads[0] - means[0]) <= 5e-13 * means[0]
    wr._steady.cache_clear()
    first = wr.run_creepages(runs[0], sc, TRACTION)
    wr.run_creepages(runs[1], sc, TRACTION)
    assert wr._steady.cache_info().hits == 1 and wr._steady.cache_info().misses == 1
    # against the inversion at the run's own mean load: the same creepages to 1e-12
    hz = wr.contact_ellipse(sc, means[0])
    exact = steady_creepages(wr.operating_condition(TRACTION), wheel_radius=0.43,
                             normal_force=means[0], a=hz[0], b=hz[1])  # fmt: skip
    hz_r = wr.contact_ellipse(sc, loads[0])
    rounded = steady_creepages(wr.operating_condition(TRACTION), wheel_radius=0.43,
                               normal_force=loads[0], a=hz_r[0], b=hz_r[1])  # fmt: skip
    np.testing.assert_allclose(rounded.creepage_x, exact.creepage_x, rtol=1e-11)
    assert np.all(np.abs(exact.creepage_x) > 1e-5)  # traction creepage, not zero
    assert first[0].shape == runs[0].contact_force.shape
