"""The fleet's choice of growth shapes from its own backtest of the distance to the alarm.

A forecast weighs its candidate shapes by their held-out errors of the *next profiles' levels*
(:mod:`~wheelpoly_core.prognosis.model_choice`); the alarm is a long extrapolation, where a
shape's bias matters more than its short-range fit (docs/decisions/prognosis_backtest.md,
"Each candidate alone").  This module chooses *which* shapes a fleet's forecasts may weigh,
from :func:`~wheelpoly_core.prognosis.skill.compare_shapes` — the same split of the fleet's
histories forecast once per candidate set (every shape together, each shape alone) and scored
on the distance to the alarm against the hidden profiles:

1. **Enough evidence**: a set is considered only when scored on at least ``min_scored``
   wheels whose truth crosses within the horizon (hits + misses), so that a handful of
   wheels cannot move a fleet's forecasts.  None scored: the default set, said so.
2. **The issue's targets as constraints**: of those, the sets whose band covers the truth on
   ≥ ``min_coverage`` of the wheels — the band's nominal coverage 1 − 2r less 10 points
   (:func:`coverage_floor`: 80 % for the 5–95 % band, the issue's target, 70 % for the
   service's default 10–90 %) — and whose recommendation is late by more than 20 % of the
   remaining distance on ≤ ``max_late`` (10 %) of them.
3. **Then the closest**: the lowest median |error| of the central crossing among the sets of
   step 2 (all scored sets when none meets the constraints, said so); of equals the first in
   the comparison's order, which starts with the default "every shape".

Nothing is tuned on the result: the rule is fixed before any fleet is seen, and the numbers
it compares are the fleet's own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "COVERAGE_SHORTFALL",
    "MAX_LATE",
    "MIN_COVERAGE",
    "MIN_SCORED",
    "ShapeChoice",
    "choose_shape_set",
    "coverage_floor",
]

#: Fewest wheels crossing within the horizon a set must be scored on to be chosen.
MIN_SCORED = 10
#: Points of coverage a chosen set's band may fall short of its nominal coverage (the issue's
#: target: ≥ 80 % for a nominal 90 % band).
COVERAGE_SHORTFALL = 0.10


def coverage_floor(risk: float) -> float:
    """Coverage a chosen set's (r, 1 − r) band must reach: 1 − 2r − 0.10."""
    return round(max(0.0, 1.0 - 2.0 * float(risk) - COVERAGE_SHORTFALL), 6)


#: Band coverage a chosen set must reach at the 5–95 % band (:func:`coverage_floor`).
MIN_COVERAGE = coverage_floor(0.05)
#: Largest share of recommendations late by > 20 % of the remaining distance.
MAX_LATE = 0.10


@dataclass(frozen=True)
class ShapeChoice:
    """The chosen candidate shapes and why (module docstring)."""

    shapes: tuple[str, ...]
    chosen: bool  # False: the default was kept (no set had enough evidence)
    rule: dict[str, Any]  # min_scored, min_coverage, max_late as applied
    meets_targets: bool  # the chosen set meets the coverage and lateness constraints
    reason: str
    n_scored: int  # wheels the chosen set was scored on
    comparison: tuple[dict[str, Any], ...]

    @property
    def spec(self) -> str:
        """As ``--shapes`` / ``WHEELPOLY_FORECAST_SHAPES`` take it."""
        return ",".join(self.shapes)

    def to_dict(self) -> dict[str, Any]:
        return {
            "shapes": list(self.shapes),
            "spec": self.spec,
            "chosen": self.chosen,
            "meets_targets": self.meets_targets,
            "reason": self.reason,
            "n_scored": self.n_scored,
            "rule": dict(self.rule),
            "comparison": [dict(r) for r in self.comparison],
        }


def _name(shapes: Sequence[str]) -> str:
    from wheelpoly_core.prognosis.model_choice import SHAPES

    return "all" if tuple(shapes) == SHAPES else ",".join(shapes)


def choose_shape_set(
    comparison: Sequence[dict[str, Any]],
    *,
    min_scored: int = MIN_SCORED,
    min_coverage: float = MIN_COVERAGE,
    max_late: float = MAX_LATE,
    default: Sequence[str] | None = None,
) -> ShapeChoice:
    """Choose the candidate shapes from *comparison* (rows of
    :func:`~wheelpoly_core.prognosis.skill.compare_shapes`) by the rule of the module
    docstring; *default* (every shape) when no set is scored on *min_scored* wheels."""
    from wheelpoly_core.prognosis.model_choice import SHAPES

    default = tuple(default or SHAPES)
    rows = tuple(dict(r) for r in comparison)
    rule = {"min_scored": int(min_scored), "min_coverage": float(min_coverage),
            "max_late": float(max_late)}  # fmt: skip
    scored = [
        r for r in rows
        if r.get("median_abs_error_km") is not None and (r.get("n_scored") or 0) >= min_scored
    ]  # fmt: skip
    if not scored:
        most = max((r.get("n_scored") or 0 for r in rows), default=0)
        return ShapeChoice(
            default, False, rule, False,
            f"no shape set was scored on {min_scored} or more wheels that cross the alarm "
            f"within the horizon (most: {most}); the default is kept",
            0, rows,
        )  # fmt: skip

    def meets(r):
        cov, late = r.get("coverage"), r.get("recommended_late_share")
        return cov is not None and cov >= min_coverage and (late is None or late <= max_late)

    eligible = [r for r in scored if meets(r)]
    pool = eligible or scored
    best = min(pool, key=lambda r: r["median_abs_error_km"])  # the first of equals
    name = _name(best["shapes"])
    if eligible:
        why = (f"{name}: the lowest median |error| ({best['median_abs_error_km']:,.0f} km) of "
               f"the sets with band coverage ≥ {min_coverage:.0%} and recommendations late by "
               f"> 20 % on ≤ {max_late:.0%} of {best['n_scored']} wheels")  # fmt: skip
    else:
        why = (f"{name}: the lowest median |error| ({best['median_abs_error_km']:,.0f} km); no "
               f"set reached band coverage ≥ {min_coverage:.0%} with recommendations late by "
               f"> 20 % on ≤ {max_late:.0%}")  # fmt: skip
    return ShapeChoice(tuple(best["shapes"]), True, rule, bool(eligible), why,
                       int(best["n_scored"]), rows)  # fmt: skip
