"""Screening over a duty cycle (issue 14, item 1: distance-weighted over the modes).

References: each mode screened on its own through the plain screening API with a hand-built
operating condition (the car type's scenario, motored axles, force) and the distance-weighted
mean of those rates computed here; a single-mode cycle equals the plain screening; the
prior's cached table agrees with an exact evaluation within the table's interpolation error.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from wheelpoly_core import duty as d
from wheelpoly_core import trainset as t
from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.wear import OperatingCondition
from wheelpoly_core.wear import duty_screening as ds
from wheelpoly_core.wear import screening as scr

ORDERS = np.arange(10, 31)
V = 300.0
R = 0.43


def _plain(car, cond, *, speed_kmh=V, speed_distribution=None, table=None, **kw):
    """The plain screening of one operating condition on the car type's scenario (its own
    wear linearisation; the H table of ``table`` when given)."""
    sc = t.car_type(car).scenario()
    model = None
    if table is not None:
        model = dataclasses.replace(table, wear=scr.linearise_wear(sc, cond))
    if speed_distribution is None:
        return scr.growth_rates(
            ORDERS, speed_kmh, radius_m=R, scenario=sc, condition=cond, model=model, **kw
        )
    return scr.growth_rates_distribution(
        ORDERS, speed_distribution, radius_m=R, scenario=sc, condition=cond, model=model, **kw
    )


def test_duty_cycle_average_is_the_hand_weighted_mean_of_the_modes():
    f = np.unique(np.concatenate([[1.0], ORDERS * (V / 3.6) / (2 * np.pi * R)]))
    model = ds.duty_cycle_model("motor", None, speed_kmh=V, frequencies_hz=f)
    # a fixed pattern (the modes' own defaults below): the duty cycle's rate is linear in the
    # shares; the default coupled pattern is the eigenvector of the mean growth-rate matrix
    # (growth: checked against screening.growth_rates_mixture at the end)
    g = ds.growth_rates_duty_cycle(ORDERS, model=model, speed_kmh=V, radius_m=R,
                                   pattern="wheelset")  # fmt: skip
    dc = d.default_duty_cycle("motor", V)
    table = model.table  # the same H; each mode's wear linearised afresh below
    hand = np.zeros(ORDERS.size)
    for m in dc.modes:
        axles = (1, 2, 3, 4) if m.force_per_wheel_n != 0 else ()
        cond = OperatingCondition(
            motored_axles=axles, traction_per_motored_wheel=m.force_per_wheel_n
        )
        sp = _plain("motor", cond, table=table, pattern="wheelset")
        hand += m.share * sp.growth_db_per_1000km
        mine = g.modes[[x.mode for x in dc.modes].index(m.mode)]
        np.testing.assert_allclose(mine.growth_db_per_1000km, sp.growth_db_per_1000km, rtol=1e-12)
    hand /= sum(m.share for m in dc.modes)
    np.testing.assert_allclose(g.growth_db_per_1000km, hand, rtol=1e-12, atol=1e-15)
    assert g.most_unstable_order == int(ORDERS[np.argmax(hand)])
    doc = g.to_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["car_type"] == "motor" and doc["duty_cycle"]["name"] == "default"
    assert [m["mode"] for m in doc["modes"]] == ["cruise", "acceleration", "braking", "coasting"]
    assert doc["modes"][0]["force_kn"] == pytest.approx(dc.modes[0].force_per_wheel_n / 1e3)
    coupled = ds.growth_rates_duty_cycle(ORDERS, model=model, speed_kmh=V, radius_m=R)
    mix = scr.growth_rates_mixture(ORDERS, model.models, dc.shares, speed_kmh=V, radius_m=R)
    np.testing.assert_allclose(coupled.growth_db_per_1000km, mix.growth_db_per_1000km,
                               rtol=1e-12)  # fmt: skip
    # traction wears crests away on every order (Ξx = −1/R), braking grows them
    acc, brk = g.modes[1], g.modes[2]
    assert np.all(acc.growth_db_per_1000km < g.modes[3].growth_db_per_1000km)
    assert np.all(brk.growth_db_per_1000km > g.modes[3].growth_db_per_1000km)


def test_trailer_coasting_is_the_plain_screening_without_traction():
    dist = [(250.0, 0.3), (300.0, 0.7)]
    f = ORDERS[None, :] * (np.array([[250.0], [300.0]]) / 3.6) / (2 * np.pi * R)
    f = np.unique(np.concatenate([[1.0], f.ravel()]))
    model = ds.duty_cycle_model("trailer", "coasting", speed_kmh=V, frequencies_hz=f)
    g = ds.growth_rates_duty_cycle(ORDERS, model=model, speed_kmh=V, radius_m=R)
    cond = OperatingCondition(motored_axles=(), traction_per_motored_wheel=0.0)
    assert model.conditions == (cond,)
    plain = _plain("trailer", cond, table=model.table)
    np.testing.assert_allclose(g.growth_db_per_1000km, plain.growth_db_per_1000km, rtol=1e-12)
    assert g.most_unstable_order == plain.most_unstable_order
    # with a speed distribution: the same per-mode path as growth_rates_distribution
    gd = ds.growth_rates_duty_cycle(ORDERS, model=model, speed_distribution=dist, radius_m=R)
    pd = _plain("trailer", cond, speed_distribution=dist, table=model.table)
    np.testing.assert_allclose(gd.growth_db_per_1000km, pd.growth_db_per_1000km, rtol=1e-12)
    assert ds.cruise_speed_kmh(speed_distribution=dist) == pytest.approx(285.0)


def test_trailer_traction_row_is_refused():
    dc = d.read_duty_cycle_csv("mode,share,force_kn\ncruise,1,1.5\n", "c.csv")
    with pytest.raises(InvalidParameter, match="trailer car has no motored axle"):
        ds.growth_rates_duty_cycle(ORDERS, dc, car_type="trailer", speed_kmh=V)


def test_prior_reuses_its_model_and_matches_the_exact_evaluation(monkeypatch):
    # the process-wide model cache starts empty here: a model another test built in this
    # worker (e.g. a trailer coasting, one mode) must not be the one inspected below
    monkeypatch.setattr(ds, "_MODELS", {})
    kw = {"speed_kmh": V, "max_order": 30}
    g1 = ds.car_type_growth("trailer", ORDERS, radius_m=0.42, **kw)
    n_models = len(ds._MODELS)
    g2 = ds.car_type_growth("trailer", ORDERS, radius_m=0.41, **kw)
    assert len(ds._MODELS) == n_models  # the same model served the second wheel
    exact = ds.growth_rates_duty_cycle(ORDERS, None, car_type="trailer", speed_kmh=V, radius_m=0.42)
    # 2 Hz table and the force-interpolated linearisations vs the exact evaluation, per mode
    for a, b in zip(g1.modes, exact.modes, strict=True):
        scale = np.max(np.abs(b.growth_db_per_1000km))
        assert np.max(np.abs(a.growth_db_per_1000km - b.growth_db_per_1000km)) < 0.01 * scale
    prior = next(m for m in ds._MODELS.values() if m.car_type == "trailer")
    sources = [m.wear.source for m in prior.models]
    assert sources.count("fastsim (interpolated in the force)") == 1  # braking; 0 N exact
    assert not np.allclose(g1.growth_db_per_1000km, g2.growth_db_per_1000km)
    src = ds.car_type_growth_source("trailer", **kw)
    np.testing.assert_allclose(src(ORDERS, 0.42), g1.growth_db_per_1000km, rtol=1e-12)
    assert src.mode == "screening" and src.car_type == "trailer"
    with pytest.raises(InvalidParameter, match="below the table"):
        src(ORDERS, 0.30)
    with pytest.raises(InvalidParameter, match="either speed_kmh or speed_distribution"):
        ds.car_type_growth_source("motor")
