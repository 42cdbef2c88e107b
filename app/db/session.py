"""Engine and session factories (built at start-up by ``create_app``, never at import).

SQLite: foreign keys on, WAL journal, 30 s busy timeout, set per connection. pysqlite's own
transaction handling is switched off and ``BEGIN`` emitted by us, so a writing unit of work
can ask for ``BEGIN IMMEDIATE`` (``session.connection(execution_options={WRITE: True})``):
it takes the write lock up front and waits on the busy timeout instead of failing with
"database is locked" when it later upgrades a read transaction.
"""

from __future__ import annotations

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
