"""Migrations: upgrade from empty, models match migrations (autogenerate finds no diff),
every constraint named, downgrade and upgrade again. On SQLite and on PostgreSQL."""

from __future__ import annotations

import os
import uuid

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import create_engine, inspect, text
from sqlalchemy.engine import make_url

from app.db.base import Base
from app.db.migrate import current_revision, head_revision, upgrade
from app.db.session import make_engine


@pytest.fixture
def empty_url(tmp_path):
    """A database with nothing in it (new SQLite file, or a new PostgreSQL schema)."""
    pg = os.environ.get("WHEELPOLY_TEST_DATABASE_URL")
    if not pg:
        yield f"sqlite:///{tmp_path / 'empty.db'}"
        return
    schema = f"wp_mig_{uuid.uuid4().hex[:12]}"
    admin = create_engine(pg, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(text(f'CREATE SCHEMA "{schema}"'))
    url = make_url(pg).update_query_dict({"options": f"-csearch_path={schema}"})
    try:
        yield url.render_as_string(hide_password=False)
    finally:
        with admin.connect() as c:
            c.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


def test_upgrade_from_empty_and_models_match(empty_url):
    engine = make_engine(empty_url)
    try:
        assert inspect(engine).get_table_names() == []
        upgrade(empty_url)
        assert current_revision(engine) == head_revision()
        tables = set(inspect(engine).get_table_names())
        assert set(Base.metadata.tables) <= tables
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            diff = compare_metadata(ctx, Base.metadata)
        assert diff == [], diff
    finally:
        engine.dispose()


def test_downgrade_to_base_and_up_again(empty_url):
    from alembic import command

    from app.db.migrate import alembic_config

    upgrade(empty_url)
    command.downgrade(alembic_config(empty_url), "base")
    engine = make_engine(empty_url)
    try:
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
        upgrade(empty_url)
        assert current_revision(engine) == head_revision()
    finally:
        engine.dispose()


def test_every_constraint_and_index_is_named():
    for table in Base.metadata.tables.values():
        for c in table.constraints:
            assert c.name, (table.name, c)
        for ix in table.indexes:
            assert ix.name, (table.name, ix)


def test_sqlite_connection_settings(tmp_path):
    engine = make_engine(f"sqlite:///{tmp_path / 'p.db'}")
    try:
        with engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 30000
    finally:
        engine.dispose()
    with pytest.raises(ValueError, match="per connection"):
        make_engine("sqlite://")


def test_utc_roundtrip(app):
    from datetime import datetime, timedelta, timezone

    from app.db.models import Wheel

    local = datetime(2026, 12, 1, 8, 0, tzinfo=timezone(timedelta(hours=8)))
    with app.state.sessionmaker() as s:
        w = Wheel(key="T/1/1/L", trainset="T", car=1, axle=1, side="L", created_at=local)
        s.add(w)
        s.commit()
        wid = w.id
    with app.state.sessionmaker() as s:
        got = s.get(Wheel, wid).created_at
    assert got == local and got.utcoffset() == timedelta(0)
    assert got.hour == 0
    with app.state.sessionmaker() as s:
        s.add(Wheel(key="T/1/2/L", trainset="T", car=1, axle=2, side="L",
                    created_at=datetime(2026, 1, 1)))  # fmt: skip
        with pytest.raises(Exception, match="naive"):
            s.commit()
