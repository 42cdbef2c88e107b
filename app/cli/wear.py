"""CLI command ``wheelpoly wear-iterate``: the long-term wear iteration of the car's wheels."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from app.cli._car_options import (
    CarOption,
    DutyCycleOption,
    ScenarioOption,
    SetsOption,
    TrainsetOption,
    model_options,
)
from app.cli._root import cli, fail, read_input, read_text_input


def _wheels(spec: str | None) -> list[int]:
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.wear.initial import parse_wheel

    if spec is None:
        return [0, 1]  # both wheels of wheelset 1
    try:
        out = [parse_wheel(w) for w in spec.split(",") if w.strip()]
    except InvalidInput as exc:
        fail(f"--wheel: {exc.message}")
    if not out:
        fail("--wheel: name at least one wheel, e.g. 2L")
    return out


def _rail(spec: str, length: float, scale: float, seed: int):
    """Rail irregularity of ``--rail-roughness``: ``none``, ``iso3095`` (the engine's ISO 3095
    limit-curve shape over ``length`` m, seeded) or a CSV file (position_m + values), times
    ``scale`` (:func:`wheelpoly_core.sim.roughness.rail_irregularity`)."""
    from wheelpoly_core.sim.roughness import rail_irregularity

    key = spec.strip().lower()
    source = key if key in ("none", "iso3095") else read_text_input(Path(spec))
    return rail_irregularity(source, length=length, scale=scale, seed=seed)


class _Bar:
    """A one-line progress bar on stderr: iteration, distance, ETA."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled = total, enabled

    def __call__(self, p) -> None:
        if not self.enabled:
            return
        width = 30
        done = int(width * p.iteration / max(p.n_iterations, 1))
        sys.stderr.write(
            f"\r[{'#' * done}{'.' * (width - done)}] iteration {p.iteration}/{p.n_iterations}"
            f"  {p.distance_km:9.0f} km  ETA {p.eta_s:6.1f} s"
        )
        if p.iteration == p.n_iterations:
            sys.stderr.write("\n")
        sys.stderr.flush()


@cli.command("wear-iterate")
def wear_iterate_cmd(
    speed_kmh: Annotated[float, typer.Option("--speed-kmh", help="Running speed (km/h).")],
    iterations: Annotated[
        int, typer.Option("--iterations", help="Number of wear iterations.")
    ] = 50,
    distance_km: Annotated[
        float, typer.Option("--distance-km", help="Distance per iteration (km).")
    ] = 550.0,
    revolutions: Annotated[
        float | None,
        typer.Option(
            "--revolutions",
            help="Worn wheel revolutions per iteration (default 10; 15 before 2026-12-21, "
            "converged to the same results, docs/decisions/wear.md).",
        ),
    ] = None,
    initial_order: Annotated[
        int | None, typer.Option("--initial-order", help="Polygon order N of the initial wheel.")
    ] = None,
    initial_level_db: Annotated[
        float | None,
        typer.Option("--initial-level-db", help="Level of that order (dB re 1 µm, rms)."),
    ] = None,
    initial_profile: Annotated[
        Path | None,
        typer.Option("--initial-profile", help="Measured profile (.dat, .csv or .json)."),
    ] = None,
    wheel: Annotated[
        str | None,
        typer.Option(
            "--wheel",
            help="Wheel(s) with the initial condition, e.g. 2L or 1L,1R (default 1L,1R).",
        ),
    ] = None,
    rail_roughness: Annotated[
        str,
        typer.Option(
            "--rail-roughness",
            help="Rail irregularity: iso3095 (ISO 3095 limit shape, seeded), none or a CSV "
            "file (position_m + left_um,right_um or value_um).",
        ),
    ] = "iso3095",
    rail_roughness_scale: Annotated[
        float,
        typer.Option("--rail-roughness-scale", help="Amplitude factor of the rail irregularity."),
    ] = 1.0,
    rail_wear: Annotated[
        str,
        typer.Option(
            "--rail-wear",
            help="incoherent (default: the rail-driven wear scaled by sqrt(distance), from "
            "round-wheel runs on independent rail windows) or coherent (before issue 14: the "
            "whole run's wear by distance).",
        ),
    ] = "incoherent",
    seed: Annotated[int, typer.Option("--seed", help="Seed of every random draw.")] = 0,
    max_step_fraction: Annotated[
        float,
        typer.Option(
            "--max-step-fraction",
            help="Step control: largest wear step per iteration as a fraction of the wheel's "
            "peak-to-peak.",
        ),
    ] = 0.2,
    amplitude_floor_um: Annotated[
        float,
        typer.Option(
            "--amplitude-floor-um", help="Step control: smallest peak-to-peak it refers to."
        ),
    ] = 2.0,
    car: CarOption = None,
    duty_cycle: DutyCycleOption = None,
    trainset: TrainsetOption = None,
    scenario_path: ScenarioOption = None,
    sets: SetsOption = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write the history (one row per iteration and wheel)."),
    ] = None,
    save_state: Annotated[
        Path | None,
        typer.Option("--save-state", help="Write the final loop state (.npz) to resume later."),
    ] = None,
    resume: Annotated[
        Path | None,
        typer.Option("--resume", help="Continue from a saved state up to --iterations."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Long-term wear iteration: simulate, wear, reverse, repeat (all eight wheels); with
    --car, the car type's wheelset and its duty cycle (each iteration's distance split over the
    modes)."""
    import numpy as np

    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.wear import initial as ini
    from wheelpoly_core.wear.iteration import (
        WearLoopConfig,
        advance,
        rail_stock_length,
        start_wear_loop,
        state_from_bytes,
        state_to_bytes,
    )

    if (initial_order is None) != (initial_level_db is None):
        fail("--initial-order and --initial-level-db go together")
    if initial_order is not None and initial_profile is not None:
        fail("give either --initial-order/--initial-level-db or --initial-profile")
    wheels = _wheels(wheel)
    for opt, path in (("--out", out), ("--save-state", save_state)):
        if path is not None and not path.parent.is_dir():  # before minutes of simulation
            fail(f"{opt}: cannot write {path}: no directory {path.parent}")
    t_start = time.perf_counter()
    try:
        if resume is not None:
            if car is not None or duty_cycle is not None or trainset is not None:
                fail("--car/--duty-cycle/--trainset-type: a resumed loop keeps its saved ones")
            state = state_from_bytes(read_input(resume))
            if iterations < state.iteration:
                fail(f"--iterations {iterations} is below the saved state's {state.iteration}")
            import dataclasses

            state = dataclasses.replace(
                state, config=dataclasses.replace(state.config, n_iterations=iterations)
            )
        else:
            from wheelpoly_core.wear.duty_loop import loop_duty_cycle

            opts = model_options(
                scenario_path, sets, car=car, duty_cycle=duty_cycle, trainset_type=trainset,
                speed_kmh=speed_kmh,
            )  # fmt: skip
            scenario = opts.scenario
            loop_kw = {}
            if opts.car_type is not None:
                loop_kw["duty_cycle"] = loop_duty_cycle(
                    opts.duty_cycle, opts.car_type, opts.condition
                )
            elif opts.condition is not None:
                loop_kw["wear"] = {"operating": opts.condition.to_dict()}
            config = WearLoopConfig(
                speed_kmh=speed_kmh,
                n_iterations=iterations,
                distance_km=distance_km,
                **({} if revolutions is None else {"revolutions": revolutions}),
                seed=seed,
                max_step_fraction=max_step_fraction,
                amplitude_floor_um=amplitude_floor_um,
                # an explicit rail (--set track.rail_length=… or a scenario file) is kept;
                # otherwise the loop fits the shortest whole number of bays
                fit_rail_length=scenario_path is None and "track.rail_length" not in opts.overrides,
                rail_wear=rail_wear,
                **loop_kw,
            )
            r = np.zeros(3600)
            if initial_order is not None:
                r = ini.harmonic_profile(initial_order, level_db=initial_level_db)
            elif initial_profile is not None:
                r = ini.measured_profile(
                    read_input(initial_profile),
                    filename=initial_profile.name,
                    radius_m=scenario.wheelset.wheel_radius,
                )
            profiles = ini.initial_profiles(dict.fromkeys(wheels, r))
            # incoherent rail wear: a stock of rail long enough for independent windows
            length = rail_stock_length(scenario, config)
            rail = _rail(rail_roughness, length, rail_roughness_scale, seed)
            state = start_wear_loop(
                profiles, scenario=scenario, config=config, rail_irregularity=rail
            )
        first = state.iteration
        t_loop = time.perf_counter()
        state = advance(state, progress=_Bar(iterations, enabled=True))
        loop_wall = time.perf_counter() - t_loop
    except InvalidInput as exc:
        fail(exc.message)
    wall = time.perf_counter() - t_start
    try:
        if out is not None:
            df = state.to_pandas()
            if out.suffix.lower() == ".csv":
                df.to_csv(out, index=False)
            else:
                df.to_parquet(out, index=False)
        if save_state is not None:
            save_state.write_bytes(state_to_bytes(state))
    except OSError as exc:
        fail(f"cannot write {exc.filename or out or save_state}: {exc.strerror or exc}")
    doc = state.to_dict()
    if resume is None:
        doc["configuration"]["car_type"] = None if car is None else opts.car_type.name
        doc["configuration"]["rail_roughness"] = rail_roughness
        doc["configuration"]["rail_roughness_scale"] = rail_roughness_scale
    n_run = state.iteration - first
    doc["run"] = {
        "wall_time_s": wall,
        "seconds_per_iteration": loop_wall / n_run if n_run else 0.0,
        "iterations": state.iteration,
        "total_distance_km": state.cumulative_distance_m / 1e3,
        "step_adjustments": len(state.adjustments),
    }
    if as_json:
        print(json.dumps(doc, allow_nan=False))
        return
    print(
        f"{state.iteration} iterations, {state.cumulative_distance_m / 1e3:.0f} km in "
        f"{wall:.1f} s ({doc['run']['seconds_per_iteration']:.2f} s/iteration), "
        f"{len(state.adjustments)} step adjustment(s), seed {state.config.seed}"
    )
    print("wheel  dominant  ptp µm   level dB  max kN  min kN  wear µm")
    last = doc["iterations"][-1] if doc["iterations"] else doc["initial"]
    for w in last["wheels"]:
        dom = w["dominant_order"]
        lv = w["orders"][dom - 1]["level_db"] if dom else None
        print(
            f"{w['wheelset']}{w['side']}     {dom if dom else '-':>4}  {w['peak_to_peak_um']:7.2f}"
            f"  {lv if lv is not None else float('nan'):8.2f}"
            f"  {w.get('max_contact_force_kn', float('nan')):6.1f}"
            f"  {w.get('min_contact_force_kn', float('nan')):6.1f}"
            f"  {w.get('wear_depth_mean_um', float('nan')):7.3f}"
        )
