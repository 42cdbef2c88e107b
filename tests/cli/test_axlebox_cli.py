"""``wheelpoly analyze axlebox``: JSON fields, text output, one-line errors (exit 2)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from app.cli import cli
from wheelpoly_core.axlebox import AxleboxRecording
from wheelpoly_core.formats import write_axlebox_parquet

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "axlebox" / "constant_100kmh.csv"
runner = CliRunner()


def run(*args):
    return runner.invoke(cli, ["analyze", "axlebox", *map(str, args)])


def test_json_output_of_the_fixture():
    res = run(FIXTURE, "--radius-m", 0.45, "--window-s", 1, "--json")
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["unit"] == "g"
    m = d["moving_rms"]
    assert {"window_s", "mean", "max", "p99_85"} <= set(m)
    # fixture: 0.2 g at order 1, 2 g at order 20, σ = 0.1 g noise (offset removed):
    # RMS = √(0.2²/2 + 2²/2 + 0.1²) = 1.4248 g (±0.5 % for the 5-decimal rounding and noise)
    rms = math.sqrt(0.2**2 / 2 + 2.0**2 / 2 + 0.1**2)
    assert m["mean"] == pytest.approx(rms, rel=5e-3)
    assert m["window_s"] == 1.0
    f_rot = 100 / 3.6 / (2 * math.pi * 0.45)
    top = d["peaks"][0]
    assert set(top) >= {"frequency_hz", "level", "order"}
    assert top["frequency_hz"] == pytest.approx(20 * f_rot, abs=0.1)
    assert top["order"] == pytest.approx(20.0, abs=0.01)
    assert top["level"] == pytest.approx(2.0, rel=0.02)
    orders = {o["order"]: o["level"] for o in d["order_spectrum"]}
    # 1 kHz sampling gives only 5 samples per order-20 cycle: resampling costs ≤ 3 %
    assert orders[20] == pytest.approx(2.0, rel=0.03)
    assert orders[1] == pytest.approx(0.2, rel=0.05)


def test_text_output_and_constant_speed_option(tmp_path):
    t = np.arange(20_000) / 5000.0
    rec = AxleboxRecording(np.sin(2 * np.pi * 400 * t), 5000.0, unit="m/s2")
    path = tmp_path / "r.parquet"
    path.write_bytes(write_axlebox_parquet(rec))
    res = run(path, "--radius-m", 0.43)
    assert res.exit_code == 0, res.output
    assert "moving RMS" in res.stdout and "99.85 %" in res.stdout
    assert "no speed" in res.stdout
    res = run(path, "--radius-m", 0.43, "--speed-kmh", 300, "--json")
    d = json.loads(res.stdout)
    order = 400 / (300 / 3.6 / (2 * math.pi * 0.43))  # n = f·2πR/v = 12.97
    assert d["peaks"][0]["order"] == pytest.approx(order, rel=1e-3)
    # a unit sine: moving RMS 1/√2 (the 4 s record holds whole periods, rel 1e-9) and the
    # order-tracked line at the same non-integer order (within 0.01, resolution 1/16,
    # interpolated) with level 1 (the angle resampling at 180 samples/rev costs < 1 %)
    assert d["moving_rms"]["mean"] == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert d["order_peaks"][0]["order"] == pytest.approx(order, abs=0.01)
    assert d["order_peaks"][0]["level"] == pytest.approx(1.0, rel=0.01)
    assert len(d["order_spectrum"]) >= 40


@pytest.mark.parametrize(
    ("content", "args", "needle"),
    [
        (b"time_s,accel_g\n0,1\n0.001,x\n", (), "field 'accel_g', line 3"),
        (b"time_s,force\n0,1\n", (), "field 'accel'"),
        (None, ("--sample-rate-hz", 5000), "field 'sample_rate_hz'"),
        (None, ("--radius-m", 40), "field 'radius_m'"),
    ],
)
def test_errors_are_one_line_and_exit_2(tmp_path, content, args, needle):
    path = tmp_path / "bad.csv"
    if content is None:
        rows = "\n".join(f"{i / 1000:.3f},{math.sin(i / 5):.4f}" for i in range(3000))
        content = ("time_s,accel_g\n" + rows + "\n").encode()
    path.write_bytes(content)
    argv = [path, *args] if "--radius-m" in args else [path, "--radius-m", 0.43, *args]
    res = run(*argv)
    assert res.exit_code == 2
    assert needle in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_missing_file(tmp_path):
    res = run(tmp_path / "missing.csv", "--radius-m", 0.43)
    assert res.exit_code == 2
    assert "cannot read" in res.stderr


def test_circumference_option(tmp_path):
    fs, v, true_c = 2000.0, 200.0, 2.8
    t = np.arange(int(15 * fs)) / fs
    theta = v / 3.6 * t / true_c
    x = 0.5 * np.sin(2 * np.pi * theta) + 3.0 * np.sin(2 * np.pi * 15 * theta)
    rec = AxleboxRecording(x, fs, speed_kmh=v)
    path = tmp_path / "r.parquet"
    path.write_bytes(write_axlebox_parquet(rec))
    res = run(path, "--radius-m", 0.44, "--estimate-circumference", "--json")
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    # ≈ 300 revolutions: grid 1/(2·300·40) ≈ 4e-5
    assert d["circumference_m"] == pytest.approx(true_c, rel=1e-4)
    assert d["peaks"][0]["order"] == pytest.approx(15.0, abs=0.01)
    res = run(path, "--radius-m", 0.44, "--estimate-circumference")
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("circumference"))
    assert float(line.split(":")[1].split()[0]) == pytest.approx(true_c, rel=1e-4)


def test_report_unit_conversion():
    res = run(FIXTURE, "--radius-m", 0.45, "--window-s", 1, "--json", "--report-unit", "m/s2")
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["unit"] == "m/s2"
    rms_g = math.sqrt(0.2**2 / 2 + 2.0**2 / 2 + 0.1**2)
    assert d["moving_rms"]["mean"] == pytest.approx(rms_g * 9.80665, rel=5e-3)
    res = run(FIXTURE, "--radius-m", 0.45, "--report-unit", "furlong")
    assert res.exit_code == 2 and "field 'unit'" in res.stderr
