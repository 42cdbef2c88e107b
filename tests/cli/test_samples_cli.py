"""``wheelpoly samples collect``: removes the orphan sample files past the grace period, keeps
the files rows name and the young ones, prints the counts as JSON; bad options refused."""

from __future__ import annotations

import json
import os
import time
from datetime import UTC, datetime

import numpy as np
from typer.testing import CliRunner

from app.cli import cli
from app.core.config import Settings
from app.db import samples as codec
from app.db.migrate import upgrade
from app.db.sample_files import sample_key, store_for
from app.db.session import make_engine, make_sessionmaker
from app.services.ingest import UploadMeta, ingest_profile
from tests.app.helpers import profile_csv


def test_collect_removes_old_orphans_only(tmp_path):
    db = tmp_path / "wheelpoly.db"
    url = f"sqlite:///{db}"
    upgrade(url)
    settings = Settings(data_dir=tmp_path, database_url=url, forecast_on_upload=False)
    engine = make_engine(url)
    with make_sessionmaker(engine)() as s:
        meta = UploadMeta("CR400-0101", 1, 1, "L", datetime(2026, 11, 2, 8, tzinfo=UTC), 1e3)
        live = ingest_profile(s, settings, data=profile_csv(20, 10.0, seed=1), meta=meta)
    engine.dispose()
    store = store_for(settings)
    old, young = sample_key("profile", "1" * 64), sample_key("profile", "2" * 64)
    for key in (old, young):
        store.put(key, codec.encode({"x": np.arange(3.0)}))
    t = time.time() - 7200
    for key in (old, live.record.samples_uri):
        os.utime(store.path(key), (t, t))
    r = CliRunner().invoke(cli, ["samples", "collect", "--database-url", url,
                                 "--data-dir", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 0, r.output
    report = json.loads(r.stdout.strip().splitlines()[-1])
    assert (report["files"], report["old"], report["named"], report["deleted"]) == (3, 2, 1, 1)
    assert {f.key for f in store.files()} == {live.record.samples_uri, young}
    # --grace-s 0: the young orphan too; the named file stays
    r = CliRunner().invoke(cli, ["samples", "collect", "--grace-s", "0", "--database-url", url,
                                 "--data-dir", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 0 and json.loads(r.stdout.strip().splitlines()[-1])["deleted"] == 1
    assert {f.key for f in store.files()} == {live.record.samples_uri}


def test_collect_refuses_a_negative_grace(tmp_path):
    r = CliRunner().invoke(cli, ["samples", "collect", "--grace-s", "-1", "--data-dir",
                                 str(tmp_path)])  # fmt: skip
    assert r.exit_code == 2
    assert "--grace-s" in r.output


def _db_with_in_row_samples(tmp_path, n: int):
    """A SQLite database with *n* profiles uploaded with ``samples_storage = "database"``."""
    url = f"sqlite:///{tmp_path / 'wheelpoly.db'}"
    upgrade(url)
    settings = Settings(data_dir=tmp_path, database_url=url, forecast_on_upload=False,
                        samples_storage="database")  # fmt: skip
    engine = make_engine(url)
    blobs = {}
    with make_sessionmaker(engine)() as s:
        for i in range(n):
            meta = UploadMeta("CR400-0101", 1, 1, "L",
                              datetime(2026, 11, 2 + i, 8, tzinfo=UTC), 1e3 + 1e3 * i)  # fmt: skip
            rec = ingest_profile(s, settings, data=profile_csv(20, 10.0 + i, seed=i), meta=meta)
            blobs[rec.record.content_hash] = rec.record.samples
    engine.dispose()
    return url, blobs


def test_migrate_moves_in_row_samples_to_files_and_is_resumable(tmp_path):
    url, blobs = _db_with_in_row_samples(tmp_path, 3)
    args = ["--database-url", url, "--data-dir", str(tmp_path)]
    r = CliRunner().invoke(cli, ["samples", "migrate", "--dry-run", *args])
    assert r.exit_code == 0, r.output
    dry = json.loads(r.stdout.strip().splitlines()[-1])
    assert (dry["rows"], dry["moved"], dry["remaining"], dry["dry_run"]) == (3, 0, 3, True)
    assert dry["bytes_moved"] == sum(len(b) for b in blobs.values())  # would move
    store = store_for(Settings(data_dir=tmp_path, database_url=url))
    assert list(store.files()) == []  # the dry run wrote nothing
    r = CliRunner().invoke(cli, ["samples", "migrate", "--batch", "2", *args])
    assert r.exit_code == 0, r.output
    report = json.loads(r.stdout.strip().splitlines()[-1])
    assert (report["rows"], report["moved"], report["skipped"], report["remaining"]) == (3, 3, 0, 0)
    for h, blob in blobs.items():  # each file holds exactly the bytes the row held
        assert store.get(sample_key("profile", h)) == blob
    r = CliRunner().invoke(cli, ["samples", "migrate", *args])  # again: nothing left to move
    assert json.loads(r.stdout.strip().splitlines()[-1])["moved"] == 0


def test_migrate_refuses_a_bad_batch(tmp_path):
    r = CliRunner().invoke(cli, ["samples", "migrate", "--batch", "0", "--data-dir",
                                 str(tmp_path)])  # fmt: skip
    assert r.exit_code == 2
    assert "--batch" in r.output


def test_migrate_names_a_database_without_tables_and_a_store_that_cannot_write(tmp_path):
    empty = f"sqlite:///{tmp_path / 'empty.db'}"
    r = CliRunner().invoke(cli, ["samples", "migrate", "--database-url", empty, "--data-dir",
                                 str(tmp_path)])  # fmt: skip
    assert r.exit_code == 2 and "no wheelpoly tables" in r.stderr and "db upgrade" in r.stderr
    url, _ = _db_with_in_row_samples(tmp_path, 1)
    blocked = tmp_path / "not-a-directory"
    blocked.write_text("a file where the sample root should be")
    env = {"WHEELPOLY_SAMPLES_URL": str(blocked)}
    r = CliRunner().invoke(cli, ["samples", "migrate", "--database-url", url, "--data-dir",
                                 str(tmp_path)], env=env)  # fmt: skip
    assert (
        r.exit_code == 2 and "WHEELPOLY_SAMPLES_URL" in r.stderr and "nothing was lost" in r.stderr
    )
    assert len(r.stderr.strip().splitlines()) == 1
    r = CliRunner().invoke(cli, ["samples", "migrate", "--dry-run", "--database-url", url,
                                 "--data-dir", str(tmp_path)])  # fmt: skip
    assert json.loads(r.stdout.strip().splitlines()[-1])["remaining"] == 1  # still in its row
