"""CLI: ``wheelpoly synthetic-histories`` and ``wheelpoly backtest --histories`` (JSON = the
library's numbers on the files read back; one-line errors)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from app.cli import cli
from wheelpoly_core.prognosis.model_choice import SHAPES

runner = CliRunner()


def run(*args):
    return runner.invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("syn") / "h"
    res = run("synthetic-histories", "--out", out, "--per-family", 1, "--seed", 3,
              "--families", "rm_law,order_switch,saturating", "--past-alarm")  # fmt: skip
    assert res.exit_code == 0, res.output
    growth = out.parent / "growth.csv"
    growth.write_text("order,growth_db_per_1000km\n" + "".join(f"{n},0.1\n" for n in range(1, 41)))
    return out, growth


def test_synthetic_histories_files_and_truth(folder):
    from wheelpoly_core.prognosis import synthetic as sy

    out, _ = folder
    files = sorted(p.stem for p in out.glob("*.csv"))
    assert files == ["order_switch-00", "rm_law-00", "saturating-00"]
    truth = json.loads((out / "truth.json").read_text())
    assert truth["threshold_db"] == 30.0
    fams = ("order_switch", "saturating", "rm_law")
    ws = {w.key: w for w in sy.synthetic_wheels(1, 3, fams, past_alarm=True)}
    for key, t in truth["wheels"].items():
        assert t["alarm_mileage_km"] == ws[key].crossing_mileage_km()
        rows = (out / f"{key}.csv").read_text().splitlines()
        assert rows[0] == "path,mileage_km,measured_at"
        assert len(rows) - 1 == len(ws[key].mileage_km)


def test_backtest_histories_json_equals_the_library(folder):
    from app.cli.backtest import read_truth
    from app.cli.forecast import limits_from_settings, read_history, settings_risk
    from wheelpoly_core.prognosis import skill

    out, growth = folder
    res = run("backtest", "--histories", out, "--growth-csv", growth, "--keep-first", 3,
              "--truth", out / "truth.json", "--json", "--wheels")  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    limits = limits_from_settings()
    hs = [read_history(p, None) for p in sorted(out.glob("*.csv"))]
    lib = skill.backtest_histories(
        hs, np.full(40, 0.1), keep_first=3, truth=read_truth(out / "truth.json", 30.0),
        limits=limits, risk=settings_risk(),
    ).to_dict()  # fmt: skip
    assert doc.pop("shapes") == list(SHAPES)  # every shape by default
    assert doc == json.loads(json.dumps(lib))
    assert doc["truth_source"] == "law" and doc["split"] == {"keep_first": 3}
    assert doc["band"] == [0.1, 0.9]  # the service's default risk level, as forecast uses
    assert set(doc["forecasters"]) >= {"wheelpoly", "last_two_points", "least_squares_db",
                                       "exponential_um"}  # fmt: skip


def test_backtest_shapes_restricts_the_candidates_as_the_library_does(folder):
    """``--shapes recent,rm_law``: the same result as the library with those candidates, not
    the default's; every wheel's weights within the set."""
    from app.cli.backtest import read_truth
    from app.cli.forecast import limits_from_settings, read_history, settings_risk
    from wheelpoly_core.prognosis import skill

    out, growth = folder
    args = ("backtest", "--histories", out, "--growth-csv", growth, "--keep-first", 4,
            "--truth", out / "truth.json", "--json", "--wheels")  # fmt: skip
    res = run(*args, "--shapes", "rm_law, recent")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc.pop("shapes") == ["rm_law", "recent"]  # in the records' order
    hs = [read_history(p, None) for p in sorted(out.glob("*.csv"))]
    kw = dict(keep_first=4, truth=read_truth(out / "truth.json", 30.0),
              limits=limits_from_settings(), risk=settings_risk())  # fmt: skip
    lib = skill.backtest_histories(hs, np.full(40, 0.1), shapes=("recent", "rm_law"), **kw)
    assert doc == json.loads(json.dumps(lib.to_dict()))
    default = json.loads(run(*args).stdout)
    assert default["forecasters"]["wheelpoly"] != doc["forecasters"]["wheelpoly"]
    assert doc["forecasters"]["last_two_points"] == default["forecasters"]["last_two_points"]


def test_compare_shapes_backtests_each_set_and_names_the_lowest_median(folder):
    """``--compare-shapes``: one row per set (all, then each shape alone), each equal to the
    library's backtest with that set; ``best`` on the lowest median |error|; the text names
    the set to configure."""
    from app.cli.backtest import read_truth
    from app.cli.forecast import limits_from_settings, read_history, settings_risk
    from wheelpoly_core.prognosis import skill

    out, growth = folder
    args = ("backtest", "--histories", out, "--growth-csv", growth, "--keep-first", 4,
            "--truth", out / "truth.json")  # fmt: skip
    res = run(*args, "--compare-shapes", "--json")
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)["shape_comparison"]
    assert [r["shapes"] for r in rows] == [list(SHAPES), *([s] for s in SHAPES)]
    hs = [read_history(p, None) for p in sorted(out.glob("*.csv"))]
    kw = dict(keep_first=4, truth=read_truth(out / "truth.json", 30.0),
              limits=limits_from_settings(), risk=settings_risk())  # fmt: skip
    for r in rows:
        lib = skill.backtest_histories(hs, np.full(40, 0.1), shapes=tuple(r["shapes"]), **kw)
        assert r["median_abs_error_km"] == lib.forecasters["wheelpoly"].median_abs_error_km
        assert r["coverage"] == lib.forecasters["wheelpoly"].coverage
        assert r["recommended_late_share"] == lib.forecasters["wheelpoly_recommended"].late_share
    medians = [r["median_abs_error_km"] for r in rows]
    assert [r["best"] for r in rows] == [i == medians.index(min(medians)) for i in range(len(rows))]
    from wheelpoly_core.prognosis.shape_choice import choose_shape_set, coverage_floor

    choice = json.loads(res.stdout)["shape_choice"]  # the service's rule on the same rows
    floor = coverage_floor(settings_risk())  # the band's nominal coverage less 10 points
    assert choice == choose_shape_set(rows, min_coverage=floor).to_dict()
    text = run(*args, "--compare-shapes").stdout
    assert choice["reason"] in text
    best = next(r for r in rows if r["best"])
    assert "growth shapes compared" in text and "<- lowest median |error|" in text
    assert f"WHEELPOLY_FORECAST_SHAPES={','.join(best['shapes'])}" in text


def test_compare_shapes_says_when_nothing_can_be_scored(folder, tmp_path):
    """Histories measured only up to below the alarm, last profile hidden, no known law:
    every set's errors are unknown; the text says so instead of naming a set."""
    _, growth = folder
    low = tmp_path / "low"
    res = run("synthetic-histories", "--out", low, "--per-family", 1, "--seed", 3,
              "--families", "linear_um")  # fmt: skip
    assert res.exit_code == 0, res.output
    res = run("backtest", "--histories", low, "--growth-csv", growth, "--compare-shapes")
    assert res.exit_code == 0, res.output
    assert "no set could be scored" in res.stdout and "<- lowest" not in res.stdout


def test_backtest_histories_text_default_hides_the_last(folder):
    out, growth = folder
    res = run("backtest", "--histories", out, "--growth-csv", growth)
    assert res.exit_code == 0, res.output
    assert "last 1 profile(s) hidden; truth: hidden" in res.stdout
    for name in ("wheelpoly ", "last_two_points", "least_squares_db", "exponential_um"):
        assert name in res.stdout
    res = run("backtest", "--histories", out, "--growth-csv", growth, "--wheels")
    assert res.exit_code == 0, res.output
    assert sum(line.startswith(("  order_switch-00", "  rm_law-00", "  saturating-00"))
               for line in res.stdout.splitlines()) == 3  # fmt: skip


def _one_line(res, text):
    assert res.exit_code != 0
    assert res.stderr.count("\n") == 1 and text in res.stderr, res.stderr


def test_one_line_errors(folder, tmp_path):
    out, growth = folder
    _one_line(run("backtest", "--histories", tmp_path / "nope", "--growth-csv", growth),
              "not a directory")  # fmt: skip
    _one_line(run("backtest", "--histories", tmp_path, "--growth-csv", growth), "no *.csv")
    _one_line(run("backtest", "--histories", out), "give --speed-kmh")
    _one_line(run("backtest", "--histories", out, "--growth-csv", growth, "--seed", 1), "--seed")
    _one_line(run("backtest", "--hide-last", 1), "--hide-last: only with --histories")
    _one_line(run("backtest", "--risk", 0.1), "--risk: only with --histories")
    _one_line(run("backtest", "--shapes", "recent"), "--shapes: only with --histories")
    _one_line(run("backtest", "--compare-shapes"), "--compare-shapes: only with --histories")
    _one_line(run("backtest", "--histories", out, "--growth-csv", growth, "--shapes", "sawtooth"),
              "--shapes: unknown growth shape(s) 'sawtooth'")  # fmt: skip
    _one_line(run("backtest", "--histories", out, "--growth-csv", growth, "--shapes", "recent",
                  "--physics-only"), "--physics-only or --shapes, not both")  # fmt: skip
    _one_line(run("backtest", "--histories", out, "--growth-csv", growth, "--shapes", ","),
              "--shapes: no growth shape given")  # fmt: skip
    _one_line(run("backtest", "--histories", out, "--growth-csv", growth, "--risk", 0.7),
              "--risk: must be within (0, 0.5)")  # fmt: skip
    _one_line(run("backtest", "--histories", out, "--growth-csv", growth, "--hide-last", 1,
                  "--keep-first", 3), "at most one")  # fmt: skip
    _one_line(run("backtest", "--histories", out, "--growth-csv", growth, "--keep-first", 1),
              "--keep-first: must be >= 2")  # fmt: skip
    bad = tmp_path / "truth.json"
    bad.write_text(json.dumps({"threshold_db": 24.0, "wheels": {}}))
    _one_line(run("backtest", "--histories", out, "--growth-csv", growth, "--truth", bad),
              "is not the order-level alarm 30")  # fmt: skip
    bad.write_text(json.dumps({"threshold_db": 30.0, "wheels": {"x": {"alarm_mileage_km": -1}}}))
    _one_line(run("backtest", "--histories", out, "--growth-csv", growth, "--truth", bad),
              "wheels.x: alarm_mileage_km")  # fmt: skip
    _one_line(run("synthetic-histories", "--out", out), "exists and is not an empty folder")
    _one_line(run("synthetic-histories", "--out", tmp_path / "n", "--families", "sawtooth"),
              "--families")  # fmt: skip
