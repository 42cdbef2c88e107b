"""``wheelpoly forecasts create/show`` against a real uvicorn on 127.0.0.1 (the test's app in a
thread, the shared ``server`` fixture): the job's JSON equals the API's, the progress bar goes
to stderr, errors are one line naming the cause."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from tests.app.fleet_helpers import load_fleet


def _cli():
    from app.cli import cli

    return cli


def test_create_wait_and_show(app, client, auth, keys, settings, server):
    fleet = load_fleet(app.state.sessionmaker, settings)
    run = CliRunner()
    args = ["forecasts", "create", "--wheel", fleet[0], "--wheel", fleet[1], "--url", server,
            "--key", keys["planner"], "--speed-kmh", "300", "--wait", "--json"]  # fmt: skip
    r = run.invoke(_cli(), args)
    assert r.exit_code == 0, r.output
    job = json.loads(r.stdout)
    assert job["status"] == "succeeded" and len(job["results"]) == 2
    assert "[" in r.stderr and "wheels" in r.stderr  # the progress bar
    api = client.get(f"/api/v1/forecasts/{job['id']}", headers=auth("reader")).json()
    assert job["results"] == api["results"]
    r = run.invoke(_cli(), ["forecasts", "show", str(job["id"]), "--url", server, "--key",
                            keys["reader"], "--no-watch"])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert f"job {job['id']}: succeeded" in r.stdout and fleet[0] in r.stdout
    # errors: a reader cannot create; an unknown wheel names the field; no key
    r = run.invoke(_cli(), ["forecasts", "create", "--trainset", "CR400-0101", "--url", server,
                            "--key", keys["reader"]])  # fmt: skip
    assert r.exit_code != 0 and "HTTP 403" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run.invoke(_cli(), ["forecasts", "create", "--wheel", "X/1/1/L", "--url", server,
                            "--key", keys["planner"]])  # fmt: skip
    assert r.exit_code != 0 and "HTTP 422" in r.stderr and "wheels" in r.stderr
    no_key = {"WHEELPOLY_API_KEY": ""}
    r = run.invoke(_cli(), ["forecasts", "show", "1", "--url", server], env=no_key)
    assert r.exit_code != 0 and "--key" in r.stderr


def test_worker_needs_a_scheduler():
    r = CliRunner().invoke(_cli(), ["worker"], env={"WHEELPOLY_DASK_SCHEDULER": ""})
    assert r.exit_code != 0 and "SCHEDULER" in r.stderr and len(r.stderr.splitlines()) == 1
