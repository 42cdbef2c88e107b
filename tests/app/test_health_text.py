"""Health reasons' text: rounded numbers, "no flat detected"; full values stay in ``data``."""

from __future__ import annotations

import re

import pytest

from app.services.health import _en15313_message, fmt_mm
from tests.app.helpers import form, profile_csv

WHEEL = "/api/v1/wheels/CR400-0101.1.4.L/health"


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (0.14520705244948084, "0.145"),
        (0.5, "0.5"),
        (37.42, "37.4"),
        (60.0, "60"),
        (99.96, "100"),
        (0.0009996, "0.001"),
        (1.2e-6, "0.0000012"),
        (-0.0123, "-0.0123"),
        (0.0, "0"),
        (None, "n/a"),
    ],
)
def test_fmt_mm_three_significant_digits(value, text):
    assert fmt_mm(value) == text


@pytest.mark.parametrize("value", [0.14520705244948084, 3.3333333, 47.251, 1.0e-3 / 7, 512.7])
def test_fmt_mm_agrees_with_g_format(value):
    # independent reference: printf's %.3g rounds to the same three significant digits
    assert float(fmt_mm(value)) == float(f"{value:.3g}")
    assert "e" not in fmt_mm(value)


def test_en15313_messages():
    assert _en15313_message("oor", 0.14520705244948084, 0.5, True) == (
        "EN 15313 oor: 0.145 mm vs limit 0.5 mm: pass"
    )
    assert _en15313_message("flat", 0.0, 60.0, True) == (
        "EN 15313 flat: no flat detected (limit 60 mm): pass"
    )
    assert _en15313_message("flat", 72.36, 60.0, False) == (
        "EN 15313 flat: 72.4 mm vs limit 60 mm: FAIL"
    )
    assert _en15313_message("flat", 30.0, None, False) == (
        "EN 15313 flat: 30 mm vs no permitted value: FAIL"
    )


def test_reasons_text_is_rounded_and_data_keep_full_values(client, auth):
    r = client.post(
        "/api/v1/profiles",
        files={"file": ("p.csv", profile_csv(20, 25.0))},
        data=form(),
        headers=auth("uploader"),
    )
    assert r.status_code == 201, r.text
    reasons = {x["code"]: x for x in client.get(WHEEL, headers=auth("reader")).json()["reasons"]}
    # a pure order-20 sine has no flat: the text says so, the verdict keeps its 0 mm
    flat = reasons["en15313_flat"]
    assert flat["data"]["verdict"]["value_mm"] == 0.0
    assert flat["message"].startswith("EN 15313 flat: no flat detected (limit ")
    oor = reasons["en15313_oor"]
    v = oor["data"]["verdict"]["value_mm"]
    assert v > 0 and fmt_mm(v) != repr(v)  # the data keep the unrounded value
    m = re.fullmatch(
        r"EN 15313 oor: ([0-9.]+) mm vs limit ([0-9.]+) mm: (pass|FAIL)", oor["message"]
    )
    assert m, oor["message"]
    assert float(m[1]) == float(f"{v:.3g}")
    assert float(m[2]) == pytest.approx(oor["data"]["verdict"]["limit_mm"], rel=5e-3)
    for x in reasons.values():  # no float printed with more than 3 significant decimals
        assert not re.search(r"\d\.\d{5,}", x["message"]), x["message"]
