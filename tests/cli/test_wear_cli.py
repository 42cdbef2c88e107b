"""`wheelpoly wear-iterate` and the wear-loop figures (short runs: 2 revolutions, 2 iterations,
on the rail the loop fits to them)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from app.cli import cli

SHORT = ["--revolutions", "2", "--rail-roughness", "none"]  # the loop fits its rail


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("wear") / "history.parquet"
    state = out.with_name("state.npz")
    args = ["wear-iterate", "--speed-kmh", "300", "--iterations", "2", *SHORT]
    args += ["--initial-order", "20", "--initial-level-db", "3", "--wheel", "2L", "--seed", "5"]
    args += ["--out", str(out), "--save-state", str(state), "--json"]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout), out, state, res


def test_json_document_has_the_issue_shape(run):
    doc, _, _, res = run
    assert doc["seed"] == 5 and doc["configuration"]["distance_km"] == 550.0
    assert set(doc["run"]) >= {"wall_time_s", "seconds_per_iteration"}
    assert [it["iteration"] for it in doc["iterations"]] == [1, 2]
    assert [it["distance_km"] for it in doc["iterations"]] == [550.0, 1100.0]
    w = doc["iterations"][-1]["wheels"]
    assert len(w) == 8 and (w[2]["wheelset"], w[2]["side"]) == (2, "L")
    keys = {"wheelset", "side", "dominant_order", "peak_to_peak_um", "orders",
            "max_contact_force_kn", "min_contact_force_kn", "wear_depth_mean_um"}  # fmt: skip
    assert keys <= set(w[0])
    assert w[0]["orders"][0] == {"order": 1, "level_db": w[0]["orders"][0]["level_db"]}
    # --wheel 2L: the 3 dB order-20 polygon on that wheel only (2.8 µm ptp nominal)
    init = doc["initial"]["wheels"]
    assert init[2]["orders"][19]["level_db"] == pytest.approx(3.0, abs=1e-9)
    assert init[2]["peak_to_peak_um"] == pytest.approx(2 * np.sqrt(2) * 10 ** (3 / 20), rel=1e-6)
    assert all(init[j]["peak_to_peak_um"] == 0.0 for j in range(8) if j != 2)
    assert w[2]["dominant_order"] == 20
    assert "iteration 2/2" in res.stderr  # progress bar on stderr


def test_history_table_and_resume_from_the_saved_state(run):
    doc, out, state, _ = run
    df = pd.read_parquet(out)
    assert len(df) == 16 and {"iteration", "wheel", "level_db_20"} <= set(df.columns)
    lv = df[(df.iteration == 2) & (df.wheel == "2L")]["level_db_20"].item()
    assert lv == pytest.approx(doc["iterations"][1]["wheels"][2]["orders"][19]["level_db"])
    res = CliRunner().invoke(
        cli, ["wear-iterate", "--speed-kmh", "300", "--iterations", "3", "--resume", str(state),
              "--json"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    doc3 = json.loads(res.stdout)
    assert doc3["iterations"][:2] == doc["iterations"]  # the saved history, unchanged
    assert doc3["iterations"][2]["distance_km"] == pytest.approx(1650.0)


def test_default_initial_condition_is_wheelset_1_both_wheels():
    res = CliRunner().invoke(
        cli, ["wear-iterate", "--speed-kmh", "300", "--iterations", "1", "--revolutions", "2",
              "--initial-order", "12", "--initial-level-db", "0", "--json"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["configuration"]["rail_roughness"] == "iso3095"  # the default, stated
    assert doc["configuration"]["rail_roughness_scale"] == 1.0
    init = doc["initial"]["wheels"]
    assert [w["orders"][11]["level_db"] is not None for w in init] == [True, True] + [False] * 6


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--initial-order", "20"], "--initial-order and --initial-level-db"),
        (["--wheel", "5L"], "wheel"),
        (["--iterations", "-1"], "n_iterations"),
        (["--set", "track.rail_length=30", "--rail-roughness", "none"], "track.rail_length"),
        (["--rail-roughness", "nosuchfile.csv"], "nosuchfile.csv"),
    ],
)
def test_errors_are_one_line_naming_the_field(args, needle):
    res = CliRunner().invoke(cli, ["wear-iterate", "--speed-kmh", "300", "--revolutions", "2",
                                   *args])  # fmt: skip
    assert res.exit_code != 0
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and lines[0].startswith("wheelpoly: error:")


def test_figures_build_from_the_document(run):
    from app.plots.wear import order_level_vs_distance, wear_pattern

    doc, _, state, _ = run
    fig = order_level_vs_distance(doc, wheels=["2L", "1L"])
    (trace, *_) = fig.data
    assert trace.name == "2L order 20"
    np.testing.assert_allclose(trace.x, [0.0, 550.0, 1100.0])
    assert trace.y[0] == pytest.approx(3.0, abs=1e-9)
    fig20 = order_level_vs_distance(doc, order=20)
    assert len(fig20.data) == 8
    from wheelpoly_core.wear.iteration import state_from_bytes

    s = state_from_bytes(state.read_bytes())
    fig = wear_pattern(s.last_wear * 1e6, wheels=["2L"], profile_um=s.profile * 1e6)
    assert len(fig.data) == 2 and fig.data[1].yaxis == "y2"
    np.testing.assert_allclose(fig.data[0].y, s.last_wear[2] * 1e6)
    assert fig.data[0].x[-1] == pytest.approx(359.9)
    with pytest.raises(ValueError):
        wear_pattern(np.zeros((3, 10)))


def test_a_measured_rail_file_is_read(tmp_path):
    x = np.arange(0.0, 100.0, 0.005)
    csv = "position_m,value_um\n" + "\n".join(f"{v:.3f},{np.sin(2 * np.pi * v / 0.1):.4f}"
                                                for v in x)  # fmt: skip
    path = tmp_path / "rail.csv"
    path.write_text(csv)
    # the coherent rail wear runs the wheels on the given rail (the incoherent default runs
    # them on the smooth rail and takes the rail's imprint from round-wheel runs)
    coherent = ["--rail-wear", "coherent"]
    res = CliRunner().invoke(
        cli, ["wear-iterate", "--speed-kmh", "300", "--iterations", "1", "--revolutions", "2",
              "--rail-roughness", str(path), "--json", *coherent],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["configuration"]["rail_roughness"] == str(path)
    assert doc["configuration"]["rail_wear"] == "coherent"
    smooth = CliRunner().invoke(
        cli, ["wear-iterate", "--speed-kmh", "300", "--iterations", "1", "--revolutions", "2",
              "--rail-roughness", "none", "--json", *coherent],
    )  # fmt: skip
    # a 1 µm, 0.1 m rail wave (833 Hz at 300 km/h) raises the force swing of the round wheels
    w, w0 = (
        doc["iterations"][0]["wheels"][0],
        json.loads(smooth.stdout)["iterations"][0]["wheels"][0],
    )
    swing = w["max_contact_force_kn"] - w["min_contact_force_kn"]
    assert swing > 1.5 * (w0["max_contact_force_kn"] - w0["min_contact_force_kn"])
    # incoherent (default): the rail's imprint is the recorded rail-driven pattern
    inc = [CliRunner().invoke(
        cli, ["wear-iterate", "--speed-kmh", "300", "--iterations", "1", "--revolutions", "2",
              "--rail-roughness", rail, "--json"],
    ) for rail in (str(path), "none")]  # fmt: skip
    ptp = [json.loads(r.stdout)["iterations"][0]["wheels"][4]["rail_wear_ptp_um"] for r in inc]
    assert ptp[0] > 3 * ptp[1] > 0


@pytest.mark.parametrize(("given", "expected"), [([], 10.0), (["--revolutions", "15"], 15.0)])
def test_revolutions_default_to_the_configs_and_the_old_value_stays_reachable(given, expected):
    # the loop's default (10 since 2026-12-21, docs/decisions/wear.md) unless given
    res = CliRunner().invoke(cli, ["wear-iterate", "--speed-kmh", "300", "--iterations", "0",
                                   "--rail-roughness", "none", "--json", *given])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["configuration"]["revolutions"] == expected
