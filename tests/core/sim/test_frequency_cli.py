"""``wheelpoly frf`` and ``wheelpoly track-receptance``: JSON fields, overrides, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from app.cli import cli
from wheelpoly_core.sim import Scenario
from wheelpoly_core.sim.frequency import contact_force_frf, frequency_grid, track_receptance

runner = CliRunner()


def test_frf_json_matches_the_library_and_honours_overrides():
    res = runner.invoke(
        cli,
        ["frf", "--wheelbase-m", "3.0", "--step-hz", "5", "--set", "track.pad_stiffness=40e6",
         "--json"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["wheelbase_m"] == 3.0 and d["wheel_label"] == "1L"
    sc = Scenario().with_overrides({"track.pad_stiffness": 40e6, "vehicle.bogie_wheelbase": 3.0})
    ref = contact_force_frf(sc, frequency_grid(1, 2000, 5))
    np.testing.assert_allclose(d["magnitude_kn_per_mm"], ref.magnitude_kn_per_mm(), rtol=1e-10)
    assert d["frequencies_hz"][0] == 1.0 and d["frequencies_hz"][-1] == 1996.0
    assert d["peaks"] and {"frequency_hz", "magnitude_kn_per_mm"} == set(d["peaks"][0])
    # a stiffer pad raises the P2 resonance: its peak lies above the default's 42 Hz
    assert d["peaks"][0]["frequency_hz"] > 45


def test_frf_text_and_errors():
    res = runner.invoke(cli, ["frf", "--wheelbase-m", "2.5", "--step-hz", "10"])
    assert res.exit_code == 0, res.output
    assert "peak f Hz" in res.stdout
    bad = runner.invoke(cli, ["frf", "--wheelbase-m", "-1"])
    assert bad.exit_code == 2 and "bogie_wheelbase" in bad.output
    bad = runner.invoke(cli, ["frf", "--set", "track.nope=1"])
    assert bad.exit_code == 2 and "nope" in bad.output
    bad = runner.invoke(cli, ["frf", "--f-min-hz", "0"])
    assert bad.exit_code == 2 and "f_hz" in bad.output


def test_track_receptance_json():
    res = runner.invoke(cli, ["track-receptance", "--step-hz", "20", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    # the library's numbers on the same grid (rel 1e-10) ...
    ref = track_receptance(Scenario(), frequency_grid(1, 2000, 20))
    assert d["static_stiffness_n_per_m"] == pytest.approx(ref.static_stiffness, rel=1e-10)
    np.testing.assert_allclose(
        d["point"]["mid_span"]["magnitude_m_per_n"], np.abs(ref.mid_span), rtol=1e-10
    )
    # ... and an independent figure: Winkler beam 2k/β, k = k_pad/d, β = (k/4EI)^¼; the
    # discrete pads, shear and the slab make the real track softer by < 10 %
    t = Scenario().track
    k = t.pad_stiffness / t.sleeper_spacing
    beta = (k / (4 * t.rail_youngs_modulus * t.rail_inertia)) ** 0.25
    assert 0.90 * 2 * k / beta < d["static_stiffness_n_per_m"] < 2 * k / beta
    n = len(d["frequencies_hz"])
    assert len(d["point"]["mid_span"]["magnitude_m_per_n"]) == n
    assert d["transfer_distance_m"] == 2.5
    assert any(900 < p["frequency_hz"] < 1100 for p in d["peaks_mid_span"])  # pinned-pinned
    res = runner.invoke(cli, ["track-receptance", "--step-hz", "50"])
    assert res.exit_code == 0 and "static stiffness" in res.stdout


def test_frf_speed_option():
    res = runner.invoke(cli, ["frf", "--speed-kmh", "300", "--step-hz", "10", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["speed_kmh"] == 300.0
    ref = contact_force_frf(Scenario(), frequency_grid(1, 2000, 10), speed_kmh=300.0)
    np.testing.assert_allclose(d["magnitude_kn_per_mm"], ref.magnitude_kn_per_mm(), rtol=1e-10)
    bad = runner.invoke(cli, ["frf", "--speed-kmh", "-5"])
    assert bad.exit_code == 2 and "speed_kmh" in bad.output
