"""Engine and session factories (built at start-up by ``create_app``, never at import).

SQLite: foreign keys on, WAL journal, 30 s busy timeout, set per connection. pysqlite's own
transaction handling is switched off and ``BEGIN`` emitted by us, so a writing unit of work
can ask for ``BEGIN IMMEDIATE`` (``session.connection(execution_options={WRITE: True})``):
it takes the write lock up front and waits on the busy timeout instead of failing with
"database is locked" when it later upgrades a read transaction.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from app.db import json_codec

WRITE = "wheelpoly_write"


def core_execute(session: Session, stmt, params: dict):
    """*stmt*, a Core statement returning plain columns (no ORM entities), executed on
    *session*'s connection inside its transaction: ``session.execute`` less the ORM's
    per-statement work (≈ 0.25 ms of CPU per statement here, a third of a short query's).
    The session is flushed first, as ``session.execute`` autoflushes; rows are Core rows
    (the same columns, types processed the same way)."""
    session.flush()
    return session.connection().execute(stmt, params)


class KeepPreparedConnection:
    """Factory of psycopg connections that keep their prepared statements across a ROLLBACK.

    psycopg prepares a statement on the server after ``prepare_threshold`` (5) executions on
    a connection, so the server parses and plans it once — and forgets every one of them,
    counts included, at each ``rollback()`` (a transaction may have dropped what they name).
    Every read-only session ends with a rollback, and an upload starts with one (its
    duplicate check), so no statement of the service ever reached five executions: each
    execution was parsed and planned again, ≈ 5.5 ms of PostgreSQL's CPU per upload with its
    forecast refresh (the re-profiling neighbours alone 1.7 ms; docs/decisions/fleet.md,
    "Prepared statements"). The service's transactions run no DDL (migrations run in an
    engine of their own, ``make_engine(..., keep_prepared=False)``), and PostgreSQL's
    prepared statements outlive the transaction they were made in, rolled back or not, so
    connections of this class hand the rollback an empty statement cache and keep theirs.
    Tested in ``tests/app/test_prepared_statements.py`` (also that psycopg still has the
    private attribute this relies on)."""

    _class = None

    @classmethod
    def connection_class(cls):
        if cls._class is None:
            import psycopg
            from psycopg._preparing import PrepareManager

            class Connection(psycopg.Connection):
                def rollback(self) -> None:
                    kept = self._prepared
                    fresh = PrepareManager()
                    fresh.prepare_threshold = kept.prepare_threshold
                    fresh.prepared_max = kept.prepared_max
                    self._prepared = fresh  # what rollback() clears: nothing to deallocate
                    try:
                        super().rollback()
                    finally:
                        self._prepared = kept

            cls._class = Connection
        return cls._class


def make_engine(url: str, *, keep_prepared: bool = True, **kwargs) -> Engine:
    """Create an engine for *url* with wheelpoly's per-dialect settings. On PostgreSQL
    with psycopg, *keep_prepared* (default) makes its connections of
    :class:`KeepPreparedConnection` (migrations, which run DDL, pass False)."""
    u = make_url(url)
    # documents encoded once (app.db.json_codec.Encoded) are written as they are
    kwargs.setdefault("json_serializer", json_codec.dumps)
    kwargs.setdefault("json_deserializer", json_codec.loads)
    if u.get_backend_name() == "sqlite":
        if u.database in (None, "", ":memory:"):
            raise ValueError("in-memory SQLite is per connection: use a file")
        kwargs.setdefault("connect_args", {}).update(timeout=30, check_same_thread=False)
        # one connection per worker thread (40 in the pool): SQLite connections are cheap
        kwargs.setdefault("pool_size", 40)
        kwargs.setdefault("max_overflow", 20)
        engine = create_engine(url, **kwargs)
        _sqlite_events(engine)
        return engine
    kwargs.setdefault("pool_pre_ping", True)
    kwargs.setdefault("pool_size", 20)
    kwargs.setdefault("max_overflow", 20)
    engine = create_engine(url, **kwargs)
    if keep_prepared and engine.dialect.driver == "psycopg":
        cls = KeepPreparedConnection.connection_class()

        @event.listens_for(engine, "do_connect")
        def _connect(dialect, conn_rec, cargs, cparams):
            return cls.connect(*cargs, **cparams)

    return engine


def _sqlite_events(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn, _record):
        dbapi_conn.isolation_level = None  # we emit BEGIN ourselves
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA busy_timeout=30000")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn):
        immediate = conn.get_execution_options().get(WRITE, False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)


def begin_write(session: Session) -> None:
    """Start *session*'s transaction as a writer (``BEGIN IMMEDIATE`` on SQLite).

    No effect when the session already began a transaction.
    """
    if not session.in_transaction():
        session.connection(execution_options={WRITE: True})


_LOCKS: weakref.WeakKeyDictionary[Engine, threading.Lock] = weakref.WeakKeyDictionary()
_LOCKS_GUARD = threading.Lock()


def _engine_lock(engine: Engine) -> threading.Lock:
    with _LOCKS_GUARD:
        lock = _LOCKS.get(engine)
        if lock is None:
            lock = _LOCKS[engine] = threading.Lock()
        return lock


@contextmanager
def writing(session: Session) -> Iterator[None]:
    """A write transaction: ``BEGIN IMMEDIATE`` on SQLite, and on SQLite one writer at a time
    per engine *inside this process* (a Python lock wakes the next writer at once, where
    SQLite's busy handler would poll with sleeps of up to 100 ms). The block must commit or
    roll back; a transaction still open at the end is rolled back.
    """
    engine = session.get_bind()
    lock = _engine_lock(engine) if engine.dialect.name == "sqlite" else None
    if lock is not None:
        lock.acquire()
    try:
        begin_write(session)
        yield
    finally:
        try:
            if session.in_transaction():
                session.rollback()
        finally:
            if lock is not None:
                lock.release()


# --- readiness: can the database be written? ---------------------------------------------


def sqlite_path(engine: Engine) -> str | None:
    """The file of a SQLite engine (``None`` for other databases)."""
    if engine.dialect.name != "sqlite":
        return None
    return engine.url.database or None


def storage_problem(
    engine: Engine, *, min_free_bytes: int = 0, probe_table: str = "alembic_version"
) -> str | None:
    """Why *engine*'s database cannot take writes now, or ``None`` when it can.

    Cheap checks, suitable for a readiness probe polled every few seconds:

    - SQLite: the file and its directory are writable (``access(2)``: a read-only file,
      directory or mount), the file system has at least *min_free_bytes* free;
    - both: a write statement that changes nothing (``DELETE FROM <probe_table> WHERE 1 = 0``)
      runs in a transaction that is rolled back. It needs write access, so it fails on a
      read-only connection, file or server (SQLite ``SQLITE_READONLY``, PostgreSQL 25006),
      and reading the schema finds a file that is not a database or has a corrupted first
      page. It does not wait for other writers: SQLite's busy timeout is 0 for the probe and
      "database is locked" means another connection is writing (so the database is
      writable); PostgreSQL waits at most 1 s for the table lock (held only by migrations).

    Corruption of other pages is found by ``PRAGMA quick_check`` (a pass over every page,
    :func:`sqlite_quick_check`, run rarely); a full PostgreSQL disk shows as the 53100 error of
    the next real write (→ 503 there).
    """
    import os
    import shutil

    path = sqlite_path(engine)
    if path is not None:
        directory = os.path.dirname(os.path.abspath(path)) or "."
        if os.path.exists(path) and not os.access(path, os.W_OK):
            return f"{path} is not writable (read-only file or file system)"
        if os.path.isdir(directory) and not os.access(directory, os.W_OK):
            return f"{directory} is not writable (the journal cannot be created)"
        if os.path.isdir(directory):
            free = shutil.disk_usage(directory).free
            if free < min_free_bytes:
                return f"only {free} bytes free on the file system of {path}"
    probe = f"DELETE FROM {probe_table} WHERE 1 = 0"
    try:
        with engine.connect() as conn:
            if path is not None:
                conn.exec_driver_sql("PRAGMA busy_timeout=0")
                try:
                    conn.exec_driver_sql(probe)
                except Exception as exc:
                    if "database is locked" not in str(exc):
                        raise
                finally:
                    conn.rollback()
                    conn.exec_driver_sql("PRAGMA busy_timeout=30000")
                    conn.rollback()
            else:
                conn.exec_driver_sql("SET LOCAL lock_timeout = '1s'")
                conn.exec_driver_sql(probe)
                conn.rollback()
    except Exception as exc:  # the cause is reported, whatever the driver raised
        from app.core.errors import storage_cause

        cause = storage_cause(exc) or f"{type(exc).__name__}: {exc}"
        return cause.splitlines()[0][:300]
    return None


def sqlite_quick_check(engine: Engine) -> str | None:
    """``PRAGMA quick_check(1)`` of a SQLite database: ``None`` when it answers ``ok``, else
    the first problem (a pass over every page: run it rarely)."""
    if sqlite_path(engine) is None:
        return None
    try:
        with engine.connect() as conn:
            result = conn.exec_driver_sql("PRAGMA quick_check(1)").scalar()
    except Exception as exc:
        return f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
    return None if result == "ok" else str(result)[:300]
