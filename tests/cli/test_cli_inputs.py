"""Input files the CLI cannot read give one line naming the file and the reason, exit 2."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from app.cli import cli

runner = CliRunner()

EN15313 = ["check", "en15313", "--axle-load-t", "17", "--speed-kmh", "300", "--diameter-m", "0.86"]


def _one_line_error(result, needle: str) -> None:
    assert result.exit_code == 2
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1, result.output
    assert lines[0].startswith("wheelpoly: error: cannot read ")
    assert needle in lines[0]


@pytest.mark.parametrize(
    "args",
    [
        ["analyze", "profile"],
        ["analyze", "axlebox", "--radius-m", "0.43"],
    ],
)
def test_missing_measurement_file(tmp_path, args):
    missing = tmp_path / "nope.dat"
    argv = [*args[:2], str(missing), *args[2:]]
    _one_line_error(runner.invoke(cli, argv), "No such file")


def test_table_not_utf8(tmp_path):
    table = tmp_path / "plan.csv"
    table.write_bytes(b"\xff\xfekind,limit_mm\n")
    _one_line_error(runner.invoke(cli, [*EN15313, "--table", str(table)]), "not UTF-8 text")


def test_scenario_not_utf8(tmp_path):
    scenario = tmp_path / "scenario.json"
    scenario.write_bytes(b"\x80{}")
    result = runner.invoke(cli, ["frf", "--scenario", str(scenario), "--json"])
    _one_line_error(result, "not UTF-8 text")
