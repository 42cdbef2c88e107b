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


def test_0009_backfills_the_order_amplitudes_parsing_gives(empty_url, tmp_path):
    """Profiles stored at 0008 (real uploads and odd analyses) get, from 0009's backfill, the
    column the service writes, whose bands read as their JSON; again in batches of 2."""
    from datetime import UTC, datetime

    from alembic import command
    from sqlalchemy import select, update

    from app.core.config import Settings
    from app.db import order_amplitudes as oa
    from app.db.migrate import alembic_config
    from app.db.models import Profile
    from app.db.session import make_sessionmaker
    from app.services.ingest import UploadMeta, ingest_profile
    from tests.app.helpers import profile_csv
    from tests.app.test_order_amplitudes import (
        NOT_REPRESENTED,
        ODD,
        _bands,
        _json_reading,
        _migration,
        _same,
    )

    upgrade(empty_url)
    engine = make_engine(empty_url)
    factory = make_sessionmaker(engine)
    s = Settings(database_url=empty_url, data_dir=tmp_path / "data", forecast_on_upload=False)
    docs = ODD | NOT_REPRESENTED
    if engine.dialect.name == "postgresql":  # its json type refuses NaN (never stored)
        docs = {k: v for k, v in docs.items() if k != "nan, inf"}
    try:
        for i in range(3):
            with factory() as session:
                meta = UploadMeta("QM-1", 1, 1, "L", datetime(2026, 11, 1 + i, tzinfo=UTC),
                                  1_000.0 * i)  # fmt: skip
                ingest_profile(session, s, data=profile_csv(20, 5.0 + i, seed=i), meta=meta)
        with factory() as session:
            p0 = session.scalars(select(Profile)).first()
            for i, doc in enumerate(docs.values()):
                session.add(Profile(wheel_id=p0.wheel_id, measured_at=p0.measured_at,
                                    mileage_km=5_000.0 + i, source_format="csv", spacing_mm=1.0,
                                    n_samples=1, radius_m=0.43, content_hash=f"odd{i}",
                                    analysis=doc))  # fmt: skip
            session.commit()
        cfg = alembic_config(empty_url)
        command.downgrade(cfg, "0008_no_alarm_reach")
        cols = {c["name"] for c in inspect(engine).get_columns("profile")}
        assert "order_amplitudes_um" not in cols
        upgrade(empty_url)
        assert current_revision(engine) == head_revision()

        def stored():
            with factory() as session:
                rows = session.execute(
                    select(Profile.id, Profile.analysis, Profile.order_amplitudes_um).order_by(
                        Profile.id
                    )
                ).all()
            return [(i, a, None if b is None else bytes(b)) for i, a, b in rows]

        first = stored()
        assert len(first) == 3 + len(docs)
        n_null = 0
        for _, doc, blob in first:
            assert blob == oa.encode(doc)  # what the upload path writes
            n_null += blob is None
            if blob is not None:
                for band in [*_bands(8), (10, 30), (1, 40), (35, 45)]:
                    assert _same(oa.band(blob, band), _json_reading(doc, band)), (doc, band)
        assert n_null == len(NOT_REPRESENTED)
        with factory() as session:
            session.execute(update(Profile).values(order_amplitudes_um=None))
            session.commit()
        with engine.begin() as conn:
            assert _migration().backfill(conn, batch=2) == len(first)
            assert _migration().backfill(conn, batch=2) == n_null  # only the NULL ones again
        assert stored() == first
    finally:
        engine.dispose()


def test_0010_compresses_new_documents_with_lz4_on_postgresql(empty_url):
    """0010: the large JSON documents are compressed with lz4 where PostgreSQL has it (each
    value records its method: pg_column_compression); pglz again after the downgrade; a
    no-op on SQLite."""
    from alembic import command

    from app.db.migrate import alembic_config

    upgrade(empty_url)
    engine = make_engine(empty_url)
    try:
        if engine.dialect.name != "postgresql":
            assert current_revision(engine) == head_revision()  # nothing else to see
            return
        with engine.connect() as conn:
            has_lz4 = "lz4" in conn.execute(text(
                "SELECT enumvals FROM pg_settings WHERE name = 'default_toast_compression'"
            )).scalar()  # fmt: skip
            if not has_lz4:
                pytest.skip("this PostgreSQL has no lz4")
            methods = dict(conn.execute(text(
                "SELECT attrelid::regclass::text || '.' || attname, attcompression FROM "
                "pg_attribute WHERE attname IN ('result', 'analysis') AND attrelid IN "
                "('wheel_forecast'::regclass, 'profile'::regclass, "
                "'axlebox_recording'::regclass)"
            )).all())  # fmt: skip
            assert methods == {"wheel_forecast.result": "l", "profile.analysis": "l",
                               "axlebox_recording.analysis": "l"}  # fmt: skip
            # a value above the TOAST threshold, written now, is stored with lz4 and reads back
            doc = '{"a": [' + ", ".join(f"{i * 0.37:.6f}" for i in range(3000)) + "]}"
            wid = conn.execute(text(
                "INSERT INTO wheel (key, trainset, car, axle, side, created_at) VALUES "
                "('T/1/1/L', 'T', 1, 1, 'L', now()) RETURNING id"
            )).scalar()  # fmt: skip
            conn.execute(text(
                "INSERT INTO wheel_forecast (wheel_id, trainset, mode, result, updated_at) "
                "VALUES (:w, 'T', 'screening', CAST(:d AS json), now())"
            ), {"w": wid, "d": doc})  # fmt: skip
            got = conn.execute(text(
                "SELECT pg_column_compression(result), result::text FROM wheel_forecast"
            ))  # fmt: skip
            method, back = got.one()
            assert method == "lz4" and back == doc
            conn.rollback()
        command.downgrade(alembic_config(empty_url), "0009_order_amplitudes")
        with engine.connect() as conn:
            again = conn.execute(text(
                "SELECT attcompression FROM pg_attribute WHERE attname = 'result' AND "
                "attrelid = 'wheel_forecast'::regclass"
            )).scalar()  # fmt: skip
            assert again == "p"
    finally:
        engine.dispose()
