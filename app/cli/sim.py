"""CLI commands: ``wheelpoly simulate`` (time domain); ``track-receptance`` and ``frf``
(frequency domain, section at the end of this file)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from app.cli._root import cli, fail


def _parse_sets(items: list[str] | None) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items or []:
        if "=" not in item:
            fail(f"--set: expected key=value (e.g. track.pad_stiffness=120e6), got {item!r}")
        key, value = item.split("=", 1)
        out[key.strip()] = value.strip()
    return out


def load_scenario(scenario_path: Path | None, sets: list[str] | None):
    """The default scenario, or one from a JSON file, with ``--set`` overrides applied."""
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.sim import Scenario

    try:
        if scenario_path is not None:
            try:
                text = scenario_path.read_text(encoding="utf-8")
            except OSError as exc:
                fail(f"cannot read {scenario_path}: {exc.strerror or exc}")
            scenario = Scenario.from_json(text)
        else:
            scenario = Scenario()
        return scenario.with_overrides(_parse_sets(sets))
    except InvalidInput as exc:
        fail(exc.message)


@cli.command("simulate")
def simulate_cmd(
    speed_kmh: Annotated[float, typer.Option("--speed-kmh", help="Running speed [km/h].")],
    order: Annotated[
        int | None, typer.Option("--order", help="Polygon order N of the wheel roughness.")
    ] = None,
    amplitude_mm: Annotated[
        float | None,
        typer.Option("--amplitude-mm", help="Radius-deviation amplitude of that order [mm]."),
    ] = None,
    flat_length_mm: Annotated[
        float | None,
        typer.Option("--flat-length-mm", help="Add a haversine flat of this length [mm]."),
    ] = None,
    revolutions: Annotated[
        float, typer.Option("--revolutions", help="Simulated wheel revolutions.")
    ] = 15.0,
    rigid_wheelset: Annotated[
        bool, typer.Option("--rigid-wheelset", help="Rigid wheelsets (no bending modes).")
    ] = False,
    wheels: Annotated[
        str,
        typer.Option("--wheels", help="Wheels carrying the roughness, e.g. 1L,1R,2L."),
    ] = "1L,1R",
    scenario_path: Annotated[
        Path | None, typer.Option("--scenario", help="Scenario JSON file (default parameters).")
    ] = None,
    sets: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a parameter, e.g. track.pad_stiffness=120e6."),
    ] = None,
    axlebox_out: Annotated[
        Path | None,
        typer.Option(
            "--axlebox-out",
            help="Write the simulated axle-box recording of box 1L (.csv or .parquet).",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Simulate the EMU running over slab track with wheel roughness (time domain)."""
    import numpy as np

    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.sim import harmonic, haversine_flat, simulate, wheel_roughness

    scenario = load_scenario(scenario_path, sets)
    if rigid_wheelset:
        scenario = scenario.with_overrides({"wheelset.flexible": False})
    if (order is None) != (amplitude_mm is None):
        fail("--order and --amplitude-mm go together")
    try:
        radius = scenario.wheelset.wheel_radius
        r = np.zeros(3600)
        if order is not None:
            r = r + harmonic(order, amplitude_mm * 1e-3)
        if flat_length_mm is not None:
            r = r + haversine_flat(flat_length_mm * 1e-3, radius)
        names = [w.strip().upper() for w in wheels.split(",") if w.strip()]
        rough = wheel_roughness(dict.fromkeys(names, r))
        result = simulate(scenario, rough, speed_kmh=speed_kmh, revolutions=revolutions)
        if axlebox_out is not None:
            fmt = "parquet" if axlebox_out.suffix.lower() == ".parquet" else "csv"
            axlebox_out.write_bytes(result.write_axlebox("1L", fmt))
    except InvalidInput as exc:
        fail(exc.message)
    except OSError as exc:
        fail(f"cannot write {axlebox_out}: {exc.strerror or exc}")
    doc = result.to_dict()
    if as_json:
        print(json.dumps(doc, indent=2))
        return
    run = doc["run"]
    print(
        f"simulated {run['simulated_time_s']:.3f} s in {run['wall_time_s']:.2f} s "
        f"(dt {run['dt_s']:g} s, {run['n_rail_modes']} rail modes, rail {run['rail_length_m']:g} m,"
        f" {run['contact_losses']} contact losses)"
    )
    print("wheel  max kN   min kN  loss   dominant Hz")
    for w in doc["wheels"]:
        freqs = ", ".join(f"{f:.0f}" for f in w["dominant_frequencies_hz"])
        print(
            f"{w['wheelset']}{w['side']}   {w['max_contact_force_kn']:7.1f}  "
            f"{w['min_contact_force_kn']:7.1f}  {w['contact_loss_fraction']:.3f}  {freqs}"
        )


# =========================================================================================
# Frequency-domain commands (owner: frequency engineer): `track-receptance`, `frf`.
# Add them below this line; `load_scenario(path, sets)` above gives the scenario with
# the --scenario/--set options applied.
# =========================================================================================
