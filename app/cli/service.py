"""CLI commands of the service: ``serve [--demo]``, ``run-jobs``, ``db upgrade``,
``keys create``, ``samples collect``.

Settings come from the environment (``WHEELPOLY_*``, see app.core.config); options here
override the data directory, host and port.
"""

from __future__ import annotations

import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated

import typer

from app.cli._root import cli, db_app, fail, keys_app, samples_app

ROLES = ("reader", "uploader", "planner", "admin")


def _settings(data_dir: Path | None = None, database_url: str | None = None, **overrides):
    from pydantic import ValidationError

    from app.core.config import Settings

    kw = dict(overrides)
    if data_dir is not None:
        kw["data_dir"] = data_dir
    if database_url is not None:
        kw["database_url"] = database_url
    try:
        return Settings(**kw)
    except ValidationError as exc:
        fail("invalid settings: " + "; ".join(_setting_error(e) for e in exc.errors()))


def _setting_error(e: dict) -> str:
    """One validation error of the settings, naming its environment variable
    (``WHEELPOLY_FORECAST_RISK: Input should be less than 0.5``)."""
    loc = [str(x) for x in e.get("loc") or () if x != "__root__"]
    msg = str(e["msg"]).removeprefix("Value error, ")
    return f"WHEELPOLY_{loc[0].upper()}: {msg}" if loc else msg


def _demo_contents(path: Path) -> dict[str, int] | None:
    """Counts of what a demo database holds (wheels, profiles, recordings), or None when
    *path* is not a readable wheelpoly database (missing, junk, never migrated)."""
    import sqlite3

    if not path.is_file():
        return None
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            return {
                t: con.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                for t in ("wheel", "profile", "axlebox_recording")
            }
        finally:
            con.close()
    except sqlite3.DatabaseError:
        return None


def _shown_url(url: str) -> str:
    """A database URL fit to print (password hidden)."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


def _fresh_sqlite(path: Path) -> None:
    for suffix in ("", "-wal", "-shm"):
        p = Path(str(path) + suffix)
        if p.exists():
            p.unlink()


@cli.command()
def serve(
    demo: Annotated[
        bool, typer.Option(help="Load the demo fleet into a fresh SQLite file.")
    ] = False,
    host: Annotated[str, typer.Option(help="Interface to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.")] = 8000,
    data_dir: Annotated[
        Path | None, typer.Option(help="Data directory (default WHEELPOLY_DATA_DIR).")
    ] = None,
    workers: Annotated[
        int, typer.Option(help="Worker processes (CPU-bound uploads scale with them).")
    ] = 1,
    fresh: Annotated[
        bool,
        typer.Option(
            help="With --demo: rebuild the demo database even if one exists (discards "
            "what was uploaded to it). Without it an existing demo database is kept."
        ),
    ] = False,
) -> None:
    """Serve the HTTP API (and the dashboard at /dashboard).

    With --demo the demo fleet is built into <data dir>/demo.db on first use; later runs keep
    that database (and whatever was uploaded to it) unless --fresh is given."""
    import os

    import uvicorn

    from app.main import create_app

    if not (0 < port < 65536):
        fail(f"--port {port}: not a TCP port")
    if not (1 <= workers <= 64):
        fail(f"--workers {workers}: give 1 to 64")
    if fresh and not demo:
        fail("--fresh rebuilds the demo database: give it with --demo")
    reuse = None
    if demo:
        base = _settings(data_dir)
        base.data_dir.mkdir(parents=True, exist_ok=True)
        db = demo_database(base.data_dir)
        held = _demo_contents(db)
        if held and held["wheel"] and not fresh:
            reuse = held
            print(
                f"reusing the demo database {db} ({held['wheel']} wheels, {held['profile']} "
                f"profiles, {held['axlebox_recording']} recordings, uploads included); "
                "--fresh rebuilds it",
                file=sys.stderr,
                flush=True,
            )
        else:
            if held and held["wheel"]:
                print(f"--fresh: rebuilding the demo database {db}", file=sys.stderr, flush=True)
            _fresh_sqlite(db)
        settings = _settings(base.data_dir, f"sqlite:///{db}")
    else:
        settings = _settings(data_dir)
    app = create_app(settings)
    url = settings.effective_database_url
    if demo:
        from app.db.migrate import upgrade
        from app.main import startup_failure
        from app.services.keys import create_key_record
        from app.web.routes import signin_path

        try:
            upgrade(url)
            with app.state.sessionmaker() as session:
                records = {r: create_key_record(session, r, name=f"demo {r}") for r in ROLES[:3]}
        except Exception as exc:
            fail(startup_failure(url, exc))
        for role, (_, token) in records.items():
            print(f"{role} key: {token}", flush=True)
        print(
            f"  (more keys for this demo: wheelpoly keys create --demo --role admin"
            f"{'' if data_dir is None else f' --data-dir {data_dir}'})",
            file=sys.stderr,
            flush=True,
        )
        reader = records["reader"][0]
        link = signin_path(app, reader.id, reader.key_hash)
        try:
            from app.demo import load_demo
        except ImportError as exc:  # pragma: no cover - the demo module is another's work
            fail(f"the demo fleet is not available: {exc}")
        counts = {}
        if reuse is None:
            print("loading the demo fleet ...", file=sys.stderr, flush=True)
            # one pooled fleet forecast at the end instead of one per upload (faster, same)
            quick = settings.model_copy(update={"forecast_on_upload": False})
            # dates count back from today (the last measurement: yesterday)
            today = datetime.now(UTC).date()
            counts = load_demo(app.state.sessionmaker, quick, built_on=today)
            print(f"demo fleet loaded: {counts}", file=sys.stderr, flush=True)
        if counts.get("wheels"):
            from app.jobs.tasks import run_fleet_forecast_now

            job = run_fleet_forecast_now(app.state.sessionmaker, settings, "CR400-0101")
            print(f"demo fleet forecast: job {job['id']} {job['status']}", file=sys.stderr)
        shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
        minutes = settings.signin_link_s / 60
        print(
            f"dashboard: http://{shown}:{port}{link}\n"
            f"  (a one-time sign-in link for the reader key, valid {minutes:g} min; or sign "
            f"in at http://{shown}:{port}/dashboard/login with a key)",
            flush=True,
        )
    if workers == 1:
        # forwarded headers are believed from settings.trusted_proxies only (app.core.clients)
        uvicorn.run(app, host=host, port=port, log_level="info", proxy_headers=False,
                    limit_connection_max_age=settings.connection_max_age_s or None)  # fmt: skip
        return
    # several processes: migrate once here (concurrent first migrations would race), then
    # each worker builds its app from the environment (same settings, no migration)
    app.state.engine.dispose()
    if settings.migrate_on_startup:
        from app.db.migrate import upgrade
        from app.main import startup_failure

        try:
            upgrade(url)
        except Exception as exc:
            fail(startup_failure(url, exc))
    os.environ["WHEELPOLY_DATA_DIR"] = str(settings.data_dir)
    os.environ["WHEELPOLY_DATABASE_URL"] = settings.effective_database_url
    os.environ["WHEELPOLY_MIGRATE_ON_STARTUP"] = "0"
    uvicorn.run("app.main:create_app", factory=True, host=host, port=port, workers=workers,
                log_level="info", proxy_headers=False,
                limit_connection_max_age=settings.connection_max_age_s or None)  # fmt: skip


@cli.command("run-jobs")
def run_jobs(
    data_dir: Annotated[
        Path | None, typer.Option(help="Data directory (default WHEELPOLY_DATA_DIR).")
    ] = None,
    database_url: Annotated[
        str | None, typer.Option(help="Database URL (default WHEELPOLY_DATABASE_URL).")
    ] = None,
    poll_s: Annotated[
        float | None,
        typer.Option(help="Seconds between two looks at the queue (default a third of "
                     "WHEELPOLY_FORECAST_LEASE_S)."),
    ] = None,
) -> None:  # fmt: skip
    """Run forecast jobs without serving HTTP (until Ctrl-C or SIGTERM).

    For service processes started with WHEELPOLY_RUN_JOBS=false: they accept jobs and leave
    them queued; this process claims them (in its threads, or on WHEELPOLY_DASK_SCHEDULER),
    so a national fleet's job does not share the memory of the processes serving reads. Any
    number may run: a job is claimed by one. On a stop it finishes the jobs it runs.

    It also drains the deferred forecast refresh queue (WHEELPOLY_FORECAST_ON_UPLOAD=deferred
    with WHEELPOLY_FORECAST_REFRESH_DRAIN=false in the service processes: their uploads then
    do not share a process with the refreshes)."""
    import signal
    import threading

    from app.db.session import make_engine, make_sessionmaker
    from app.jobs.runner import run_jobs_until
    from app.main import startup_failure

    if poll_s is not None and not (0.05 <= poll_s <= 3600):
        fail(f"--poll-s {poll_s:g}: give 0.05 to 3600 seconds")
    settings = _settings(data_dir, database_url, run_jobs=True)
    if settings.database_url is None:  # the default SQLite file, as `db upgrade` makes it
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    url = settings.effective_database_url
    try:
        if settings.migrate_on_startup:
            from app.db.migrate import upgrade

            upgrade(url)
        engine = make_engine(url)
        with engine.connect():
            pass
    except Exception as exc:
        fail(startup_failure(url, exc))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    where = settings.dask_scheduler or f"{settings.forecast_workers} threads in this process"
    print(f"running forecast jobs of {_shown_url(url)} on {where}; Ctrl-C stops",
          file=sys.stderr, flush=True)  # fmt: skip
    try:
        run_jobs_until(make_sessionmaker(engine), settings, stop, poll_s)
    finally:
        engine.dispose()
    print("stopped: no job is running here", file=sys.stderr, flush=True)


@db_app.command("upgrade")
def db_upgrade(
    database_url: Annotated[
        str | None, typer.Option(help="Database URL (default WHEELPOLY_DATABASE_URL).")
    ] = None,
    data_dir: Annotated[Path | None, typer.Option(help="Data directory.")] = None,
) -> None:
    """Migrate the database to the latest schema (alembic upgrade head)."""
    from app.db.migrate import current_revision, upgrade
    from app.db.session import make_engine

    settings = _settings(data_dir, database_url)
    if settings.database_url is None:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    url = settings.effective_database_url
    try:
        upgrade(url)
        engine = make_engine(url)
        rev = current_revision(engine)
        engine.dispose()
    except Exception as exc:
        fail(f"migration failed: {type(exc).__name__}: {exc}".splitlines()[0])
    print(f"database at revision {rev}")


def demo_database(data_dir: Path) -> Path:
    """The SQLite file of ``serve --demo`` in *data_dir*."""
    return (Path(data_dir) / "demo.db").resolve()


@keys_app.command("create")
def keys_create(
    role: Annotated[str, typer.Option(help="reader, uploader, planner or admin.")],
    name: Annotated[str | None, typer.Option(help="A label for the key.")] = None,
    database_url: Annotated[str | None, typer.Option(help="Database URL.")] = None,
    data_dir: Annotated[Path | None, typer.Option(help="Data directory.")] = None,
    demo: Annotated[
        bool,
        typer.Option(help="Create the key in the demo's database (<data dir>/demo.db)."),
    ] = False,
) -> None:
    """Create an API key and print it (it is stored hashed and cannot be shown again).

    The database used is named on stderr: WHEELPOLY_DATABASE_URL / --database-url, else
    <data dir>/wheelpoly.db, or with --demo the database of `wheelpoly serve --demo`."""
    if role not in ROLES:
        fail(f"--role {role!r}: use one of {', '.join(ROLES)}")
    if demo and database_url is not None:
        fail("--demo and --database-url name two databases: give one")
    from app.db.migrate import upgrade
    from app.db.session import make_engine, make_sessionmaker
    from app.services.keys import create_key

    settings = _settings(data_dir, database_url)
    if demo:
        db = demo_database(settings.data_dir)
        if _demo_contents(db) is None:
            fail(f"no demo database at {db}: start `wheelpoly serve --demo` first")
        settings = _settings(settings.data_dir, f"sqlite:///{db}")
    if settings.database_url is None:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    url = settings.effective_database_url
    try:
        upgrade(url)
        engine = make_engine(url)
        with make_sessionmaker(engine)() as session:
            token = create_key(session, role, name=name)
        engine.dispose()
    except Exception as exc:
        fail(f"could not create the key: {type(exc).__name__}: {exc}".splitlines()[0])
    print(f"{role} key created in {_shown_url(url)}", file=sys.stderr)
    if not demo and settings.database_url is None:
        db = demo_database(settings.data_dir)
        if _demo_contents(db) is not None:
            print(f"  (the demo server uses {db}: add --demo for a key there)", file=sys.stderr)
    print(token)


@samples_app.command("migrate")
def samples_migrate(
    batch: Annotated[int, typer.Option(help="Rows per transaction.")] = 200,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Count what would move; change nothing.")
    ] = False,
    database_url: Annotated[str | None, typer.Option(help="Database URL.")] = None,
    data_dir: Annotated[Path | None, typer.Option(help="Data directory.")] = None,
) -> None:
    """Move the samples of rows stored in the database (uploads made with
    WHEELPOLY_SAMPLES_STORAGE=database, or before sample files) into sample files under
    WHEELPOLY_SAMPLES_URL. Safe while the service runs, resumable (run it again after an
    interruption), never leaves a row without its samples. Prints the counts as JSON."""
    import json

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from app.db.session import make_engine, make_sessionmaker
    from app.services.samples import migrate_to_files

    if not 1 <= batch <= 10_000:
        fail(f"--batch {batch}: give 1 to 10 000")
    settings = _settings(data_dir, database_url)
    columns = ("{task.description}", BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    url = settings.effective_database_url
    with Progress(*columns, transient=True, disable=not sys.stderr.isatty()) as bar:
        task = bar.add_task("samples to files", total=None)
        try:
            from sqlalchemy import inspect

            engine = make_engine(url)
            if not inspect(engine).has_table("profile"):
                fail(f"{_shown_url(url)} holds no wheelpoly tables: wrong --database-url, or "
                     "run `wheelpoly db upgrade` first")  # fmt: skip
            report = migrate_to_files(
                make_sessionmaker(engine), settings, batch=batch, dry_run=dry_run,
                progress=lambda n, total: bar.update(task, completed=n, total=total),
            )  # fmt: skip
            engine.dispose()
        except typer.Exit:
            raise
        except OSError as exc:
            fail(f"the sample store {settings.effective_samples_url} (WHEELPOLY_SAMPLES_URL) "
                 f"cannot take the files: {type(exc).__name__}: {exc}; nothing was lost (rows "
                 "keep their samples until their file is written)".splitlines()[0])  # fmt: skip
        except Exception as exc:
            fail(f"migration failed: {type(exc).__name__}: {exc}".splitlines()[0])
    print(json.dumps(report.to_dict()))


@samples_app.command("collect")
def samples_collect(
    grace_s: Annotated[
        float | None,
        typer.Option(help="Remove orphans older than this [s] (default: the setting, 3600)."),
    ] = None,
    database_url: Annotated[str | None, typer.Option(help="Database URL.")] = None,
    data_dir: Annotated[Path | None, typer.Option(help="Data directory.")] = None,
) -> None:
    """Remove sample files that no profile or recording names (crashed or refused uploads),
    older than the grace period; safe while the service takes uploads. Prints the counts."""
    import json

    from app.db.session import make_engine, make_sessionmaker
    from app.services.samples import collect_orphans

    if grace_s is not None and grace_s < 0:
        fail(f"--grace-s {grace_s:g}: must not be negative")
    settings = _settings(data_dir, database_url)
    try:
        engine = make_engine(settings.effective_database_url)
        report = collect_orphans(make_sessionmaker(engine), settings, grace_s=grace_s)
        engine.dispose()
    except Exception as exc:
        fail(f"collection failed: {type(exc).__name__}: {exc}".splitlines()[0])
    print(json.dumps(report.to_dict()))
