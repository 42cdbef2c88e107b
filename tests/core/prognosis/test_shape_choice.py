"""The fleet's choice of growth shapes from a comparison (``shape_choice.choose_shape_set``):
the rule of its docstring on hand-made comparison rows, and ``compare_shapes``' ``n_scored``
against the backtest's own counts."""

from __future__ import annotations

import numpy as np

from wheelpoly_core.prognosis import shape_choice as sc
from wheelpoly_core.prognosis.model_choice import SHAPES


def _row(shapes, median, n=20, coverage=0.9, late=0.05):
    return {"shapes": list(shapes), "median_abs_error_km": median, "p90_abs_error_km": None,
            "late_share": None, "coverage": coverage, "recommended_late_share": late,
            "n_scored": n, "best": False}  # fmt: skip


def test_lowest_median_among_the_sets_meeting_the_targets():
    rows = [
        _row(SHAPES, 48_000.0, coverage=0.79),  # misses coverage by 1 point
        _row(["physics"], 47_000.0, late=0.22),  # too often late
        _row(["recent"], 40_800.0),
        _row(["rm_law"], 39_900.0, coverage=0.68),  # closest, but its band covers 68 %
        _row(["rate"], 41_000.0),
    ]
    c = sc.choose_shape_set(rows)
    assert c.shapes == ("recent",) and c.chosen and c.meets_targets
    assert c.spec == "recent" and c.n_scored == 20
    assert "40,800 km" in c.reason
    assert c.to_dict()["rule"] == {"min_scored": 10, "min_coverage": 0.8, "max_late": 0.1}


def test_coverage_floor_is_the_nominal_coverage_less_ten_points():
    assert sc.coverage_floor(0.05) == 0.8 == sc.MIN_COVERAGE  # the target
    assert sc.coverage_floor(0.10) == 0.7 and sc.coverage_floor(0.25) == 0.4
    assert sc.coverage_floor(0.49) == 0.0  # never negative
    c = sc.choose_shape_set([_row(["recent"], 1.0, coverage=0.75)], min_coverage=0.7)
    assert c.meets_targets and c.to_dict()["rule"]["min_coverage"] == 0.7


def test_constraints_are_inclusive_and_equals_keep_the_first():
    rows = [_row(SHAPES, 30_000.0, coverage=0.80, late=0.10), _row(["recent"], 30_000.0)]
    c = sc.choose_shape_set(rows)
    assert c.shapes == SHAPES and c.meets_targets


def test_when_no_set_meets_the_targets_the_closest_is_chosen_and_said_so():
    rows = [_row(SHAPES, 48_000.0, coverage=0.5), _row(["rm_law"], 39_900.0, late=0.3)]
    c = sc.choose_shape_set(rows)
    assert c.shapes == ("rm_law",) and c.chosen and not c.meets_targets
    assert "no set reached" in c.reason


def test_too_little_evidence_keeps_the_default():
    rows = [_row(SHAPES, 48_000.0, n=9), _row(["recent"], 10_000.0, n=9),
            _row(["rm_law"], None, n=0)]  # fmt: skip
    c = sc.choose_shape_set(rows)
    assert c.shapes == SHAPES and not c.chosen and c.n_scored == 0
    assert "most: 9" in c.reason
    # a planner of a small fleet lowers the bar explicitly
    assert sc.choose_shape_set(rows, min_scored=9).shapes == ("recent",)
    # a set scored on enough wheels but with no median (nothing crossed) is not a candidate
    assert sc.choose_shape_set([_row(["recent"], None, n=30)]).chosen is False


def test_compare_shapes_counts_the_scored_wheels():
    """``n_scored`` = hits + misses of the central crossing in the same backtest."""
    from wheelpoly_core.prognosis import skill
    from wheelpoly_core.prognosis import synthetic as sy

    ws = sy.synthetic_wheels(1, seed=2, past_alarm=True)
    hs = [sy.history_of(w) for w in ws]
    truth = {}
    for w in ws:
        c = w.crossing_mileage_km()
        truth[w.key] = skill.LawCrossing(c, w.dominant_order(c) if c is not None else None)
    kw = dict(keep_first=3, truth=truth, horizon_km=200_000.0)
    rows = skill.compare_shapes(hs, np.full(40, 0.1), candidates=[SHAPES, ["recent"]], **kw)
    for r in rows:
        run = skill.backtest_histories(hs, np.full(40, 0.1), shapes=tuple(r["shapes"]), **kw)
        p = run.forecasters["wheelpoly"]
        assert r["n_scored"] == p.n_hit + p.n_missed
        assert 0 < r["n_scored"] <= len(hs)
