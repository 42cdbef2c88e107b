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

WRITE = "wheelpoly_write"


def make_engine(url: str, **kwargs) -> Engine:
    """Create an engine for *url* with wheelpoly's per-dialect settings."""
    u = make_url(url)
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
    return create_engine(url, **kwargs)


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
