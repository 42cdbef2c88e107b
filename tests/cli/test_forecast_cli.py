"""CLI: ``wheelpoly forecast`` and ``wheelpoly backtest`` (JSON = the library's numbers;
one-line errors)."""

from __future__ import annotations

import json
import math
from datetime import datetime

import numpy as np
import pytest
from typer.testing import CliRunner

from app.cli import cli

runner = CliRunner()
N = 2700
R = N / (2e3 * math.pi)
MILEAGES = (1_000, 20_000, 40_000, 60_000)
GROWTH = {19: 0.45, 20: 0.3}


def run(*args):
    return runner.invoke(cli, [str(a) for a in args])


def write_history(tmp_path, rows=MILEAGES):
    """Profiles of a wheel whose order 19 grows exponentially (0.45·1.2 dB per 1000 km), as
    CSV files in a sub-directory, and the history CSV naming them relatively."""
    rng = np.random.default_rng(4)
    (tmp_path / "p").mkdir()
    theta = 2 * np.pi * np.arange(N) / N
    lines = ["path,mileage_km,measured_at"]
    for i, m in enumerate(rows):
        a19 = 1.0 * 10 ** (1.2 * 0.45 * m / 1e3 / 20)
        a20 = 0.3 * 10 ** (1.2 * 0.3 * m / 1e3 / 20)
        r = a19 * np.cos(19 * theta + 0.3) + a20 * np.cos(20 * theta) + 5 * np.cos(theta)
        r += rng.normal(0, 0.2, N)
        body = "position_mm,radius_deviation_um\n" + "\n".join(
            f"{x:.1f},{v:.4f}" for x, v in zip(np.arange(N) * 1.0, r, strict=True)
        )
        (tmp_path / "p" / f"{i}.csv").write_text(body)
        lines.append(f"p/{i}.csv,{m},2026-0{i + 1}-01T06:00:00+00:00")
    (tmp_path / "history.csv").write_text("\n".join(lines) + "\n")
    growth = "order,growth_db_per_1000km\n" + "".join(f"{n},{g}\n" for n, g in GROWTH.items())
    (tmp_path / "growth.csv").write_text(growth)
    return tmp_path / "history.csv", tmp_path / "growth.csv"


def test_forecast_json_equals_the_library(tmp_path):
    from app.cli.forecast import limits_from_settings, read_history, run_forecast

    hist, growth = write_history(tmp_path)
    res = run("forecast", "--history", hist, "--speed-kmh", 300, "--radius-m", R,
              "--km-per-day", 1500, "--growth-csv", growth, "--json",
              "--out", tmp_path / "f.html", "--physics-only")  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    # the library, called directly on the same files
    g = np.zeros(40)
    for n, v in GROWTH.items():
        g[n - 1] = v
    lib = run_forecast(
        read_history(hist, R), g, limits=limits_from_settings(), speed_kmh=300.0,
        km_per_day=1500.0, horizon_km=200_000.0, mode="screening", risk=0.10, shapes=False,
    ).to_dict()  # fmt: skip
    measured = doc.pop("measured")
    assert doc == json.loads(json.dumps(lib))
    assert [p["mileage_km"] for p in measured] == list(MILEAGES)
    names = [t["name"] for t in doc["thresholds"]]
    assert names == ["order_level_watch", "order_level_alarm", "en15313_oor"]
    for t in doc["thresholds"]:
        assert set(t) >= {"name", "limit", "unit", "distance_km", "mileage_km", "date", "band_km"}
    c = doc["calibration"]
    assert c["source"] == "wheel" and c["n_profiles"] == 4
    assert c["multiplier"] == pytest.approx(1.2, rel=0.1)  # the generating multiplier
    assert c["low"] < 1.2 < c["high"]
    assert doc["dominant_order"] == 19
    # the alarm mileage: the latest measured order-19 level plus the calibrated rate m·0.45
    alarm = next(t for t in doc["thresholds"] if t["name"] == "order_level_alarm")
    l_start = measured[-1]["band_max_db"]
    assert measured[-1]["dominant_order"] == 19
    expect = 60_000 + (30.0 - l_start) / (c["multiplier"] * 0.45) * 1e3
    assert alarm["mileage_km"] == pytest.approx(expect, abs=0.01)
    # the recommendation: the alarm band's early end at the 10 % risk level; the central
    # estimate is the alarm row's crossing
    assert doc["recommended_reprofiling_risk"] == 0.10
    assert alarm["mileage_km"] == pytest.approx(doc["recommended_reprofiling_central_km"])
    assert alarm["date"] == doc["recommended_reprofiling_central_date"]
    assert alarm["band_mileage_km"][0] == pytest.approx(doc["recommended_reprofiling_km"])
    assert doc["recommended_reprofiling_km"] < alarm["mileage_km"]
    day = (alarm["mileage_km"] - 60_000) / 1500
    start = datetime.fromisoformat("2026-04-01T06:00:00+00:00").date()
    assert (datetime.fromisoformat(alarm["date"]).date() - start).days == int(day)
    assert (tmp_path / "f.html").stat().st_size > 1000


def test_forecast_table_and_single_profile(tmp_path):
    hist, growth = write_history(tmp_path)
    res = run("forecast", "--history", hist, "--speed-kmh", 300, "--growth-csv", growth)
    assert res.exit_code == 0, res.output
    assert "recommended re-profiling" in res.stdout and "order_level_alarm" in res.stdout
    assert "risk level 10 %" in res.stdout and "central" in res.stdout
    # 4 profiles, no fleet: the shapes weighed on the wheel's 3 held-out errors, model band
    assert "growth shapes (wheel): " in res.stdout
    assert "band: model (too few held-out errors to calibrate)" in res.stdout
    r5 = run("forecast", "--history", hist, "--speed-kmh", 300, "--growth-csv", growth,
             "--risk", 0.05, "--json")  # fmt: skip
    r20 = run("forecast", "--history", hist, "--speed-kmh", 300, "--growth-csv", growth,
              "--risk", 0.2, "--json")  # fmt: skip
    d5, d20 = json.loads(r5.stdout), json.loads(r20.stdout)
    assert d5["recommended_reprofiling_risk"] == 0.05 and d5["band_quantiles"] == [0.05, 0.95]
    # a smaller risk recommends earlier; the central estimate does not depend on it
    assert d5["recommended_reprofiling_km"] < d20["recommended_reprofiling_km"]
    assert d5["recommended_reprofiling_central_km"] == d20["recommended_reprofiling_central_km"]
    for bad in (0, 0.5, -1):
        res = run("forecast", "--history", hist, "--speed-kmh", 300, "--growth-csv", growth,
                  "--risk", bad)  # fmt: skip
        assert res.exit_code != 0 and "--risk: must be within (0, 0.5)" in res.stderr
    one = run("forecast", "--profile", tmp_path / "p" / "3.csv", "--mileage-km", 60_000,
              "--speed-kmh", 300, "--growth-csv", growth, "--json")  # fmt: skip
    assert one.exit_code == 0, one.output
    c = json.loads(one.stdout)["calibration"]
    assert c["source"] == "default" and c["multiplier"] == 1.0 and c["n_profiles"] == 0


def test_forecast_shapes_option(tmp_path):
    """``--shapes rm_law``: the wheel's weights are the RM law alone and the forecast the
    library's with that candidate; bad names are one line."""
    from app.cli.forecast import limits_from_settings, read_history, run_forecast

    hist, growth = write_history(tmp_path)
    args = ("forecast", "--history", hist, "--speed-kmh", 300, "--radius-m", R,
            "--growth-csv", growth, "--json")  # fmt: skip
    res = run(*args, "--shapes", "rm_law")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["shapes"]["weights"] == {"rm_law": 1.0}
    g = np.zeros(40)
    for n, v in GROWTH.items():
        g[n - 1] = v
    lib = run_forecast(
        read_history(hist, R), g, limits=limits_from_settings(), speed_kmh=300.0,
        km_per_day=1500.0, horizon_km=200_000.0, mode="screening", shapes=("rm_law",),
    ).to_dict()  # fmt: skip
    assert doc["recommended_reprofiling_central_km"] == pytest.approx(
        lib["recommended_reprofiling_central_km"], rel=1e-9
    )
    rate = json.loads(run(*args, "--shapes", "rate").stdout)
    assert rate["shapes"]["weights"] == {"rate": 1.0}
    # the default weighs more than one shape (not the RM law's weights alone)
    default = json.loads(run(*args).stdout)["shapes"]["weights"]
    assert len([v for v in default.values() if v > 0]) > 1
    bad = run(*args, "--shapes", "rm-law")
    assert bad.exit_code != 0 and "--shapes: unknown growth shape(s) 'rm-law'" in bad.stderr
    both = run(*args, "--shapes", "rate", "--physics-only")
    assert both.exit_code != 0 and "not both" in both.stderr


def test_forecast_with_a_fleet_prior_and_an_axlebox_line(tmp_path):
    """--fleet-prior MEAN,SD alone gives source fleet and m = MEAN; --axlebox SLOPE,ICPT
    puts the axle-box alarm where the band maximum reaches (50 − ICPT)/SLOPE dB."""
    _, growth = write_history(tmp_path)
    res = run("forecast", "--profile", tmp_path / "p" / "3.csv", "--mileage-km", 60_000,
              "--speed-kmh", 300, "--growth-csv", growth, "--fleet-prior", "0.9,0.2",
              "--axlebox", "1.5,-11", "--json")  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    c = doc["calibration"]
    assert c["source"] == "fleet" and c["multiplier"] == 0.9
    assert c["high"] - c["low"] == pytest.approx(2 * 1.6448536 * 0.2, rel=1e-6)
    l_start = doc["measured"][-1]["band_max_db"]
    ab = next(t for t in doc["thresholds"] if t["name"] == "axlebox_rms_alarm")
    assert ab["limit"] == 50.0 and ab["unit"] == "g"
    expect = (61.0 / 1.5 - l_start) / (0.9 * 0.45) * 1e3
    assert ab["distance_km"] == pytest.approx(expect, abs=0.01)
    bad = run("forecast", "--profile", tmp_path / "p" / "3.csv", "--speed-kmh", 300,
              "--growth-csv", growth, "--fleet-prior", "0.9")  # fmt: skip
    assert bad.exit_code != 0 and "--fleet-prior: expected two numbers" in bad.stderr


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("p/2.csv", "p/missing.csv"), "line 4: profile file not found"),
        (lambda t: t.replace(",40000,", ",forty,"), "line 4: mileage_km: not a number"),
        (lambda t: t.replace(",40000,", ",10000,"), "line 4: mileage_km 10000 is not above"),
        (lambda t: t + "p/0.csv,70000\n", "line 6: expected 3 values, got 2"),
        (lambda t: "\n".join(t.splitlines()[:3]) + "\n", "2 profile row(s); a history needs"),
    ],
)
def test_forecast_errors_are_one_line(tmp_path, edit, message):
    hist, growth = write_history(tmp_path)
    hist.write_text(edit(hist.read_text()))
    res = run("forecast", "--history", hist, "--speed-kmh", 300, "--growth-csv", growth)
    assert res.exit_code != 0
    err = res.stderr.strip()
    assert err.startswith("wheelpoly: error: ") and message in err and "\n" not in err


def test_forecast_option_errors(tmp_path):
    res = run("forecast", "--history", tmp_path / "nope.csv", "--speed-kmh", 300)
    assert res.exit_code != 0 and "cannot read" in res.stderr
    hist, _ = write_history(tmp_path)
    sd = tmp_path / "speeds.csv"
    sd.write_text("speed_kmh,weight\n250,0.4\n300,0.6\n")
    res = run("forecast", "--history", hist, "--speed-distribution", sd, "--mode", "full")
    assert res.exit_code != 0 and "--mode full: needs --speed-kmh" in res.stderr
    res = run("forecast", "--history", hist, "--speed-kmh", 300, "--mode", "full",
              "--iterations", 0)  # fmt: skip
    assert res.exit_code != 0 and "--iterations" in res.stderr
    res = run("forecast", "--history", hist, "--speed-kmh", 300, "--mode", "full", "--wheel", "9X")
    assert res.exit_code != 0 and res.stderr.startswith("wheelpoly: error: --mode full")
    res = run("forecast", "--history", hist)
    assert res.exit_code != 0 and "--speed-kmh" in res.stderr


def test_backtest_json_equals_the_library(tmp_path, monkeypatch):
    """On the demo fleet restricted to car 1 (the full fleet is the benchmark's)."""
    from app import demo
    from app.cli.forecast import limits_from_settings
    from wheelpoly_core.prognosis import backtest as bt

    keys = {w.key for w in demo.fleet_model().wheels if w.car == 1}
    original = demo.fleet_histories
    monkeypatch.setattr(demo, "fleet_histories",
                        lambda model, **kw: original(model, wheels=keys, **kw))  # fmt: skip
    _, growth = write_history(tmp_path)
    res = run("backtest", "--growth-csv", growth, "--json")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    hs, truth = original(demo.fleet_model(), wheels=keys)
    g = np.zeros(40)
    for n, v in GROWTH.items():
        g[n - 1] = v
    lib = bt.backtest(hs, g, limits=limits_from_settings(), speed_kmh=300.0, km_per_day=1500.0,
                      truth=truth).to_dict(wheels=False)  # fmt: skip
    assert doc.pop("seed") == demo.DEFAULT_SEED
    assert doc == json.loads(json.dumps(lib))
    assert doc["n_wheels"] == 8
    for key in ("median_abs_error_db", "p90_abs_error_db", "median_abs_error_km_to_alarm",
                "coverage_of_band"):  # fmt: skip
        assert key in doc


def test_forecast_car_and_duty_cycle_use_the_screen_rates(tmp_path):
    """``--car trailer --duty-cycle coasting``: the forecast's growth rates at multiplier 1
    (its m·g_n over its m) are the rates ``wheelpoly screen --car trailer --duty-cycle
    coasting`` prints for orders 1-40 at the same speed and radius, to 1e-3 dB per 1 000 km
    (the forecast's growth source interpolates the receptance table it builds at 2 Hz
    spacing, the screen evaluates it at each passing frequency: ≈ 0.5 % of the largest rate);
    ``--set`` without ``--car`` changes the screening model; misuse is a one-line error."""
    hist, growth = write_history(tmp_path)
    common = ("--speed-kmh", 300, "--radius-m", 0.43)
    car = ("--car", "trailer", "--duty-cycle", "coasting")
    res = run("screen", *common, "--orders-max", 40, "--band", "10-30", *car, "--json")
    assert res.exit_code == 0, res.output
    screen = np.array([r["growth_db_per_1000km"] for r in json.loads(res.stdout)["orders"]])
    a = run("forecast", "--history", hist, *common, *car, "--json", "--physics-only")
    assert a.exit_code == 0, a.output
    doc = json.loads(a.stdout)
    g = np.array(doc["growth_db_per_1000km"]) / doc["calibration"]["multiplier"]
    assert np.abs(g - screen).max() < 1e-3, np.abs(g - screen).max()
    assert np.abs(screen).max() > 0.05  # the comparison is not of zeros
    # --set alone: the screening of the changed track (not the default's rates)
    d0 = json.loads(run("forecast", "--history", hist, *common, "--json",
                        "--physics-only").stdout)  # fmt: skip
    d1 = run("forecast", "--history", hist, *common, "--json", "--physics-only",
             "--set", "track.pad_damping=130e3")  # fmt: skip
    assert d1.exit_code == 0, d1.output
    assert json.loads(d1.stdout)["growth_db_per_1000km"] != d0["growth_db_per_1000km"]
    for args, text in (((*car, "--growth-csv", growth), "--car: not with --growth-csv"),
                       (("--duty-cycle", "coasting"), "give the car type too"),
                       (("--car", "tram"), "unknown car type 'tram'"),
                       ((*car, "--mode", "full"), "--mode screening only")):  # fmt: skip
        res = run("forecast", "--history", hist, *common, *args)
        assert res.exit_code != 0 and text in res.output, (args, res.output)
