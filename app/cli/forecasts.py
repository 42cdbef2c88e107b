"""``wheelpoly forecasts create|show|cancel`` (against a running service) and ``wheelpoly worker``
(a Dask worker for the service's forecast jobs).

The service URL and API key come from ``--url`` / ``--key`` or ``WHEELPOLY_URL`` /
``WHEELPOLY_API_KEY``; errors are one line on stderr (the problem's detail naming the field)
with a non-zero exit.
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Annotated, Any

import typer

from app.cli._root import cli, fail

__all__ = ["forecasts_app"]

forecasts_app = typer.Typer(
    help="Forecast jobs on a running service (planner key).", rich_markup_mode=None
)
cli.add_typer(forecasts_app, name="forecasts")

UrlOpt = Annotated[str | None, typer.Option("--url", help="Service URL (default WHEELPOLY_URL).")]
KeyOpt = Annotated[str | None, typer.Option("--key", help="API key (default WHEELPOLY_API_KEY).")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the job as JSON.")]
FINAL = ("succeeded", "partial", "failed", "cancelled")


def _client(url: str | None, key: str | None):
    import httpx

    url = url or os.environ.get("WHEELPOLY_URL") or "http://127.0.0.1:8000"
    key = key or os.environ.get("WHEELPOLY_API_KEY")
    if not key:
        fail("--key: an API key is needed (or set WHEELPOLY_API_KEY)")
    try:
        return httpx.Client(base_url=url.rstrip("/"), headers={"X-API-Key": key}, timeout=30.0)
    except (httpx.InvalidURL, ValueError) as exc:  # "http://[::1", a non-ASCII key
        if isinstance(exc, UnicodeError):
            fail("--key: not ASCII text (API keys are printable ASCII)")
        fail(f"--url: {exc}")


def _call(client, method: str, path: str, **kw) -> dict[str, Any]:
    import httpx

    try:
        r = client.request(method, path, **kw)
    except httpx.HTTPError as exc:
        fail(f"--url: cannot reach {client.base_url}: {exc}")
    if r.status_code >= 400:
        try:
            body = r.json()
            detail = body.get("detail") or body.get("title") or r.text
        except ValueError:
            detail = r.text[:200]
        fail(f"HTTP {r.status_code}: {detail}")
    try:
        return r.json()
    except ValueError:
        fail(f"--url: {client.base_url} did not answer with JSON (is it a wheelpoly service?)")


def _bar(job: dict[str, Any], width: int = 30) -> str:
    p = float(job.get("progress") or 0.0)
    filled = round(p * width)
    step = job.get("step") or {}
    where = step.get("wheel") or step.get("phase") or ""
    if step.get("phase") == "full" and step.get("iteration") is not None:
        where = f"car {step.get('car')} iteration {step['iteration']}/{step.get('n_iterations')}"
    eta = step.get("eta_s") if job.get("status") == "running" else None
    left = "" if eta is None else f" ~{_duration(eta)} left"
    return (
        f"\rjob {job['id']} [{'#' * filled}{'.' * (width - filled)}] {100 * p:5.1f} % "
        f"{job.get('n_done', 0)}/{job.get('n_wheels', 0)} wheels {job['status']:<9} "
        f"{where:<20}{left}"
    )


def _duration(seconds: float) -> str:
    """``45 s``, ``12 min``, ``2 h 05 min``."""
    s = max(0, round(float(seconds)))
    if s < 90:
        return f"{s} s"
    if s < 5400:
        return f"{round(s / 60)} min"
    return f"{s // 3600} h {round(s % 3600 / 60):02d} min"


def _print_job(job: dict[str, Any]) -> None:
    pct = 100 * (job.get("progress") or 0)
    print(f"job {job['id']}: {job['status']} ({pct:.0f} %, "
          f"{job.get('n_done')}/{job.get('n_wheels')} wheels, "
          f"{job.get('elapsed_s')} s)")  # fmt: skip
    if job.get("error"):
        print(f"  error: {job['error']}")
    for e in job.get("errors") or []:
        print(f"  {e['wheel']}: {e['error']}")
    rows = job.get("results") or []
    if rows:
        print(f"  {'wheel':<20} {'re-profile at km':>16} {'date':>11} {'limit':<18} calibration")
    for r in sorted(rows, key=lambda r: r.get("recommended_reprofiling_date") or "9999"):
        km = r.get("recommended_reprofiling_km")
        cal = (r.get("calibration") or {}).get("source") or ""
        print(f"  {r['wheel']:<20} {'-' if km is None else f'{km:,.0f}':>16} "
              f"{r.get('recommended_reprofiling_date') or '-':>11} "
              f"{r.get('limiting_threshold') or '-':<18} {cal}")  # fmt: skip


def _watch(client, job_id: int, interval_s: float, timeout_s: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        job = _call(client, "GET", f"/api/v1/forecasts/{job_id}", params={"results": False})
        print(_bar(job), end="", file=sys.stderr, flush=True)
        if job["status"] in FINAL:
            print(file=sys.stderr)
            return _call(client, "GET", f"/api/v1/forecasts/{job_id}")
        if time.monotonic() > deadline:
            print(file=sys.stderr)
            fail(f"--timeout: job {job_id} still {job['status']} after {timeout_s:g} s")
        time.sleep(interval_s)


@forecasts_app.command("create")
def create_cmd(
    trainset: Annotated[str | None, typer.Option("--trainset", help="Trainset.")] = None,
    wheel: Annotated[
        list[str] | None, typer.Option("--wheel", help="Wheel key T/car/axle/side (repeat).")
    ] = None,
    fleet: Annotated[
        bool, typer.Option("--fleet", help="Every wheel of the fleet (screening).")
    ] = False,
    mode: Annotated[str, typer.Option("--mode", help="screening or full.")] = "screening",
    speed_kmh: Annotated[float, typer.Option("--speed-kmh", help="Speed [km/h].")] = 300.0,
    km_per_day: Annotated[
        float | None, typer.Option("--km-per-day", help="Kilometres per day (dates).")
    ] = None,
    horizon_km: Annotated[
        float | None, typer.Option("--horizon-km", help="Forecast horizon [km].")
    ] = None,
    idempotency_key: Annotated[
        str | None, typer.Option("--idempotency-key", help="Retries return the same job.")
    ] = None,
    adopt: Annotated[
        bool,
        typer.Option(
            "--adopt",
            help="Make the results each wheel's latest forecast (the plan); without it the "
            "job is a what-if.",
        ),
    ] = False,
    wait: Annotated[bool, typer.Option("--wait", help="Show progress until it ends.")] = False,
    timeout: Annotated[float, typer.Option("--timeout", help="Longest wait [s].")] = 600.0,
    url: UrlOpt = None,
    key: KeyOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Request a forecast job (``POST /api/v1/forecasts``); prints its id."""
    if (trainset is not None) + bool(wheel) + fleet != 1:
        fail("give exactly one of --trainset, --wheel or --fleet")
    body: dict[str, Any] = {"mode": mode, "speed_kmh": speed_kmh}
    if fleet:
        body["fleet"] = True
    else:
        body |= {"trainset": trainset} if trainset else {"wheels": list(wheel)}
    if km_per_day is not None:
        body["km_per_day"] = km_per_day
    if horizon_km is not None:
        body["horizon_km"] = horizon_km
    if adopt:
        body["adopt"] = True
    headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
    with _client(url, key) as c:
        job = _call(c, "POST", "/api/v1/forecasts", json=body, headers=headers)
        if wait:
            job = _watch(c, job["id"], 0.2, timeout)
    if as_json:
        print(json.dumps(job, indent=2))
    elif wait:
        _print_job(job)
    else:
        print(f"job {job['id']} {job['status']}: {job['location']}")


@forecasts_app.command("show")
def show_cmd(
    job_id: Annotated[int, typer.Argument(help="Job id.")],
    watch: Annotated[
        bool, typer.Option("--watch/--no-watch", help="Live progress until the job ends.")
    ] = True,
    timeout: Annotated[float, typer.Option("--timeout", help="Longest wait [s].")] = 600.0,
    url: UrlOpt = None,
    key: KeyOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Show a forecast job: live progress bar on stderr, then the results."""
    with _client(url, key) as c:
        job = (
            _watch(c, job_id, 0.2, timeout)
            if watch
            else _call(c, "GET", f"/api/v1/forecasts/{job_id}")
        )
    if as_json:
        print(json.dumps(job, indent=2))
    else:
        _print_job(job)


@forecasts_app.command("cancel")
def cancel_cmd(
    job_id: Annotated[int, typer.Argument(help="Job id.")],
    url: UrlOpt = None,
    key: KeyOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Cancel a queued or running forecast job (planner key; DELETE /api/v1/forecasts/ID).
    Results already written stay; a finished job is left as it is."""
    with _client(url, key) as c:
        job = _call(c, "DELETE", f"/api/v1/forecasts/{job_id}")
    if as_json:
        print(json.dumps(job, indent=2))
    else:
        error = f": {job['error']}" if job.get("error") else ""
        print(f"job {job['id']} {job['status']}{error}")


@cli.command("worker")
def worker_cmd(
    scheduler: Annotated[
        str | None,
        typer.Argument(help="Scheduler address (default WHEELPOLY_DASK_SCHEDULER)."),
    ] = None,
    nworkers: Annotated[int, typer.Option("--nworkers", help="Worker processes.")] = 1,
    nthreads: Annotated[int, typer.Option("--nthreads", help="Threads per worker.")] = 1,
) -> None:
    """Start a Dask worker for forecast jobs (``dask worker`` with the project's preload,
    which imports and warms the forecast code)."""
    scheduler = scheduler or os.environ.get("WHEELPOLY_DASK_SCHEDULER")
    if not scheduler:
        fail("SCHEDULER: give the scheduler address (or set WHEELPOLY_DASK_SCHEDULER)")
    if not (1 <= nworkers <= 64 and 1 <= nthreads <= 64):
        fail("--nworkers/--nthreads: give 1 to 64")
    argv = [sys.executable, "-m", "dask", "worker", scheduler, "--preload", "app.jobs.preload",
            "--nworkers", str(nworkers), "--nthreads", str(nthreads)]  # fmt: skip
    from app.jobs.dask_runner import worker_environ

    os.execve(sys.executable, argv, worker_environ(os.environ))  # (the workers' Dask settings)
