"""The forecast service's CPU cuts (issue 17) change no document: ``_clean`` with its
matrix fast path returns what the element-by-element walk returned (values, types and
the None of every non-finite number), on the shapes a forecast document has and on the
cases that must leave the fast path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.services import forecasts as fsvc


def _old_clean(x):
    """``_clean`` before the matrix fast path (issue 17)."""
    t = type(x)
    if t is float:
        return x if math.isfinite(x) else None
    if t is list or t is tuple:
        if x and set(map(type, x)) == {float} and math.isfinite(sum(x)):
            return list(x)
        return [_old_clean(v) for v in x]
    if t is dict:
        return {str(k): _old_clean(v) for k, v in x.items()}
    if t is int or t is str or t is bool or x is None:
        return x
    if isinstance(x, np.ndarray):
        return _old_clean(x.tolist())
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return _old_clean(float(x))
    return x


def _typed(x):
    """x with the type of every leaf (1.0 and np.float64(1.0) compare equal)."""
    if isinstance(x, dict):
        return {k: _typed(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_typed(v) for v in x]
    return (type(x).__name__, x)


CASES = [
    [[1.0, 2.5], [3.0, -0.0]],  # a level matrix
    [[1.0, float("nan")], [3.0, 4.0]],  # a NaN in a row: None
    [[1.0, float("inf")]],
    [[1e308, 1e308], [1e308, 1.0]],  # finite values whose sum overflows
    [[1.0, np.float64(2.0)], [3.0, 4.0]],  # a numpy scalar: converted
    [[], []],
    [[1.0, 2.0], (3.0, 4.0)],  # a tuple row: not the fast path
    [[1.0, 2], [3.0, 4.0]],  # an int among the floats
    [[[1.0]], [[2.0]]],  # deeper nesting
    [[1.0, None], [2.0, 3.0]],
    {"level_db": [[0.5, 1.5]] * 41, "notes": ["a"], "n": np.int64(3)},
]


@pytest.mark.parametrize("case", CASES)
def test_clean_equals_the_walk_before(case):
    assert _typed(fsvc._clean(case)) == _typed(_old_clean(case))


def test_clean_of_a_forecast_document_equals_the_walk_before():
    from wheelpoly_core import prognosis as fc
    from wheelpoly_core.prognosis import synthetic as syn

    hs = [syn.history_of(w) for w in syn.synthetic_wheels(1, seed=5, families=("accelerating",))]
    out, _ = fc.forecast_fleet(hs, np.full(40, 0.05), speed_kmh=300.0, n_points=41)
    for f in out.values():
        doc = f.to_dict()
        new = fsvc._clean(doc)
        assert _typed(new) == _typed(_old_clean(doc))
        assert len(new["trajectory"]["level_db"]) == 41
