"""CLI: ``wheelpoly analyze profile`` and ``wheelpoly check en15313``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from typer.testing import CliRunner

from app.cli import cli

FIXTURES = Path(__file__).resolve().parents[1] / "data" / "profiles"
runner = CliRunner()


def fixture_level(n):
    """Level [dB re 1 µm] of order n of the polygon_o20_flat fixture, by quadrature."""
    c, r_mm, x0, length = 2880.0, 458.4, 1200.0, 50.0
    depth_um = 1000 * length**2 / (16 * r_mm)
    k = 2 * np.pi * n / c

    def flat(x):
        return -depth_um / 2 * (1 - np.cos(2 * np.pi * (x - x0) / length))

    re = quad(lambda x: flat(x) * np.cos(k * x), x0, x0 + length, limit=200)[0]
    im = quad(lambda x: -flat(x) * np.sin(k * x), x0, x0 + length, limit=200)[0]
    coef = 2 * (re + 1j * im) / c  # complex amplitude a·e^{iφ} of the flat's order n
    harmonic = {1: (15.0, 0.4), 3: (6.0, 1.0), 20: (47.0, -0.7)}.get(n, (0.0, 0.0))
    total = coef + harmonic[0] * np.exp(1j * harmonic[1])
    return 20 * np.log10(abs(total) / np.sqrt(2))


def run(*args):
    return runner.invoke(cli, [str(a) for a in args])


def test_analyze_profile_json_keys_and_fixture_content():
    res = run(
        "analyze", "profile", FIXTURES / "polygon_o20_flat.dat", "--radius-m", 0.4584, "--json"
    )
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    for key in ("n_samples", "mean_radius_m", "orders", "dominant_order", "peak_to_peak_um",
                "flats", "third_octave"):  # fmt: skip
        assert key in d
    assert d["n_samples"] == 2880 and d["dominant_order"] == 20
    o20 = d["orders"][19]
    # fixture: 47 µm at order 20 plus the flat's own order-20 content, the Fourier integral
    # (quadrature, independent of the DFT); rounding to 0.1 µm and 0.3 µm noise: 0.05 dB
    assert o20["level_db"] == pytest.approx(fixture_level(20), abs=0.05)
    assert d["order1"]["level_db"] == pytest.approx(fixture_level(1), abs=0.05)
    (flat,) = d["flats"]
    assert {"position_mm", "depth_mm", "length_mm"} <= set(flat)
    assert flat["position_mm"] == pytest.approx(1225.0, abs=1.0)
    assert flat["length_mm"] == pytest.approx(50.0, abs=1.0)
    # haversine depth D = L²/(16R) of the fixture's flat (R = 458.4 mm): 0.341 mm; within 3 %
    # (0.3 µm noise, 0.1 µm rounding and the baseline fitted under the dip)
    assert flat["depth_mm"] == pytest.approx(50.0**2 / (16 * 458.4), rel=0.03)
    assert {"wavelength_mm", "level_db"} == set(d["third_octave"][0])


def test_analyze_profile_table_and_max_order():
    res = run("analyze", "profile", FIXTURES / "smooth_reprofiled.dat", "--max-order", "12")
    assert res.exit_code == 0, res.output
    assert "dominant order in 2-12" in res.stdout
    assert "flats: none found" in res.stdout
    assert "warning: revolution completeness not verified" in res.stdout
    lines = [ln for ln in res.stdout.splitlines() if ln.strip()[:2].strip().isdigit()]
    assert len([ln for ln in lines if ln.split()[0].isdigit() and len(ln.split()) == 5]) == 12


def test_analyze_profile_processing_options():
    res = run("analyze", "profile", FIXTURES / "polygon_o20_flat.dat", "--json", "--spikes",
              "--curvature-radius-mm", 458.4, "--circumference-mm", 2880)  # fmt: skip
    assert res.exit_code == 0, res.output
    proc = json.loads(res.stdout)["processing"]
    assert proc["curvature_processing"] == {"radius_mm": 458.4}
    assert proc["spike_removal"] == {"threshold_um": 20.0, "window_samples": 5}
    res = run("analyze", "profile", FIXTURES / "polygon_o20_flat.dat", "--curvature-radius-mm", -1)
    assert res.exit_code == 2 and "curvature_radius_mm" in res.stderr


def test_analyze_profile_other_formats():
    res = run("analyze", "profile", FIXTURES / "two_tracks.csv", "--json", "--max-order", "20")
    assert res.exit_code == 0, res.output
    assert len(json.loads(res.stdout)["tracks"]) == 2
    res = run("analyze", "profile", FIXTURES / "smooth_reprofiled.json", "--json")
    assert res.exit_code == 0 and json.loads(res.stdout)["n_samples"] == 720


def test_partial_revolution_refused_then_allowed():
    args = ("analyze", "profile", FIXTURES / "partial_80pct.dat", "--radius-m", 0.4584)
    res = run(*args)
    assert res.exit_code == 2
    msg = res.stderr.strip()
    assert "\n" not in msg and "less than one revolution" in msg
    res = run(*args, "--allow-partial", "--json")
    assert res.exit_code == 0 and json.loads(res.stdout)["partial"] is True


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (("analyze", "profile", "/nonexistent/x.dat"), "cannot read"),
        (("analyze", "profile", FIXTURES / "README.md"), "radius_deviation_um"),
        (("analyze", "profile", FIXTURES / "smooth_reprofiled.dat", "--max-order", 0), "max_order"),
        (("analyze", "profile", FIXTURES / "smooth_reprofiled.dat", "--band", "x"), "--band"),
        (("check", "en15313", "--axle-load-t", "-3", "--speed-kmh", "100", "--diameter-m", "0.9"),
         "axle_load_t"),
    ],
)  # fmt: skip
def test_errors_are_one_line_with_nonzero_exit(args, text):
    res = run(*args)
    assert res.exit_code != 0
    msg = res.stderr.strip()
    assert msg.startswith("wheelpoly: error:") and "\n" not in msg and text in msg


def test_check_en15313_json():
    res = run("check", "en15313", "--axle-load-t", 17, "--speed-kmh", 300, "--diameter-m", 0.92,
              "--flat-length-mm", 35, "--oor-mm", 0.3, "--json")  # fmt: skip
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["flat"]["limit_mm"] == 30 and d["flat"]["pass"] is False
    assert d["flat"]["margin_mm"] == pytest.approx(-5)
    assert d["oor"]["limit_mm"] == 0.5 and d["oor"]["pass"] is True
    assert d["oor"]["margin_mm"] == pytest.approx(0.2)
    assert d["flat"]["rule"]["row"] == 6 and d["oor"]["rule"]["kind"] == "oor"


def test_check_en15313_limits_only_and_no_permitted_value():
    res = run("check", "en15313", "--axle-load-t", 20, "--speed-kmh", 100, "--diameter-m", 0.6,
              "--json")  # fmt: skip
    d = json.loads(res.stdout)
    assert d["flat"]["limit_mm"] is None and "value_mm" not in d["flat"]
    assert d["oor"]["limit_mm"] == 0.7 and "pass" not in d["oor"]
    res = run("check", "en15313", "--axle-load-t", 20, "--speed-kmh", 100, "--diameter-m", 0.6,
              "--flat-length-mm", 10)  # fmt: skip
    assert res.exit_code == 0
    assert "no permitted value" in res.stdout and "no verdict" in res.stdout


def test_check_en15313_custom_table(tmp_path):
    t = tmp_path / "plan.csv"
    t.write_text(
        "kind,axle_load_min_t,axle_load_max_t,speed_min_kmh,speed_max_kmh,diameter_min_m,"
        "diameter_max_m,limit_mm\nflat,,,,,,,20\noor,,,,,,,0.2\n"
    )
    res = run("check", "en15313", "--axle-load-t", 17, "--speed-kmh", 300, "--diameter-m", 0.92,
              "--table", t, "--json")  # fmt: skip
    d = json.loads(res.stdout)
    assert d["flat"]["limit_mm"] == 20 and d["flat"]["rule"]["table"] == "plan.csv"
