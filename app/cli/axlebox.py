"""CLI command: ``wheelpoly analyze axlebox PATH --radius-m R`` (see app.cli)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from app.cli._root import analyze_app, fail, read_input


@analyze_app.command("axlebox")
def analyze_axlebox(
    path: Annotated[Path, typer.Argument(help="Recording: CSV or Parquet.")],
    radius_m: Annotated[float, typer.Option("--radius-m", help="Wheel rolling radius [m].")],
    sample_rate_hz: Annotated[
        float | None,
        typer.Option("--sample-rate-hz", help="Sample rate [Hz] (checked against time_s)."),
    ] = None,
    speed_kmh: Annotated[
        float | None,
        typer.Option("--speed-kmh", help="Constant speed [km/h] when the file has none."),
    ] = None,
    window_s: Annotated[
        float, typer.Option("--window-s", help="Moving-RMS and spectrum window [s].")
    ] = 2.0,
    unit: Annotated[
        str | None,
        typer.Option("--unit", help="Unit of a bare 'accel' column: m/s2 or g."),
    ] = None,
    report_unit: Annotated[
        str | None,
        typer.Option("--report-unit", help="Report in this unit (m/s2 or g; default: input's)."),
    ] = None,
    estimate_circumference: Annotated[
        bool,
        typer.Option(
            "--estimate-circumference",
            help="Estimate the rolling circumference from the signal and use it for orders.",
        ),
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the analysis as JSON.")] = False,
) -> None:
    """Moving RMS, spectral peaks mapped to wheel orders, and the order spectrum."""
    from wheelpoly_core.axlebox import analyze_recording
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.formats import read_axlebox

    data = read_input(path)
    try:
        rec = read_axlebox(
            data, filename=path.name, unit=unit, sample_rate_hz=sample_rate_hz,
            speed_kmh=speed_kmh,
        )  # fmt: skip
        result = analyze_recording(
            rec, radius_m=radius_m, window_s=window_s, unit=report_unit,
            estimate_circumference_from_signal=estimate_circumference,
        )  # fmt: skip
    except InvalidInput as exc:
        fail(f"{path.name}: {exc.message}")
    d = result.to_dict()
    if as_json:
        typer.echo(json.dumps(d, indent=2, allow_nan=False))
        return
    u = d["unit"]
    m = d["moving_rms"]
    typer.echo(f"{path.name}: {rec.n_samples} samples at {rec.sample_rate_hz:g} Hz")
    typer.echo(
        f"moving RMS ({m['window_s']:g} s windows, hop {m['hop_s']:g} s, n={m['n_windows']}): "
        f"mean {m['mean']:.4g} {u}, max {m['max']:.4g} {u}, 99.85 % {m['p99_85']:.4g} {u}"
    )
    sp = d["spectrum"]
    if sp.get("speed_kmh") is not None:
        typer.echo(f"spectrum at {sp['speed_kmh']:.1f} km/h ({sp['n_averages']} averages)")
    typer.echo("peaks:  frequency_hz   level (0-pk)   order")
    for p in d["peaks"]:
        order = f"{p['order']:.2f}" if p["order"] is not None else "-"
        typer.echo(f"        {p['frequency_hz']:12.2f}   {p['level']:10.4g} {u}   {order}")
    if d["circumference_m"] is not None:
        typer.echo(f"circumference estimated from the signal: {d['circumference_m']:.4f} m")
    if d["order_spectrum"] is not None:
        typer.echo("order peaks (order tracking):")
        for p in d["order_peaks"]:
            typer.echo(f"        order {p['order']:7.2f}   {p['level']:10.4g} {u}")
    for w in d["warnings"]:
        typer.echo(f"warning: {w}")
