"""CLI command ``wheelpoly forecast`` (one wheel) and the readers it shares with
``wheelpoly backtest`` (:mod:`app.cli.backtest`)."""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any

import typer

from app.cli._car_options import (
    CarOption,
    DutyCycleOption,
    SetsOption,
    TrainsetOption,
    model_options,
)
from app.cli._root import cli, fail, read_input, read_text_input

SHAPES_HELP = (
    "Growth shapes the forecast may weigh, comma-separated (default all: physics, rate, "
    "quadratic, rm_law, linear_um, recent), e.g. the set that won on your fleet's "
    "`wheelpoly backtest --histories ... --shapes`."
)


def shapes_option(physics_only: bool, shapes: str | None):
    """The ``shapes`` argument of the core from ``--physics-only`` / ``--shapes`` (exits with
    a message naming the option for an unknown shape or both options)."""
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.prognosis.model_choice import shape_set

    if shapes is None:
        return not physics_only
    if physics_only:
        fail("give --physics-only or --shapes, not both")
    try:
        return shape_set(shapes)
    except InvalidInput as exc:
        fail(f"--shapes: {exc.problem}")


#: ``--growth-csv`` and ``--horizon-km`` (``forecast`` and ``backtest``)
GrowthCsvOption = Annotated[
    Path | None,
    typer.Option(
        "--growth-csv",
        help="Growth rates order,growth_db_per_1000km instead of the screening model.",
    ),
]
HorizonKmOption = Annotated[float, typer.Option("--horizon-km", help="Distance forecast [km].")]

MAX_ORDER = 40
HISTORY_COLUMNS = ("path", "mileage_km", "measured_at")


def _csv_records(
    path: Path, required: tuple[str, ...], columns: str, if_empty: str | None = None
) -> Iterator[tuple[int, dict[str, str]]]:
    """(line number, {column: cell}) of each data row of the CSV *path*, in file order.

    Blank rows and rows starting with ``#`` are skipped; the first other row is the header
    (lower-cased) and must hold the *required* columns (else a one-line error naming
    *columns*); every data row must have as many cells as the header.  With *if_empty*, a
    file with no header row is an error with that text."""
    name = str(path)
    header = None
    for line_no, row in enumerate(csv.reader(io.StringIO(read_text_input(path))), start=1):
        cells = [c.strip() for c in row]
        if not cells or all(c == "" for c in cells) or cells[0].startswith("#"):
            continue
        if header is None:
            header = [c.lower() for c in cells]
            if not set(required) <= set(header):
                fail(f"{name}: line {line_no}: expected the columns {columns}")
            continue
        if len(cells) != len(header):
            fail(f"{name}: line {line_no}: expected {len(header)} values, got {len(cells)}")
        yield line_no, dict(zip(header, cells, strict=True))
    if header is None and if_empty is not None:
        fail(f"{name}: {if_empty}")


def read_growth_csv(path: Path):
    """Growth rates [dB per 1 000 km] of orders 1…40 from a CSV ``order,growth_db_per_1000km``
    (orders not listed grow at 0); errors name the file and the line."""
    import numpy as np

    name = str(path)
    g = np.zeros(MAX_ORDER)
    records = _csv_records(
        path, ("order", "growth_db_per_1000km"), "order,growth_db_per_1000km", "no growth rows"
    )
    for line_no, rec in records:
        try:
            n, v = int(rec["order"]), float(rec["growth_db_per_1000km"])
        except ValueError:
            fail(f"{name}: line {line_no}: order must be a whole number and the growth a number")
        if not (1 <= n <= MAX_ORDER and math.isfinite(v)):
            fail(f"{name}: line {line_no}: order must be 1-{MAX_ORDER} and the growth finite")
        g[n - 1] = v
    return g


def _analyse(data: bytes, filename: str, radius_m: float | None, where: str):
    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.formats import read_profile

    try:
        profile = read_profile(data, filename=filename)
        return analyze_profile(profile, radius_m=radius_m, max_order=MAX_ORDER, third_octave=False)
    except InvalidInput as exc:
        fail(f"{where}: {exc.message}")


def read_history(path: Path, radius_m: float | None):
    """The :class:`WheelHistory` of a history CSV (``path,mileage_km[,measured_at]``; paths
    relative to the CSV; mileage since the last re-profiling, increasing; ≥ 3 rows)."""
    from wheelpoly_core.prognosis import MIN_PROFILES, WheelHistory

    name = str(path)
    rows: list[tuple[int, Path, float, datetime | None]] = []
    for line_no, rec in _csv_records(path, ("path", "mileage_km"), "path,mileage_km[,measured_at]"):
        try:
            mileage = float(rec["mileage_km"])
        except ValueError:
            fail(f"{name}: line {line_no}: mileage_km: not a number: {rec['mileage_km']!r}")
        if not (math.isfinite(mileage) and mileage >= 0):
            fail(f"{name}: line {line_no}: mileage_km: must be a number >= 0")
        when = None
        if rec.get("measured_at"):
            try:
                when = datetime.fromisoformat(rec["measured_at"])
            except ValueError:
                fail(
                    f"{name}: line {line_no}: measured_at: not an ISO date: {rec['measured_at']!r}"
                )
        if rows and mileage <= rows[-1][2]:
            fail(
                f"{name}: line {line_no}: mileage_km {mileage:g} is not above the previous row's "
                f"{rows[-1][2]:g} (rows oldest first, mileage since re-profiling increasing)"
            )
        if not rec["path"]:
            fail(f"{name}: line {line_no}: path: empty")
        rows.append((line_no, path.parent / rec["path"], mileage, when))
    if len(rows) < MIN_PROFILES:
        fail(
            f"{name}: {len(rows)} profile row(s); a history needs at least {MIN_PROFILES} "
            "(use --profile for a single profile)"
        )
    analyses = []
    for line_no, p, _, _ in rows:
        if not p.is_file():
            fail(f"{name}: line {line_no}: profile file not found: {p}")
        analyses.append(_analyse(read_input(p), p.name, radius_m, f"{name}: line {line_no}"))
    radius = radius_m if radius_m is not None else analyses[-1].mean_radius_m
    return WheelHistory(
        key=path.stem,
        mileage_km=tuple(r[2] for r in rows),
        analyses=tuple(analyses),
        radius_m=float(radius),
        measured_at=tuple(r[3] for r in rows),
    )


def limits_from_settings():
    """:class:`Limits` from the service settings (``WHEELPOLY_ORDER_LEVEL_ALARM_DB`` ...), as
    the service builds them (:func:`app.services.forecasts.limits_of`), except that the EN
    15313 row follows the command's own ``--speed-kmh``."""
    import dataclasses

    from app.core.config import Settings
    from app.services.forecasts import limits_of

    try:
        s = Settings()
    except ValueError as exc:
        fail(f"settings: {exc}")
    return dataclasses.replace(limits_of(s), en15313_speed_kmh=None)


def settings_risk() -> float:
    """The service setting ``forecast_risk`` (``WHEELPOLY_FORECAST_RISK``, default 0.10)."""
    from app.core.config import Settings

    try:
        return float(Settings().forecast_risk)
    except ValueError as exc:
        fail(f"settings: {exc}")


def _model_growth(speed_kmh, distribution, *, car, duty_cycle, trainset, sets):
    """The screening growth source with ``--car``/``--duty-cycle``/``--trainset-type``/
    ``--set`` (as ``wheelpoly screen`` resolves them): the car type's duty-cycle screening
    (``duty_screening.car_type_growth_source``), or the screening of the scenario and
    condition as ``--set`` changes them."""
    from wheelpoly_core import prognosis as fc
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.wear import duty_screening as dsc

    try:
        cruise = dsc.cruise_speed_kmh(speed_kmh, distribution)
    except InvalidInput as exc:
        fail(exc.message)
    opts = model_options(None, sets, car=car, duty_cycle=duty_cycle, trainset_type=trainset,
                         speed_kmh=cruise)  # fmt: skip
    try:
        if opts.car_type is None:
            return fc.screening_growth(
                speed_kmh, speed_distribution=distribution, scenario=opts.scenario,
                condition=opts.condition,
            )  # fmt: skip
        return dsc.car_type_growth_source(
            opts.car_type, speed_kmh=speed_kmh, speed_distribution=distribution,
            duty_cycle=opts.duty_cycle, trainset_type=opts.trainset_type,
            scenario=opts.base_scenario, overrides=opts.overrides, condition=opts.condition,
        )  # fmt: skip
    except InvalidInput as exc:
        fail(exc.message)


def _growth(mode: str, speed_kmh, distribution, growth_csv: Path | None, *, history=None,
            wheel: str = "1L", iterations: int = 50, model=None):  # fmt: skip
    from wheelpoly_core import prognosis as fc

    if model and any(v for v in model.values()):
        given = [f"--{k.replace('_', '-')}" for k, v in model.items() if v]
        given = [("--trainset-type" if g == "--trainset" else g) for g in given]
        if growth_csv is not None:
            fail(f"{given[0]}: not with --growth-csv (the rates are given there)")
        if mode == "full":
            fail(f"{given[0]}: --mode screening only (the wear loop's car and condition: "
                 "`wheelpoly wear-iterate --car ... --set ...`)")  # fmt: skip
        return _model_growth(speed_kmh, distribution, **model)
    if growth_csv is not None:
        return read_growth_csv(growth_csv)
    if mode == "full":
        from wheelpoly_core.errors import InvalidInput
        from wheelpoly_core.wear.iteration import WearLoopConfig

        if speed_kmh is None:
            fail("--mode full: needs --speed-kmh (the wear loop runs at one speed)")
        if not 1 <= iterations <= 500:
            fail(f"--iterations: must be within 1-500, got {iterations}")

        def progress(p):
            print(f"wear loop: iteration {p.iteration}/{p.n_iterations}, "
                  f"{p.distance_km:,.0f} km, {p.eta_s:.0f} s left", file=sys.stderr)  # fmt: skip

        try:
            return fc.full_growth(
                history.analyses[-1], wheel=wheel, speed_kmh=speed_kmh, progress=progress,
                config=WearLoopConfig(n_iterations=iterations),
            )  # fmt: skip
        except InvalidInput as exc:
            fail(f"--mode full: {exc.message}")
    return fc.screening_growth(speed_kmh, speed_distribution=distribution)


def measured_points(history, band: tuple[int, int]) -> list[dict[str, Any]]:
    """``{mileage_km, band_max_db, dominant_order, measured_at}`` of each profile."""
    import numpy as np

    out = []
    for i, a in enumerate(history.analyses):
        lv = np.asarray(a.orders.level_db, dtype=float)[band[0] - 1 : band[1]]
        when = history.measured_at[i] if history.measured_at else None
        out.append(
            {
                "mileage_km": float(history.mileage_km[i]),
                "band_max_db": float(np.max(lv)),
                "dominant_order": int(band[0] + int(np.argmax(lv))),
                "measured_at": when.isoformat() if when else None,
            }
        )
    return out


def run_forecast(history, growth, *, limits, speed_kmh, km_per_day, horizon_km, mode,
                 prior=None, axlebox=None, risk=None, shapes=True, order_error=False):  # fmt: skip
    """Calibrate the wheel on its own history (≥ 3 profiles), pooled with a fleet prior when
    one is given (the prior alone, or the default, otherwise), and forecast it from its latest
    profile: what ``wheelpoly forecast`` prints (*order_error*: the calibration's per-order
    model error, ``calibration.fit_wheel``)."""
    from wheelpoly_core import prognosis as fc
    from wheelpoly_core.errors import InsufficientData
    from wheelpoly_core.prognosis import calibration as cb

    own = None
    if history.n_profiles >= cb.MIN_PROFILES:
        try:
            own = cb.fit_history(history, growth, band=limits.band, order_error=order_error)
        except InsufficientData:
            own = None
    return fc.forecast_history(
        history, growth, calibration=cb.calibrate(own, prior), limits=limits, axlebox=axlebox,
        speed_kmh=speed_kmh, km_per_day=km_per_day, horizon_km=horizon_km, mode=mode,
        risk=risk, shapes=shapes,
    )  # fmt: skip


def _pair(text: str | None, name: str) -> tuple[float, float] | None:
    """``"A,B"`` → (A, B) finite numbers, or a one-line error naming the option."""
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        fail(f"{name}: expected two numbers A,B, got {text!r}")
    if not (math.isfinite(a) and math.isfinite(b)):
        fail(f"{name}: the numbers must be finite")
    return a, b


def _print_forecast(doc: dict) -> None:
    c = doc["calibration"]
    print(
        f"forecast ({doc['mode']}) from {doc['start_mileage_km']:,.0f} km since re-profiling; "
        f"growth multiplier {c['multiplier']:.3g} [{c['low']:.3g}, {c['high']:.3g}] "
        f"({c['source']}, {c['n_profiles']} profiles); dominant order {doc['dominant_order']}"
    )
    print("  threshold            limit        at km       band km                 date")
    for t in doc["thresholds"]:
        lo, hi = t["band_km"]

        def km(v):
            return "beyond" if v is None else f"{v + doc['start_mileage_km']:,.0f}"

        lim = "n/a" if t["limit"] is None else f"{t['limit']:g} {t['unit'].split()[0]}"
        print(
            f"  {t['name']:19s}  {lim:>9s}  {km(t['distance_km']):>11s}  "
            f"{km(lo):>10s}–{km(hi):<10s}  {t['date'] or '-'}"
        )
    risk = doc.get("recommended_reprofiling_risk")
    if risk is not None:
        print(f"  (bands: {100 * risk:g}–{100 * (1 - risk):g} % quantiles; risk level "
              f"{100 * risk:g} %)")  # fmt: skip
    sh = doc.get("shapes")
    if sh:
        ranked = sorted(sh["weights"].items(), key=lambda kv: -kv[1])
        w = ", ".join(f"{k} {v:.2f}" for k, v in ranked if v >= 0.005)
        band = sh["band"]
        if band.get("conformal"):
            how = f" ({sum(band['conformal']['n_scores'])} held-out errors)"
        else:
            how = " (too few held-out errors to calibrate)"
        print(f"growth shapes ({sh['source']}): {w}; band: {band['source']}{how}")
    rec = doc["recommended_reprofiling_km"]
    reach = doc.get("no_alarm_within_km")
    if rec is None and reach is not None and reach < doc["horizon_km"]:
        print(f"recommended re-profiling: none within {reach:,.0f} km, as far as the band is "
              f"verified (horizon {doc['horizon_km']:,.0f} km)")  # fmt: skip
    elif rec is None:
        print(f"recommended re-profiling: beyond the horizon ({doc['horizon_km']:,.0f} km)")
    else:
        lo, hi = doc["recommended_reprofiling_band_km"]
        central = doc.get("recommended_reprofiling_central_km")
        band = f"{lo:,.0f}–{'beyond' if hi is None else f'{hi:,.0f}'}"
        print(
            f"recommended re-profiling: {rec:,.0f} km since re-profiling "
            f"({doc['limiting_threshold']}; central "
            f"{'beyond the horizon' if central is None else f'{central:,.0f} km'}; band {band} km)"
            + (
                f" on {doc['recommended_reprofiling_date']}"
                if doc["recommended_reprofiling_date"]
                else ""
            )
        )
    if doc.get("recommended_reprofiling_text"):
        print(f"  {doc['recommended_reprofiling_text']}")


@cli.command("forecast")
def forecast_cmd(
    history_path: Annotated[
        Path | None,
        typer.Option("--history", help="CSV path,mileage_km,measured_at (oldest first, ≥ 3)."),
    ] = None,
    profile_path: Annotated[
        Path | None, typer.Option("--profile", help="One profile: default calibration.")
    ] = None,
    speed_kmh: Annotated[
        float | None, typer.Option("--speed-kmh", help="Operating speed [km/h].")
    ] = None,
    speed_distribution: Annotated[
        Path | None,
        typer.Option("--speed-distribution", help="CSV speed_kmh,weight (or bands)."),
    ] = None,
    radius_m: Annotated[
        float | None, typer.Option("--radius-m", help="Wheel radius [m] (default: measured).")
    ] = None,
    km_per_day: Annotated[
        float | None, typer.Option("--km-per-day", help="Daily distance [km] (for dates).")
    ] = None,
    mode: Annotated[str, typer.Option("--mode", help="screening or full.")] = "screening",
    horizon_km: HorizonKmOption = 200_000.0,
    measured_at: Annotated[
        str | None, typer.Option("--measured-at", help="Date of --profile (ISO).")
    ] = None,
    mileage_km: Annotated[
        float, typer.Option("--mileage-km", help="Mileage of --profile since re-profiling.")
    ] = 0.0,
    growth_csv: GrowthCsvOption = None,
    wheel: Annotated[
        str, typer.Option("--wheel", help="Position in the car for --mode full: 1L … 4R.")
    ] = "1L",
    iterations: Annotated[
        int, typer.Option("--iterations", help="Wear-loop iterations for --mode full (550 km).")
    ] = 50,
    fleet_prior: Annotated[
        str | None,
        typer.Option("--fleet-prior", help="Fleet prior of the multiplier MEAN,SD (pooled)."),
    ] = None,
    axlebox_line: Annotated[
        str | None,
        typer.Option(
            "--axlebox", help="Peak RMS vs band maximum level: SLOPE_G_PER_DB,INTERCEPT_G."
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Write the figure as one HTML file (plotly.js inside: opens offline).",
        ),
    ] = None,
    risk: Annotated[
        float | None,
        typer.Option(
            "--risk",
            help="Risk level of the recommendation (0-0.5; default the setting "
            "WHEELPOLY_FORECAST_RISK, 0.10): bands are its quantiles, the recommendation "
            "their early end.",
        ),
    ] = None,
    physics_only: Annotated[
        bool,
        typer.Option(
            "--physics-only",
            help="Only the calibrated physics rate (linear in dB) with the model band: no "
            "fitted growth shapes, no conformal band.",
        ),
    ] = False,
    shapes: Annotated[
        str | None,
        typer.Option("--shapes", help=SHAPES_HELP),
    ] = None,
    order_error: Annotated[
        bool,
        typer.Option(
            "--order-error",
            help="Calibrate with a per-order model error (each band order may differ from the "
            "common multiplier; one the model gets wrong follows its own slope). Off by "
            "default: measured worse on the forecast targets (growth.md §5.1).",
        ),
    ] = False,
    car: CarOption = None,
    duty_cycle: DutyCycleOption = None,
    trainset: TrainsetOption = None,
    sets: SetsOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the forecast as JSON.")] = False,
) -> None:
    """Forecast one wheel: predicted order levels vs distance, the distance and date of each
    threshold (order level watch/alarm, EN 15313 out-of-round) with its band, and the
    recommended re-profiling mileage. ``--car``/``--duty-cycle``/``--set``: the screening
    growth of that car type over its duty cycle, or of the changed model (as ``wheelpoly
    screen``)."""
    from app.cli.screen import read_speed_distribution
    from wheelpoly_core import prognosis as fc
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.prognosis import calibration as cb
    from wheelpoly_core.prognosis.history import WheelHistory

    if (history_path is None) == (profile_path is None):
        fail("give exactly one of --history or --profile")
    if (speed_kmh is None) == (speed_distribution is None):
        fail("give exactly one of --speed-kmh or --speed-distribution")
    if speed_kmh is not None and not (math.isfinite(speed_kmh) and 1 <= speed_kmh <= 500):
        fail(f"--speed-kmh: must be within 1-500 km/h, got {speed_kmh:g}")
    if mode not in fc.MODES:
        fail(f"--mode: expected screening or full, got {mode!r}")
    if radius_m is not None and not (math.isfinite(radius_m) and 0.2 <= radius_m <= 0.8):
        fail(f"--radius-m: must be within 0.2-0.8 m, got {radius_m:g}")
    dist = None
    if speed_distribution is not None:
        dist = read_speed_distribution(read_text_input(speed_distribution), str(speed_distribution))
    v_max = speed_kmh if speed_kmh is not None else max(hi for _, hi, _ in dist)
    limits = limits_from_settings()
    if risk is None:
        risk = settings_risk()
    elif not (math.isfinite(risk) and 0 < risk < 0.5):
        fail(f"--risk: must be within (0, 0.5), got {risk:g}")
    prior = axlebox = None
    if (pr := _pair(fleet_prior, "--fleet-prior")) is not None:
        if pr[1] <= 0:
            fail("--fleet-prior: the SD must be > 0")
        prior = cb.FleetPrior(pr[0], 0.0, pr[1], 0, cb.DEFAULT_NOISE_UM, cb.DEFAULT_NOISE_DB)
    if (ab := _pair(axlebox_line, "--axlebox")) is not None:
        axlebox = fc.AxleboxModel(ab[0], ab[1], n=0, r_squared=None, source="given")
    if history_path is not None:
        history = read_history(history_path, radius_m)
    else:
        when = None
        if measured_at:
            try:
                when = datetime.fromisoformat(measured_at)
            except ValueError:
                fail(f"--measured-at: not an ISO date: {measured_at!r}")
        analysis = _analyse(
            read_input(profile_path), profile_path.name, radius_m, str(profile_path)
        )
        if not (math.isfinite(mileage_km) and mileage_km >= 0):
            fail(f"--mileage-km: must be a finite number >= 0, got {mileage_km:g}")
        try:
            history = WheelHistory(
                profile_path.stem, (float(mileage_km),), (analysis,),
                float(radius_m or analysis.mean_radius_m), (when,),
            )  # fmt: skip
        except InvalidInput as exc:
            fail(exc.message)
    model = {"car": car, "duty_cycle": duty_cycle, "trainset": trainset, "sets": sets}
    growth = _growth(mode, speed_kmh, dist, growth_csv, history=history, wheel=wheel,
                     iterations=iterations, model=model)  # fmt: skip
    try:
        result = run_forecast(
            history, growth, limits=limits, speed_kmh=v_max, km_per_day=km_per_day,
            horizon_km=horizon_km, mode=mode, prior=prior, axlebox=axlebox, risk=risk,
            shapes=shapes_option(physics_only, shapes), order_error=order_error,
        )  # fmt: skip
    except InvalidInput as exc:
        fail(exc.message)
    except Exception as exc:  # the growth model itself failed: one line, not a traceback
        fail(f"--mode {mode}: the growth model failed: {type(exc).__name__}: {exc}")
    doc = result.to_dict()
    doc["measured"] = measured_points(history, limits.band)
    if out is not None:
        from app.plots._common import write_offline_html
        from app.plots.forecast import forecast_trajectory

        try:
            write_offline_html(forecast_trajectory(doc, doc["measured"]), out)
        except OSError as exc:
            fail(f"--out: cannot write {out}: {exc.strerror or exc}")
    if as_json:
        print(json.dumps(doc, allow_nan=False))
        return
    _print_forecast(doc)
