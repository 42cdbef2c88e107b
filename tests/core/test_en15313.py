"""EN 15313 limits: every cell and every band edge of the tables, verdicts, custom tables.

The reference is the printed table (the source study's Tables 1.1 and 1.2) transcribed below
as grids (rows: diameter bands, columns: speed bands; None = "x", no permitted value), with the
D > 0.84 m OOR row read as > 200 km/h.  Queries are made at each band's upper edge (inclusive),
just above its lower edge, and at its middle.
"""

from __future__ import annotations

import pytest

from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.standards import en15313

D_BANDS = [(1.0, 1.5), (0.84, 1.0), (0.63, 0.84), (0.55, 0.63), (0.3, 0.55)]  # (lower, upper]

FLAT = [
    # (axle-load band, speed bands, grid[diameter][speed])
    (
        (0.0, 18.0),
        [(0, 160), (160, 200), (200, 400)],
        [[80, 60, 40], [60, 50, 30], [40, 30, 25], [35, 25, None], [30, None, None]],
    ),
    (
        (18.0, 22.5),
        [(0, 120), (120, 160), (160, 200), (200, 400)],
        [
            [80, 60, 50, 35],
            [60, 50, 35, 25],
            [40, 30, 25, 20],
            [None, None, None, None],
            [None, None, None, None],
        ],
    ),
    (
        (22.5, 40.0),
        [(0, 100), (100, 120), (120, 400)],
        [[None, None, None], [60, 50, 30], [40, None, None], [None] * 3, [None] * 3],
    ),
]

OOR = [
    ((0.84, 1.5), [((0, 60), 1.5), ((60, 160), 1.1), ((160, 200), 0.7), ((200, 400), 0.5)]),
    ((0.38, 0.84), [((0, 200), 0.7), ((200, 400), 0.5)]),
    ((0.2, 0.38), [((0, 400), 0.3)]),
]


def probes(lo, hi):
    """Upper edge (inclusive), just above the lower edge, middle."""
    return [hi, lo + 1e-6 * max(1.0, abs(lo)), (lo + hi) / 2]


def flat_cases():
    for (a_lo, a_hi), speeds, grid in FLAT:
        for i, (d_lo, d_hi) in enumerate(D_BANDS):
            for j, (v_lo, v_hi) in enumerate(speeds):
                for a in probes(a_lo, a_hi):
                    for d in probes(d_lo, d_hi):
                        for v in probes(v_lo, v_hi):
                            yield a, v, d, grid[i][j]


FLAT_CASES = list(flat_cases())


def test_every_flat_cell_and_edge():
    assert len(FLAT_CASES) == 27 * (15 + 20 + 15)
    for a, v, d, expected in FLAT_CASES:
        got = en15313.flat_limit(axle_load_t=a, speed_kmh=v, diameter_m=d)
        assert got == expected, (a, v, d)


def test_every_oor_cell_and_edge():
    for (d_lo, d_hi), cells in OOR:
        for (v_lo, v_hi), expected in cells:
            for d in probes(d_lo, d_hi):
                for v in probes(v_lo, v_hi):
                    assert en15313.oor_limit(speed_kmh=v, diameter_m=d) == expected, (v, d)


def test_band_edges_are_lower_open_upper_closed():
    # exactly 160 km/h belongs to "≤ 160", just above to "160–200"
    assert en15313.flat_limit(axle_load_t=17, speed_kmh=160, diameter_m=0.9) == 60
    assert en15313.flat_limit(axle_load_t=17, speed_kmh=160.001, diameter_m=0.9) == 50
    # exactly 18 t belongs to "≤ 18 t"
    assert en15313.flat_limit(axle_load_t=18, speed_kmh=100, diameter_m=0.7) == 40
    assert en15313.flat_limit(axle_load_t=18.01, speed_kmh=100, diameter_m=0.7) == 40
    assert en15313.flat_limit(axle_load_t=18.01, speed_kmh=130, diameter_m=0.7) == 30
    # exactly 0.84 m belongs to "0.63 < D ≤ 0.84"
    assert en15313.flat_limit(axle_load_t=17, speed_kmh=250, diameter_m=0.84) == 25
    assert en15313.oor_limit(speed_kmh=100, diameter_m=0.84) == 0.7
    assert en15313.oor_limit(speed_kmh=100, diameter_m=0.8401) == 1.1


def test_last_oor_row_is_read_as_above_200_kmh():
    v = en15313.check_oor(0.4, speed_kmh=300, diameter_m=0.92)
    assert v.limit_mm == 0.5
    assert v.rule["speed_kmh"] == {"lower": 200.0, "upper": None, "closed": "upper"}
    assert en15313.oor_limit(speed_kmh=61, diameter_m=0.92) == 1.1  # not 0.5 ("> 60" misprint)


def test_verdicts_carry_value_limit_margin_and_rule():
    v = en15313.check_flat(45.0, axle_load_t=17, speed_kmh=300, diameter_m=0.92).to_dict()
    assert v["limit_mm"] == 30.0 and v["value_mm"] == 45.0
    assert v["pass"] is False and v["margin_mm"] == pytest.approx(-15.0)
    assert v["status"] == "fail"
    assert v["rule"]["kind"] == "flat" and v["rule"]["row"] == 6 and v["rule"]["limit_mm"] == 30
    ok = en15313.check_flat(30.0, axle_load_t=17, speed_kmh=300, diameter_m=0.92)
    assert ok.passed is True and ok.margin_mm == 0.0  # equal to the limit passes
    o = en15313.check_oor(0.6, speed_kmh=300, diameter_m=0.92).to_dict()
    assert o["pass"] is False and o["margin_mm"] == pytest.approx(-0.1)
    assert o["measure"] == "peak_to_peak_radius_deviation"


def test_no_permitted_value_is_reported_not_invented():
    v = en15313.check_flat(10.0, axle_load_t=20, speed_kmh=100, diameter_m=0.6)
    assert v.limit_mm is None and v.passed is None and v.margin_mm is None
    assert v.status == "no_permitted_value" and "no permitted value" in v.rule["text"]
    only = en15313.check_flat(None, axle_load_t=17, speed_kmh=100, diameter_m=0.9)
    assert only.status == "limit_only" and only.limit_mm == 60


CUSTOM = """# my maintenance plan
kind,axle_load_min_t,axle_load_max_t,speed_min_kmh,speed_max_kmh,diameter_min_m,diameter_max_m,limit_mm
flat,,,,,,,20
oor,,,,,,,0.2
"""


def test_custom_table():
    tab = en15313.load_table(CUSTOM, source="plan-2027")
    v = en15313.check_flat(25, axle_load_t=17, speed_kmh=300, diameter_m=0.92, table=tab)
    assert v.limit_mm == 20 and v.passed is False and v.rule["table"] == "plan-2027"
    assert tab.provenance == ("my maintenance plan",)
    assert en15313.oor_limit(speed_kmh=10, diameter_m=0.5, table=tab) == 0.2


@pytest.mark.parametrize(
    ("text", "field", "line"),
    [
        (CUSTOM.replace(",20", ",abc"), "limit_mm", 3),
        (CUSTOM.replace("flat,,,,,,,20", "flat,,,200,100,,,20"), "speed_min_kmh", 3),
        (CUSTOM.replace("oor,,,,,,,0.2", "oor,,,,,,0.2"), "table", 4),
        (CUSTOM.replace("speed_min_kmh", "velocity"), "table", 2),
    ],
)
def test_bad_tables_name_field_and_line(text, field, line):
    with pytest.raises(InvalidParameter) as exc:
        en15313.load_table(text)
    assert exc.value.field == field and exc.value.line == line


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"axle_load_t": -1, "speed_kmh": 100, "diameter_m": 0.9}, "axle_load_t"),
        ({"axle_load_t": 17, "speed_kmh": float("nan"), "diameter_m": 0.9}, "speed_kmh"),
        ({"axle_load_t": 17, "speed_kmh": 100, "diameter_m": 920}, "diameter_m"),
    ],
)
def test_bad_parameters(kwargs, field):
    with pytest.raises(InvalidParameter) as exc:
        en15313.check_flat(10, **kwargs)
    assert exc.value.field == field
    with pytest.raises(InvalidParameter):
        en15313.check_flat(-5, axle_load_t=17, speed_kmh=100, diameter_m=0.9)
