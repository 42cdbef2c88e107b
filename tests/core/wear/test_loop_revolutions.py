"""Revolutions per iteration of the wear loop (docs/decisions/wear.md, "Revolutions per
iteration"): the default, 10 worn revolutions (15 before 2026-12-21), gives the loop's
outputs of a finer run (30 revolutions) within the stated tolerances.

Short versions of the convergence study (benchmarks/wear_loop_convergence.py), on the
quantities the loop is used for:

- the growth rate of a seeded order, as the screening<->loop agreement test measures it
  (tests/core/test_screening_timedomain.py, its own function, two iterations): order 21, the
  most unstable and the smallest rate of that test's three, within 5 % of the 30-revolution
  rate (measured −0.0894 against −0.0881 dB/1000 km, 1.5 %; order 16: 0.5 %, 25: 0.6 %);
- the study's loop (trailer car coasting, wheelset 1 with a random 0 dB polygon in orders
  1-40, ISO 3095 rail): the level change of every order 10-30 of the rough wheels over two
  iterations within 10 % of the largest change (measured 6.9 % at 10, 5.1 % at 15 revolutions:
  the residual is the same at 10 and 15, the rail-driven part's draws on rails of other
  lengths, not the revolutions) and within 0.02 dB.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.core.test_screening_timedomain import td_growth_db
from wheelpoly_core.sim import RailIrregularity, Scenario
from wheelpoly_core.trainset import car_type
from wheelpoly_core.wear.initial import initial_profiles, random_profile
from wheelpoly_core.wear.iteration import (
    WearLoopConfig,
    advance,
    rail_stock_length,
    start_wear_loop,
)

FINE = 30.0  # the finer reference: twice the old default, three times the new one


def test_default_is_ten_worn_revolutions_and_fifteen_stays_reachable():
    assert WearLoopConfig().revolutions == 10.0
    assert WearLoopConfig(revolutions=15).revolutions == 15.0


@pytest.mark.slow
def test_seeded_growth_rate_at_the_default_equals_the_finer_run():
    sc = Scenario()
    orders = np.array([21])
    default = td_growth_db(sc, 300.0, orders, revolutions=WearLoopConfig().revolutions)
    fine = td_growth_db(sc, 300.0, orders, revolutions=FINE)
    np.testing.assert_allclose(default, fine, rtol=0.05)


def _study(revolutions: float, iterations: int) -> np.ndarray:
    car = car_type("trailer")
    sc = car.scenario()
    coast = {"operating": {"traction_per_motored_wheel": 0.0, "motored_axles": []}}
    prof = initial_profiles(
        {j: random_profile([0.0] * 40, orders=range(1, 41), seed=100 + j) for j in (0, 1)}
    )
    cfg = WearLoopConfig(n_iterations=iterations, seed=1, wear=coast, revolutions=revolutions)
    rail = RailIrregularity.iso3095(rail_stock_length(sc, cfg), seed=1)
    st = advance(start_wear_loop(prof, scenario=sc, config=cfg, rail_irregularity=rail))
    lv0 = st.initial_spectrum()["level_db"][:2, 9:30]
    return st.history["level_db"][-1, :2, 9:30] - lv0  # level change of 1L, 1R, orders 10-30


@pytest.mark.slow
def test_study_loop_level_changes_at_the_default_equal_the_finer_run():
    default = _study(WearLoopConfig().revolutions, 2)
    fine = _study(FINE, 2)
    err = np.abs(default - fine)
    assert np.abs(fine).max() > 0.1  # the orders move (measured up to 0.17 dB)
    assert err.max() < 0.1 * np.abs(fine).max(), (err.max(), np.abs(fine).max())
    assert err.max() < 0.02
