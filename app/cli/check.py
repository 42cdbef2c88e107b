"""CLI command: ``wheelpoly check en15313`` (see app.cli)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from app.cli._root import check_app, fail, read_text_input


@check_app.command("en15313")
def check_en15313(
    axle_load_t: Annotated[float, typer.Option("--axle-load-t", help="Static axle load [t].")],
    speed_kmh: Annotated[float, typer.Option("--speed-kmh", help="Maximum speed [km/h].")],
    diameter_m: Annotated[float, typer.Option("--diameter-m", help="Wheel diameter [m].")],
    flat_length_mm: Annotated[
        float | None, typer.Option("--flat-length-mm", help="Tread-flat length [mm].")
    ] = None,
    oor_mm: Annotated[
        float | None,
        typer.Option("--oor-mm", help="Out-of-round: peak-to-peak radius deviation [mm]."),
    ] = None,
    table: Annotated[
        Path | None,
        typer.Option("--table", help="A maintenance-plan table (CSV, same columns)."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the verdicts as JSON.")] = False,
) -> None:
    """EN 15313 tread-flat and out-of-round limits, and verdicts for given values."""
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.standards import en15313

    try:
        tab = None
        if table is not None:
            tab = en15313.load_table(read_text_input(table), source=table.name)
        flat = en15313.check_flat(
            flat_length_mm,
            axle_load_t=axle_load_t,
            speed_kmh=speed_kmh,
            diameter_m=diameter_m,
            table=tab,
        )
        oor = en15313.check_oor(oor_mm, speed_kmh=speed_kmh, diameter_m=diameter_m, table=tab)
    except InvalidInput as exc:
        fail(exc.message)
    d = {"flat": _strip(flat.to_dict()), "oor": _strip(oor.to_dict())}
    if as_json:
        typer.echo(json.dumps(d, indent=2, allow_nan=False))
        raise typer.Exit(0)
    for name, v in (("tread flat length", d["flat"]), ("out-of-round (p-p radius)", d["oor"])):
        lim = "no permitted value" if v["limit_mm"] is None else f"limit {v['limit_mm']:g} mm"
        line = f"{name}: {lim}"
        if "value_mm" in v:
            verdict = {True: "PASS", False: "FAIL", None: "no verdict"}[v["pass"]]
            margin = "" if v["margin_mm"] is None else f", margin {v['margin_mm']:g} mm"
            line += f"; value {v['value_mm']:g} mm: {verdict}{margin}"
        typer.echo(line)
        typer.echo(f"  rule: {v['rule']['text']} ({v['rule']['table']}, line {v['rule']['line']})")


def _strip(v: dict) -> dict:
    """Keep value_mm/pass/margin_mm only when a value was given (as the CLI contract says)."""
    if v["value_mm"] is None:
        return {k: x for k, x in v.items() if k not in ("value_mm", "pass", "margin_mm")}
    return v
