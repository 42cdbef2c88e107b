"""PostgreSQL connections that keep psycopg's prepared statements across a rollback
(app.db.session.KeepPreparedConnection): psycopg forgot them, and their counts, at every
ROLLBACK, which every read-only session and the start of every upload issue, so no statement
of the service was ever prepared and PostgreSQL parsed and planned each execution again."""

from __future__ import annotations

import pytest
from sqlalchemy import text

from app.db.session import KeepPreparedConnection, make_engine

STMT = "SELECT count(*) FROM wheel WHERE id > :x"


@pytest.fixture
def pg_url(db_url):
    if not db_url.startswith("postgresql"):
        pytest.skip("psycopg's prepared statements: PostgreSQL only")
    return db_url


def _prepared(conn) -> list[str]:
    return conn.execute(text("SELECT statement FROM pg_prepared_statements")).scalars().all()


def test_statements_are_prepared_although_every_session_rolls_back(pg_url):
    engine = make_engine(pg_url, pool_size=1, max_overflow=0)
    try:
        for i in range(7):  # seven read-only uses of the one connection, each rolled back
            with engine.connect() as conn:
                assert conn.execute(text(STMT), {"x": -i}).scalar() == 0
                assert conn.in_transaction()
        with engine.connect() as conn:
            raw = conn.connection.dbapi_connection
            assert isinstance(raw, KeepPreparedConnection.connection_class())
            assert any("count(*) FROM wheel WHERE id >" in s for s in _prepared(conn))
            # a failed transaction's rollback keeps them too, and they still answer right
            with pytest.raises(Exception, match="division by zero"):
                conn.execute(text("SELECT 1 / 0"))
            conn.rollback()
            assert conn.execute(text(STMT), {"x": -1}).scalar() == 0
            assert any("count(*) FROM wheel WHERE id >" in s for s in _prepared(conn))
    finally:
        engine.dispose()


def test_without_it_psycopg_forgets_them_at_each_rollback(pg_url):
    # the reason for the class (and a check that psycopg still behaves as it documents: if a
    # release kept them by itself, the class could go)
    engine = make_engine(pg_url, keep_prepared=False, pool_size=1, max_overflow=0)
    try:
        for i in range(7):
            with engine.connect() as conn:
                conn.execute(text(STMT), {"x": -i}).scalar()
        with engine.connect() as conn:
            assert not isinstance(conn.connection.dbapi_connection,
                                  KeepPreparedConnection.connection_class())  # fmt: skip
            assert not any("count(*) FROM wheel WHERE id >" in s for s in _prepared(conn))
    finally:
        engine.dispose()


def test_an_upload_path_statement_is_prepared_after_a_few_uploads(pg_url, tmp_path):
    """The service's own statements reach the threshold: after six uploads on one
    connection, the upload's duplicate check is a prepared statement."""
    from fastapi.testclient import TestClient

    from app.core.config import Settings
    from app.main import create_app
    from app.services.keys import create_key
    from tests.app.helpers import form, profile_csv

    s = Settings(database_url=pg_url, data_dir=tmp_path / "data", shape_choice_interval_s=0,
                 forecast_on_upload=False)  # fmt: skip
    application = create_app(s)
    application.state.engine.pool._pool.maxsize = 1  # one connection: the uploads share it
    try:
        with TestClient(application) as c:
            with application.state.sessionmaker() as session:
                key = create_key(session, "uploader")
            for i in range(6):
                r = c.post("/api/v1/profiles",
                           files={"file": ("p.csv", profile_csv(20, 10.0, seed=100 + i))},
                           data=form(trainset="PREP-01", axle=1 + i % 4, mileage_km=1000 + i),
                           headers={"X-API-Key": key})  # fmt: skip
                assert r.status_code == 201, r.text
            with application.state.engine.connect() as conn:
                assert any("content_hash" in st for st in _prepared(conn))
    finally:
        from tests.app.conftest import _empty_tables

        _empty_tables(application.state.engine)
        application.state.engine.dispose()
