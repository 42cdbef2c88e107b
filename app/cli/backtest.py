"""CLI commands ``wheelpoly backtest`` (the demo fleet, or any folder of history CSVs) and
``wheelpoly synthetic-histories`` (a folder of synthetic histories whose truth is known).

``--histories DIR`` reads every ``DIR/*.csv`` as a history CSV (the ``forecast --history``
format), hides the later profiles of each wheel, forecasts the rest as one fleet and scores the
distance to the order-level alarm of the product and of the baselines
(:mod:`wheelpoly_core.prognosis.skill`; docs/decisions/prognosis_backtest.md).
"""

from __future__ import annotations

import json
import math
import sys
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Annotated, Any

import typer

from app.cli._root import cli, fail, read_text_input
from app.cli.forecast import (
    SHAPES_HELP,
    GrowthCsvOption,
    HorizonKmOption,
    _growth,
    limits_from_settings,
    read_history,
    settings_risk,
    shapes_option,
)

#: Date of the re-profiling of the synthetic wheels (their profiles' dates follow the mileage).
SYNTHETIC_REPROFILED_AT = datetime(2026, 1, 5, 6, 0, tzinfo=UTC)
SYNTHETIC_KM_PER_DAY = 1_500.0
TRUTH_FILE = "truth.json"


def write_synthetic_histories(directory: Path, wheels, *, noise: bool = True) -> dict[str, Any]:
    """Write synthetic wheels (:func:`wheelpoly_core.prognosis.synthetic.synthetic_wheels`) as
    history CSVs ``DIR/KEY.csv`` naming their profile CSVs ``profiles/KEY/J.csv``, and the
    laws' alarm crossings as ``DIR/truth.json`` (the ``--truth`` file); returns that JSON."""
    from wheelpoly_core import formats
    from wheelpoly_core.profiles import make_profile
    from wheelpoly_core.prognosis import synthetic as sy

    directory.mkdir(parents=True, exist_ok=True)
    truth: dict[str, Any] = {
        "threshold_db": sy.ALARM_DB,
        "generator": "wheelpoly_core.prognosis.synthetic",
        "wheels": {},
    }
    for w in wheels:
        sub = directory / "profiles" / w.key
        sub.mkdir(parents=True, exist_ok=True)
        rows = ["path,mileage_km,measured_at"]
        for j, mileage in enumerate(w.mileage_km):
            when = SYNTHETIC_REPROFILED_AT + timedelta(days=mileage / SYNTHETIC_KM_PER_DAY)
            x, r = sy.profile_samples(w, j, noise=noise)
            meta = {"nominal_radius_m": round(w.radius_m, 6), "measured_at": when.isoformat(),
                    "device": "wheelpoly synthetic", "vehicle": w.key}  # fmt: skip
            (sub / f"{j + 1}.csv").write_bytes(
                formats.write_profile_csv(make_profile(x, r, metadata=meta))
            )
            rows.append(f"profiles/{w.key}/{j + 1}.csv,{mileage:.1f},{when.isoformat()}")
        (directory / f"{w.key}.csv").write_text("\n".join(rows) + "\n")
        cross = w.crossing_mileage_km(sy.ALARM_DB)
        truth["wheels"][w.key] = {
            "family": w.family,
            "alarm_mileage_km": cross,
            "dominant_order": None if cross is None else w.dominant_order(cross),
            "law": w.to_dict(),
        }
    (directory / TRUTH_FILE).write_text(json.dumps(truth, indent=1, allow_nan=False) + "\n")
    return truth


def read_truth(path: Path, threshold_db: float) -> dict:
    """``key → LawCrossing`` from a truth JSON (``write_synthetic_histories``); errors name
    the file and the field."""
    from wheelpoly_core.prognosis.skill import LawCrossing

    name = str(path)
    try:
        doc = json.loads(read_text_input(path))
    except json.JSONDecodeError as exc:
        fail(f"{name}: not JSON: {exc.msg} (line {exc.lineno})")
    if not isinstance(doc, dict) or not isinstance(doc.get("wheels"), dict):
        fail(f"{name}: expected an object with 'threshold_db' and 'wheels'")
    t = doc.get("threshold_db")
    if not isinstance(t, int | float) or not math.isclose(float(t), threshold_db, abs_tol=1e-9):
        fail(f"{name}: threshold_db {t!r} is not the order-level alarm {threshold_db:g} dB "
             "(WHEELPOLY_ORDER_LEVEL_ALARM_DB)")  # fmt: skip
    out = {}
    for key, w in doc["wheels"].items():
        m = w.get("alarm_mileage_km") if isinstance(w, dict) else "?"
        dom = w.get("dominant_order") if isinstance(w, dict) else None
        ok_m = m is None or (isinstance(m, int | float) and math.isfinite(m) and m >= 0)
        if not ok_m or not (dom is None or (isinstance(dom, int) and dom >= 1)):
            fail(f"{name}: wheels.{key}: alarm_mileage_km must be null or a mileage >= 0 and "
                 "dominant_order null or an order >= 1")  # fmt: skip
        out[str(key)] = LawCrossing(None if m is None else float(m), dom)
    return out


def _fmt_km(v):
    return "n/a" if v is None else f"{v:,.0f}"


def _fmt_share(v):
    return "n/a" if v is None else f"{100 * v:.0f} %"


def _print_wheels(rows: list[dict]) -> None:
    """One line per wheel (``--wheels``): the truth and each forecaster's signed error."""
    names = list(rows[0]["answers"])
    print("  wheel" + " " * 22 + "shown  start km     truth km  " + "  ".join(
        f"{n[:14]:>14s}" for n in names) + "   (error km, late > 0; '-' none)")  # fmt: skip
    for w in rows:
        t = w["truth"]
        truth = (_fmt_km(t["distance_km"]) if t["distance_km"] is not None
                 else f">{_fmt_km(t['known_to_km'])}" if t["known_to_km"] is not None
                 and t["known_to_km"] < float("inf") else "never")  # fmt: skip
        cells = []
        for n in names:
            a = w["answers"][n]
            e = a["error_km"]
            cells.append(f"{a['outcome'] if e is None else f'{e:+,.0f}':>14s}")
        print(f"  {w['key'][:26]:26s} {w['n_shown']:>2d}/{w['n_profiles']:<2d} "
              f"{w['start_mileage_km']:>9,.0f} {truth:>12s}  " + "  ".join(cells))  # fmt: skip


def _print_skill(doc: dict, where: str) -> None:
    split = doc["split"]
    what = (f"last {split['hide_last']} profile(s) hidden" if "hide_last" in split
            else f"first {split['keep_first']} profile(s) shown" if "keep_first" in split
            else f"profiles after {split['hide_after_km']:,.0f} km hidden")  # fmt: skip
    print(f"backtest of {doc['n_wheels']} wheels in {where} ({what}; truth: "
          f"{doc['truth_source']}); distance to the {doc['threshold_db']:g} dB order-level "
          f"alarm, horizon {doc['horizon_km']:,.0f} km")  # fmt: skip
    if doc.get("shapes"):
        print(f"the product's growth shapes: {', '.join(doc['shapes'])}")
    print(
        "  forecaster              |err| median    90 %   err median  |err| %  late>20%"
        "  band cov.  'beyond' right  dominant  closer than 2 pts"
    )
    for name, s in doc["forecasters"].items():
        closer = s["n_closer_than_last_two_points"]
        pct = s["median_abs_error_pct"]
        cells = [
            _fmt_km(s["median_abs_error_km"]).rjust(12),
            _fmt_km(s["p90_abs_error_km"]).rjust(9),
            _fmt_km(s["median_error_km"]).rjust(11),
            ("n/a" if pct is None else f"{pct:.0f} %").rjust(8),
            _fmt_share(s["late_share"]).rjust(9),
            _fmt_share(s["coverage"]).rjust(10),
            _fmt_share(s["beyond_correct_share"]).rjust(15),
            _fmt_share(s["dominant_hit_share"]).rjust(9),
            " "
            + ("-" if closer is None else f"{closer} of {s['n_compared_with_last_two_points']}"),
        ]
        print(f"  {name:22s} " + " ".join(cells))
    print("  (km; errors late > 0; misses counted at the horizon; per wheel: --wheels)")
    if doc.get("wheels"):
        _print_wheels(doc["wheels"])
    if doc["skipped"]:
        print(f"skipped {len(doc['skipped'])} wheel(s): "
              + "; ".join(f"{s['key']}: {s['reason']}" for s in doc["skipped"][:5])
              + (" …" if len(doc["skipped"]) > 5 else ""))  # fmt: skip


def _histories_backtest(directory: Path, *, growth, radius_m, hide_last, keep_first,
                        hide_after_km, truth_path, horizon_km, wheels, as_json,
                        risk=None, shapes=True, compare=False):  # fmt: skip
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.prognosis import skill
    from wheelpoly_core.prognosis.calibration import DEFAULT_BAND
    from wheelpoly_core.prognosis.model_choice import shape_set
    from wheelpoly_core.prognosis.shape_choice import choose_shape_set, coverage_floor

    if not directory.is_dir():
        fail(f"--histories: not a directory: {directory}")
    files = sorted(directory.glob("*.csv"))
    if not files:
        fail(f"--histories: no *.csv history file in {directory}")
    if risk is None:
        risk = settings_risk()
    elif not (math.isfinite(risk) and 0 < risk < 0.5):
        fail(f"--risk: must be within (0, 0.5), got {risk:g}")
    limits = limits_from_settings()
    truth = read_truth(truth_path, limits.order_level_alarm_db) if truth_path else None
    if sum(v is not None for v in (hide_last, keep_first, hide_after_km)) > 1:
        fail("give at most one of --hide-last, --keep-first, --hide-after-km")
    if hide_last is None and keep_first is None and hide_after_km is None:
        hide_last = 1
    if hide_last is not None and hide_last < 0:
        fail(f"--hide-last: must be >= 0, got {hide_last}")
    if keep_first is not None and keep_first < 2:
        fail(f"--keep-first: must be >= 2 (a line needs two profiles), got {keep_first}")
    if hide_after_km is not None and not (math.isfinite(hide_after_km) and hide_after_km >= 0):
        fail(f"--hide-after-km: must be a mileage >= 0 km, got {hide_after_km:g}")
    histories = []
    with typer.progressbar(files, label="histories", file=sys.stderr) as bar:
        for f in bar:
            histories.append(read_history(f, radius_m))
    try:
        result = skill.backtest_histories(
            histories, growth, hide_last=hide_last, keep_first=keep_first,
            hide_after_km=hide_after_km, truth=truth, limits=limits, horizon_km=horizon_km,
            risk=risk, shapes=shapes,
        )  # fmt: skip
    except InvalidInput as exc:
        fail(exc.message)
    doc = result.to_dict(wheels=wheels)
    doc["shapes"] = list(shape_set(shapes))  # the product's candidate shapes
    if compare:  # every shape together, then each alone, on the same split
        doc["shape_comparison"] = skill.compare_shapes(
            histories, growth, hide_last=hide_last, keep_first=keep_first,
            hide_after_km=hide_after_km, truth=truth, limits=limits, horizon_km=horizon_km,
            risk=risk,
        )  # fmt: skip
        # the service's rule (POST /fleet/shape-choice), on the same rows
        floor = coverage_floor(risk if risk is not None else DEFAULT_BAND[0])
        doc["shape_choice"] = choose_shape_set(
            doc["shape_comparison"], min_coverage=floor
        ).to_dict()
    if as_json:
        print(json.dumps(doc, allow_nan=False))
        return
    _print_skill(doc, str(directory))
    if compare:
        _print_comparison(doc["shape_comparison"], doc["shape_choice"])


def _print_comparison(rows: list[dict], choice: dict) -> None:
    def km(v):
        return "—" if v is None else f"{v:,.0f} km"

    def pct(v):
        return "—" if v is None else f"{100 * v:.0f} %"

    print("\ngrowth shapes compared (central crossing: median / 90th pct |error|, late > 20 %, "
          "band coverage; recommendation: late > 20 %):")  # fmt: skip
    for r in rows:
        name = "all" if len(r["shapes"]) > 1 else r["shapes"][0]
        mark = "  <- lowest median |error|" if r["best"] else ""
        print(f"  {name:<10} {km(r['median_abs_error_km']):>11} / {km(r['p90_abs_error_km']):>11}"
              f"  late {pct(r['late_share']):>5}  coverage {pct(r['coverage']):>5}  "
              f"recommendation late {pct(r['recommended_late_share']):>5}{mark}")  # fmt: skip
    best = next((r for r in rows if r["best"]), None)
    if best is None:
        print(
            "no set could be scored: no wheel's hidden profiles reach the alarm (hide more "
            "profiles, or give --truth)"
        )
    else:
        print(
            f"to forecast with it: --shapes {','.join(best['shapes'])} "
            f"(service: WHEELPOLY_FORECAST_SHAPES={','.join(best['shapes'])})"
        )
    print(f"the service's rule (POST /fleet/shape-choice) would choose: {choice['reason']}"
          if choice["chosen"] else f"the service's rule would keep the default: "
          f"{choice['reason']}")  # fmt: skip


@cli.command("backtest")
def backtest_cmd(
    seed: Annotated[int | None, typer.Option("--seed", help="Demo fleet seed.")] = None,
    speed_kmh: Annotated[
        float | None, typer.Option("--speed-kmh", help="Operating speed [km/h] (demo: 300).")
    ] = None,
    growth_csv: GrowthCsvOption = None,
    horizon_km: HorizonKmOption = 200_000.0,
    wheels: Annotated[
        bool,
        typer.Option(
            "--wheels",
            help="Include the per-wheel rows in the JSON (with --histories also in the text).",
        ),
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the figures as JSON.")] = False,
    histories: Annotated[
        Path | None,
        typer.Option(
            "--histories",
            help="Folder of history CSVs (the forecast --history "
            "format) to backtest instead of the demo fleet.",
        ),
    ] = None,
    hide_last: Annotated[
        int | None,
        typer.Option(
            "--hide-last", help="--histories: hide each wheel's last N profiles (default 1)."
        ),
    ] = None,
    keep_first: Annotated[
        int | None,
        typer.Option("--keep-first", help="--histories: show each wheel's first K profiles only."),
    ] = None,
    hide_after_km: Annotated[
        float | None,
        typer.Option(
            "--hide-after-km",
            help="--histories: hide the profiles after this mileage since re-profiling [km].",
        ),
    ] = None,
    truth: Annotated[
        Path | None,
        typer.Option(
            "--truth",
            help="--histories: known alarm crossings (truth.json of "
            "synthetic-histories) instead of the hidden profiles.",
        ),
    ] = None,
    radius_m: Annotated[
        float | None,
        typer.Option("--radius-m", help="--histories: wheel radius [m] (default: measured)."),
    ] = None,
    physics_only: Annotated[
        bool,
        typer.Option(
            "--physics-only",
            help="--histories: the forecast from the calibrated physics rate alone (no growth "
            "shapes), as forecast --physics-only.",
        ),
    ] = False,
    risk: Annotated[
        float | None,
        typer.Option(
            "--risk",
            help="--histories: risk level r of the bands and the recommendation (default: "
            "WHEELPOLY_FORECAST_RISK, 0.10).",
        ),
    ] = None,
    shapes: Annotated[
        str | None,
        typer.Option("--shapes", help="--histories: " + SHAPES_HELP),
    ] = None,
    compare_shapes: Annotated[
        bool,
        typer.Option(
            "--compare-shapes",
            help="--histories: also backtest every shape together and each alone on the same "
            "split, and name the set with the lowest median |error| (JSON: shape_comparison).",
        ),
    ] = False,
) -> None:
    """Backtest the forecast: by default on the synthetic demo fleet (generated in memory, no
    database: hide every wheel's last profile, forecast it from the earlier ones, report the
    errors); with --histories on a folder of history CSVs: the distance to the order-level
    alarm, of the product and of naive baselines, against the hidden profiles."""
    if not (math.isfinite(horizon_km) and 0 < horizon_km <= 2_000_000):  # before the fleet
        fail(f"--horizon-km: must be in (0, 2 000 000] km, got {horizon_km:g}")
    if speed_kmh is not None and not (math.isfinite(speed_kmh) and 1 <= speed_kmh <= 500):
        fail(f"--speed-kmh: must be within 1-500 km/h, got {speed_kmh:g}")
    if radius_m is not None and not (math.isfinite(radius_m) and 0.2 <= radius_m <= 0.8):
        fail(f"--radius-m: must be within 0.2-0.8 m, got {radius_m:g}")
    if histories is not None:
        if seed is not None:
            fail("--seed: only for the demo fleet (not with --histories)")
        if speed_kmh is None and growth_csv is None:
            fail("--histories: give --speed-kmh (the screening model's speed) or --growth-csv")
        growth = _growth("screening", speed_kmh, None, growth_csv)
        _histories_backtest(histories, growth=growth, radius_m=radius_m, hide_last=hide_last,
                            keep_first=keep_first, hide_after_km=hide_after_km,
                            truth_path=truth, horizon_km=horizon_km, wheels=wheels,
                            as_json=as_json, risk=risk,
                            shapes=shapes_option(physics_only, shapes),
                            compare=compare_shapes)  # fmt: skip
        return
    for opt, v in (("--hide-last", hide_last), ("--keep-first", keep_first),
                   ("--hide-after-km", hide_after_km), ("--truth", truth),
                   ("--radius-m", radius_m), ("--risk", risk),
                   ("--physics-only", physics_only or None), ("--shapes", shapes),
                   ("--compare-shapes", compare_shapes or None)):  # fmt: skip
        if v is not None:
            fail(f"{opt}: only with --histories")
    _demo_backtest(seed, speed_kmh, growth_csv, horizon_km, wheels, as_json)


def _demo_backtest(seed, speed_kmh, growth_csv, horizon_km, wheels, as_json) -> None:
    from app import demo
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.prognosis import backtest as bt

    model = demo.fleet_model(demo.DEFAULT_SEED if seed is None else seed)
    v = demo.SPEED_KMH if speed_kmh is None else speed_kmh
    growth = _growth("screening", v, None, growth_csv)
    with typer.progressbar(length=len(model.wheels), label="demo fleet", file=sys.stderr) as bar:
        histories, truth = demo.fleet_histories(model, progress=lambda _: bar.update(1))
    try:
        result = bt.backtest(
            histories, growth, limits=limits_from_settings(), speed_kmh=v,
            km_per_day=model.km_per_day, horizon_km=horizon_km, truth=truth,
        )  # fmt: skip
    except InvalidInput as exc:
        fail(exc.message)
    except Exception as exc:  # the growth model itself failed: one line, not a traceback
        fail(f"the screening model failed ({type(exc).__name__}: {exc}); give --growth-csv")
    doc = result.to_dict(wheels=wheels)
    doc["seed"] = model.seed
    if as_json:
        print(json.dumps(doc, allow_nan=False))
        return

    def f(x, unit=""):
        return "n/a" if x is None else f"{x:,.2f}{unit}" if unit == " dB" else f"{x:,.0f}{unit}"

    print(f"backtest of the demo fleet (seed {model.seed}): {result.n_wheels} wheels, last "
          "profile hidden")  # fmt: skip
    med, p90 = f(result.median_abs_error_db, " dB"), f(result.p90_abs_error_db, " dB")
    print(f"  level error (band maximum)   median {med}, 90 % {p90}, "
          f"bias {f(result.mean_error_db, ' dB')}")  # fmt: skip
    print(f"  band coverage                {100 * result.coverage_of_band:.0f} % of hidden values "
          f"inside the {100 * result.band[0]:.0f}–{100 * result.band[1]:.0f} % band")  # fmt: skip
    print(f"  distance to watch            median error {f(result.median_abs_error_km_to_watch)} "
          f"km ({result.n_km_to_watch} wheels)")  # fmt: skip
    print(f"  distance to alarm            median error {f(result.median_abs_error_km_to_alarm)} "
          f"km ({result.n_km_to_alarm} wheels)")  # fmt: skip
    print(f"  missed / false crossings     {result.n_missed} / {result.n_false} "
          f"(true crossings from the generating law)")  # fmt: skip


@cli.command("synthetic-histories")
def synthetic_histories_cmd(
    out: Annotated[Path, typer.Option("--out", help="New or empty folder to write into.")],
    per_family: Annotated[
        int, typer.Option("--per-family", help="Wheels per growth family (six families).")
    ] = 20,
    seed: Annotated[int, typer.Option("--seed", help="Generator seed.")] = 20261220,
    families: Annotated[
        str | None,
        typer.Option("--families", help="Comma-separated subset of the families (default all)."),
    ] = None,
    past_alarm: Annotated[
        bool,
        typer.Option(
            "--past-alarm",
            help="Go on measuring until one profile past the alarm "
            "(so --hide-last/--keep-first can read the truth from hidden profiles).",
        ),
    ] = False,
) -> None:
    """Write synthetic wheel histories of six growth families (accelerating, saturating,
    switching order, rate change, the RM law, linear in µm; not the demo's law) as history
    CSVs, with the laws' alarm crossings in truth.json, for ``wheelpoly backtest
    --histories``."""
    from wheelpoly_core.errors import InvalidInput
    from wheelpoly_core.prognosis import synthetic as sy

    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        fail(f"--out: {out} exists and is not an empty folder")
    if not 1 <= per_family <= 1000:
        fail(f"--per-family: must be within 1-1000, got {per_family}")
    fams = sy.FAMILIES if families is None else tuple(f.strip() for f in families.split(","))
    try:
        wheels = sy.synthetic_wheels(per_family, seed, fams, past_alarm=past_alarm)
    except InvalidInput as exc:
        fail(f"--families: {exc.message}")
    try:
        write_synthetic_histories(out, wheels)
    except OSError as exc:
        fail(f"--out: cannot write {out}: {exc.strerror or exc}")
    print(f"wrote {len(wheels)} histories to {out} (truth: {out / TRUTH_FILE})")
