"""``wheelpoly forecast`` with a growth source whose spectrum shape is wrong for the wheel
(docs/decisions/growth.md §5): the trailer car's duty-cycle screening rates, ≈ 0 with changing
sign and −0.005 dB per 1 000 km at order 20, the order that grows. Without the per-order model
error the one multiplier was −41.5 and EN 15313 was crossed at 28 648 km, driven by orders
whose measured levels do not move; with it order 20 follows its measured slope."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from app.cli import cli
from tests.app.helpers import level_db, profile_csv

# order-20 amplitude [µm] at 0, 10 000, 20 000 km (tests/app/test_forecast_service.py)
HISTORY = ((0.0, 8.0), (10_000.0, 10.0), (20_000.0, 12.5))
# `wheelpoly screen --speed-kmh 300 --radius-m 0.43 --band 10-30 --car trailer --json`
# (default duty cycle, coupled pattern), orders 1 … 40 [dB per 1 000 km], 2026-12-21
TRAILER = (
    0.01532, 0.00693, 0.01625, 0.01011, 0.01353, 0.02348, 0.01515, 0.01824, 0.02265, 0.02999,
    0.04225, 0.04077, 0.00705, 0.0054, 0.00776, 0.01169, 0.01581, 0.01524, -0.00749, -0.00468,
    0.09151, 0.05745, 0.00249, -0.00668, -0.00502, 0.00047, 0.00666, 0.01114, 0.0121, -0.02077,
    -0.05904, -0.06942, -0.05066, -0.06575, -0.06128, -0.06664, -0.06075, -0.0648, -0.0705,
    -0.07734,
)  # fmt: skip


def _files(tmp_path):
    lines = ["path,mileage_km,measured_at"]
    for i, (d, a) in enumerate(HISTORY):
        (tmp_path / f"{i}.csv").write_bytes(profile_csv(20, a, seed=i))
        lines.append(f"{i}.csv,{d},2026-11-0{i + 1}T08:00:00Z")
    (tmp_path / "history.csv").write_text("\n".join(lines) + "\n")
    rows = "".join(f"{n},{g}\n" for n, g in enumerate(TRAILER, start=1))
    (tmp_path / "growth.csv").write_text("order,growth_db_per_1000km\n" + rows)
    return tmp_path / "history.csv", tmp_path / "growth.csv"


def test_trailer_rates_order_20_follows_its_measured_slope(tmp_path):
    hist, growth = _files(tmp_path)
    args = ["forecast", "--history", str(hist), "--growth-csv", str(growth), "--speed-kmh",
            "300", "--json"]  # fmt: skip
    res = CliRunner().invoke(cli, [*args, "--order-error"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    own = doc["calibration"]["own"]
    # the one-multiplier fit is still the order-20 slope over −0.005 (reported) ...
    assert own["common_multiplier"] == pytest.approx(-41.5, rel=0.05)
    # ... the orders disagree with it far beyond their own scatter: τ_o > 0, and m is the
    # random-effects estimate of all orders, not set by order 20 (|m| ≪ 41, its band wide)
    assert own["order_tau"] > 0
    assert abs(doc["calibration"]["multiplier"]) < 5
    assert own["stderr"] > 10 * 0.21
    # order 20 at its own measured slope (λ ≈ 1): 20·log10(12.5/8)/20 000 km
    slope = (level_db(12.5) - level_db(8.0)) / 20.0  # dB per 1 000 km
    assert doc["growth_db_per_1000km"][19] == pytest.approx(slope, rel=0.01)
    assert doc["limiting_threshold"] == "order_level_alarm"
    assert doc["dominant_order"] == 20
    # the central crossing by the order-level alarm at the measured slope, within the 10 %
    # of test_forecast_service for the same three-profile history (shape mixture, noise)
    hand = (30.0 - level_db(12.5)) / slope * 1e3
    assert hand == pytest.approx(57_100, rel=0.01)
    th = {t["name"]: t for t in doc["thresholds"]}
    assert doc["recommended_reprofiling_central_distance_km"] == pytest.approx(hand, rel=0.10)
    assert th["order_level_alarm"]["distance_km"] == pytest.approx(hand, rel=0.10)
    # EN 15313 no longer first (28 648 km before): beyond the order-level alarm
    oor = th["en15313_oor"]["distance_km"]
    assert oor is None or oor > th["order_level_alarm"]["distance_km"]
    assert not math.isnan(doc["calibration"]["multiplier"])
    assert any("order by order" in n for n in doc["notes"])
    # without --order-error (the default): the one multiplier, EN 15313 first at ≈ 28 650 km
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    old = json.loads(res.stdout)
    assert old["calibration"]["multiplier"] == own["common_multiplier"]
    assert old["limiting_threshold"] == "en15313_oor"
    assert old["recommended_reprofiling_central_distance_km"] < 0.6 * hand
