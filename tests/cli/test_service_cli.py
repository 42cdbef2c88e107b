"""What a new user trips over in the service CLI (issue 16, item 26): ``keys create`` says
which database it wrote to and can write to the demo's; ``serve --demo`` started again keeps
the demo database and what was uploaded to it (``--fresh`` rebuilds it); ``--out`` HTML
files carry plotly.js (they open offline)."""

from __future__ import annotations

import os
import sqlite3

import pytest
from sqlalchemy import select
from typer.testing import CliRunner

from app.cli import cli


def _wheel_keys(db) -> list[str]:
    con = sqlite3.connect(db)
    try:
        return sorted(r[0] for r in con.execute("SELECT key FROM wheel"))
    finally:
        con.close()


@pytest.fixture
def fake_server(monkeypatch):
    """serve --demo without the demo fleet's cost or a real server: the loader adds one
    wheel, uvicorn.run returns at once."""
    import uvicorn

    import app.demo
    from app.db.models import Wheel

    calls = {"loads": 0}

    def fake_load(factory, settings, **kw):
        calls["loads"] += 1
        with factory() as s:
            if s.scalar(select(Wheel).where(Wheel.key == "DEMO-1/1/1/L")) is None:
                s.add(Wheel(key="DEMO-1/1/1/L", trainset="DEMO-1", car=1, axle=1, side="L"))
                s.commit()
        return {"wheels": 0}

    monkeypatch.setattr(app.demo, "load_demo", fake_load)
    monkeypatch.setattr(uvicorn, "run", lambda *a, **k: a[0].state.engine.dispose())
    return calls


def _serve(tmp_path, *extra):
    return CliRunner().invoke(cli, ["serve", "--demo", "--data-dir", str(tmp_path), *extra])


def test_serve_demo_again_keeps_the_uploads(tmp_path, fake_server):
    r = _serve(tmp_path)
    assert r.exit_code == 0, r.output
    db = tmp_path / "demo.db"
    # what a user uploaded to the demo between the two starts
    con = sqlite3.connect(db)
    con.execute(
        "INSERT INTO wheel (key, trainset, car, axle, side, created_at) "
        "VALUES ('DEMO-1/1/2/L', 'DEMO-1', 1, 2, 'L', '2026-12-20 10:00:00')"
    )
    con.commit()
    con.close()
    r = _serve(tmp_path)
    assert r.exit_code == 0, r.output
    assert "reusing the demo database" in r.stderr and "--fresh" in r.stderr
    assert fake_server["loads"] == 1  # not loaded again
    assert _wheel_keys(db) == ["DEMO-1/1/1/L", "DEMO-1/1/2/L"]
    assert r.stdout.count(" key: ") == 3  # new keys, and a sign-in link, still printed
    # --fresh rebuilds it and says so
    r = _serve(tmp_path, "--fresh")
    assert r.exit_code == 0, r.output
    assert "rebuilding the demo database" in r.stderr
    assert fake_server["loads"] == 2 and _wheel_keys(db) == ["DEMO-1/1/1/L"]


def test_fresh_without_demo_is_refused(tmp_path):
    r = CliRunner().invoke(cli, ["serve", "--fresh", "--data-dir", str(tmp_path)])
    assert r.exit_code == 2 and "--demo" in r.output


@pytest.mark.parametrize(
    ("var", "value", "message"),
    [
        ("WHEELPOLY_FORECAST_SHAPES", "rm_lwa",
         "WHEELPOLY_FORECAST_SHAPES: unknown growth shape(s) 'rm_lwa'"),
        ("WHEELPOLY_FORECAST_RISK", "0.9",
         "WHEELPOLY_FORECAST_RISK: Input should be less than 0.5"),
    ],
)  # fmt: skip
def test_invalid_settings_name_their_variable(tmp_path, fake_server, var, value, message):
    r = CliRunner().invoke(cli, ["serve", "--demo", "--data-dir", str(tmp_path)], env={var: value})
    assert r.exit_code == 2 and message in r.output, r.output


def test_keys_create_names_its_database_and_reaches_the_demo(tmp_path, fake_server):
    from app.core.security import hash_token

    r = CliRunner().invoke(cli, ["keys", "create", "--role", "admin", "--demo",
                                 "--data-dir", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 2 and "serve --demo" in r.stderr  # no demo database yet
    assert _serve(tmp_path).exit_code == 0
    r = CliRunner().invoke(cli, ["keys", "create", "--role", "admin", "--demo",
                                 "--data-dir", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 0, r.output
    token = r.stdout.strip()
    assert token.startswith("wp_") and str(tmp_path / "demo.db") in r.stderr
    con = sqlite3.connect(tmp_path / "demo.db")
    rows = con.execute("SELECT role FROM api_key WHERE key_hash = ?", (hash_token(token),))
    assert [x[0] for x in rows] == ["admin"]
    con.close()
    # without --demo: the data dir's wheelpoly.db, named, with a pointer to the demo's
    r = CliRunner().invoke(cli, ["keys", "create", "--role", "reader",
                                 "--data-dir", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert str(tmp_path / "wheelpoly.db") in r.stderr and "--demo" in r.stderr
    r = CliRunner().invoke(cli, ["keys", "create", "--role", "reader", "--demo",
                                 "--database-url", "sqlite:///x.db"])  # fmt: skip
    assert r.exit_code == 2


def test_out_html_embeds_plotly(tmp_path):
    from tests.cli.test_forecast_cli import R, run, write_history

    hist, growth = write_history(tmp_path)
    out = tmp_path / "f.html"
    res = run("forecast", "--history", hist, "--speed-kmh", 300, "--radius-m", R,
              "--growth-csv", growth, "--out", out)  # fmt: skip
    assert res.exit_code == 0, res.output
    html = out.read_text(encoding="utf-8")
    assert "<script src=" not in html  # no script fetched from anywhere
    from app.web.routes import plotly_js_path

    bundle = plotly_js_path().read_text(encoding="utf-8")
    assert bundle.splitlines()[1] in html  # "* plotly.js v…": the library itself is inside
    # the only CDN address left is the bundle's own default for geo maps' topojson
    assert html.count("cdn.plot.ly") == bundle.count("cdn.plot.ly")


def test_no_cli_figure_is_written_with_a_cdn():
    from pathlib import Path

    import app.cli

    src = Path(app.cli.__file__).parent
    assert not [p.name for p in src.glob("*.py") if 'include_plotlyjs="cdn"' in p.read_text()]


@pytest.mark.parametrize(("env", "workers", "expected"),
                         [({}, "1", 1), ({"WHEELPOLY_CONNECTION_MAX_AGE_S": "0"}, "1", None),
                          ({"WHEELPOLY_CONNECTION_MAX_AGE_S": "30"}, "2", 30)])  # fmt: skip
def test_serve_gives_uvicorn_the_connection_age_limit(tmp_path, monkeypatch, env, workers,
                                                      expected):  # fmt: skip
    """``connection_max_age_s`` reaches uvicorn as ``limit_connection_max_age`` (0: none),
    with one worker and with several (connections then spread over the workers again)."""
    import uvicorn

    seen = {}

    def fake_run(app, **kw):
        seen.update(kw)
        if not isinstance(app, str):
            app.state.engine.dispose()

    monkeypatch.setattr(uvicorn, "run", fake_run)
    for var in ("WHEELPOLY_DATA_DIR", "WHEELPOLY_DATABASE_URL", "WHEELPOLY_MIGRATE_ON_STARTUP"):
        monkeypatch.setenv(var, os.environ.get(var, ""))  # restored after: serve sets them
        monkeypatch.delenv(var)
    r = CliRunner().invoke(cli, ["serve", "--data-dir", str(tmp_path), "--workers", workers],
                           env=env)  # fmt: skip
    assert r.exit_code == 0, r.output
    assert seen["limit_connection_max_age"] == expected
    assert seen.get("workers", 1) == int(workers)
