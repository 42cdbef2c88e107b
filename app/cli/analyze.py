"""CLI command: ``wheelpoly analyze profile PATH`` (see app.cli)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from app.cli._root import analyze_app, fail, read_input


@analyze_app.command("profile")
def analyze_profile_cmd(
    path: Annotated[Path, typer.Argument(help="Profile: device .dat, CSV or JSON.")],
    radius_m: Annotated[
        float | None,
        typer.Option(
            "--radius-m",
            help="Wheel rolling radius [m]; checks the record is one revolution.",
        ),
    ] = None,
    max_order: Annotated[int, typer.Option("--max-order", help="Highest order reported.")] = 40,
    band: Annotated[
        str | None,
        typer.Option("--band", help="Orders searched for the dominant order, LOW-HIGH."),
    ] = None,
    allow_partial: Annotated[
        bool, typer.Option("--allow-partial", help="Analyse a partial revolution anyway.")
    ] = False,
    circumference_mm: Annotated[
        float | None,
        typer.Option("--circumference-mm", help="Exact circumference [mm] (default N·Δx)."),
    ] = None,
    spikes: Annotated[
        bool, typer.Option("--spikes", help="Remove spikes (>20 µm from the 5-sample median).")
    ] = False,
    curvature_radius_mm: Annotated[
        float | None,
        typer.Option(
            "--curvature-radius-mm", help="Curvature processing radius [mm] for the bands."
        ),
    ] = None,
    fmt: Annotated[
        str | None, typer.Option("--format", help="Force the format: dat, csv or json.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the analysis as JSON.")] = False,
) -> None:
    """Order spectrum, peak-to-peak, flats and one-third-octave bands of a wheel profile."""
    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.formats import read_profile

    band_t = None
    if band is not None:
        try:
            lo, hi = (int(v) for v in band.split("-", 1))
            band_t = (lo, hi)
        except ValueError:
            fail(f"--band: expected LOW-HIGH (e.g. 10-30), got {band!r}")
    data = read_input(path)
    try:
        profile = read_profile(data, filename=path.name, fmt=fmt)
        result = analyze_profile(
            profile,
            radius_m=radius_m,
            max_order=max_order,
            band=band_t,
            allow_partial=allow_partial,
            circumference_mm=circumference_mm,
            spikes=spikes,
            curvature_radius_mm=curvature_radius_mm,
        )
    except InvalidInput as exc:
        fail(f"{path.name}: {exc.message}")
    d = result.to_dict()
    if as_json:
        typer.echo(json.dumps(d, indent=2, allow_nan=False))
        return
    typer.echo(
        f"{path.name}: {d['n_samples']} samples, C = {d['circumference_mm']:.1f} mm, "
        f"R0 = {d['mean_radius_m']:.4f} m ({d['radius_source']}), "
        f"revolution {d['revolution']['status']}"
    )
    typer.echo(
        f"peak-to-peak {d['peak_to_peak_um']:.1f} µm "
        f"({d['peak_to_peak_without_order1_um']:.1f} µm without order 1); "
        f"OOR {d['oor_mm']:.3f} mm (peak-to-peak radius deviation)"
    )
    o1 = d["order1"]
    if o1:
        typer.echo(f"order 1 (eccentricity): {o1['amplitude_um']:.2f} µm, {_db(o1['level_db'])}")
    typer.echo(f"dominant order in {d['band'][0]}-{d['band'][1]}: {d['dominant_order']}")
    typer.echo(f"{'order':>5} {'ampl µm':>9} {'rms µm':>8} {'dB re 1µm':>9} {'λ mm':>8}")
    for o in d["orders"]:
        typer.echo(
            f"{o['order']:>5} {o['amplitude_um']:>9.2f} {o['rms_um']:>8.2f} "
            f"{_db(o['level_db']):>9} {o['wavelength_mm']:>8.1f}"
        )
    if d["flats"]:
        typer.echo("flats (haversine-equivalent length from the width at half depth):")
        for f in d["flats"]:
            typer.echo(
                f"  at {f['position_mm']:.1f} mm: depth {f['depth_mm']:.3f} mm, "
                f"length {f['length_mm']:.1f} mm"
            )
    else:
        typer.echo("flats: none found")
    if d["third_octave"]:
        typer.echo("one-third-octave bands (λ mm: dB re 1 µm):")
        typer.echo(
            "  "
            + ", ".join(f"{b['wavelength_mm']:g}: {_db(b['level_db'])}" for b in d["third_octave"])
        )
    for w in d["warnings"]:
        typer.echo(f"warning: {w}")


def _db(v: float | None) -> str:
    return "-inf" if v is None else f"{v:.1f}"
