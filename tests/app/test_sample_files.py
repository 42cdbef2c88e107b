"""Samples as files (app.db.sample_files, app.services.samples): the file is written under its
content hash before the row, rows name it, reads fall back to in-row samples, the collector
removes orphans older than the grace period and nothing else, also while uploads run."""

from __future__ import annotations

import io
import os
import time
import uuid
from datetime import UTC, datetime

import numpy as np
import pytest
from sqlalchemy import func, select

from app.db import repositories as repo
from app.db import samples as codec
from app.db.models import AxleboxRecording, Profile
from app.db.sample_files import SampleStore, sample_key, store_for
from app.services import samples as collector
from app.services.ingest import UploadMeta, ingest_profile
from tests.app.helpers import form, profile_csv, recording_csv

URL = "/api/v1/profiles"
REC_URL = "/api/v1/axlebox-recordings"


def _up(client, auth, data: bytes, url=URL, **fields):
    return client.post(
        url, files={"file": ("m.csv", data)}, data=form(**fields), headers=auth("uploader")
    )


def _store(app) -> SampleStore:
    return store_for(app.state.settings)


def _row(app, model, rid):
    with app.state.sessionmaker() as s:
        row = s.get(model, rid)
        _ = row.samples  # the deferred column, before the session closes
        return row


def _keys(store: SampleStore) -> set[str]:
    return {f.key for f in store.files()}


def _age(store: SampleStore, key: str, seconds: float) -> None:
    """Make a local sample file *seconds* old."""
    t = time.time() - seconds
    os.utime(store.path(key), (t, t))


def _count(app, model) -> int:
    with app.state.sessionmaker() as s:
        return s.scalar(select(func.count()).select_from(model))


def test_profile_round_trip_through_its_file(client, auth, app, settings):
    raw = profile_csv(20, 12.5, seed=5)
    r = _up(client, auth, raw)
    assert r.status_code == 201, r.text
    row = _row(app, Profile, r.json()["id"])
    # the row names its file and holds no samples; the file's name is the content hash
    assert row.samples is None
    assert row.samples_uri == sample_key("profile", row.content_hash)
    assert row.samples_uri == f"profile/{row.content_hash[:2]}/{row.content_hash[2:4]}/" + (
        f"{row.content_hash}.wps1"
    )
    store = _store(app)
    # the default root: <data dir>/samples, a local directory
    assert store.local and store.root == str((settings.data_dir / "samples").resolve())
    assert os.path.isfile(os.path.join(store.root, row.samples_uri))
    # bit for bit: the file decodes to the parsed upload, and its arrays hash to its name
    expected = np.loadtxt(io.BytesIO(raw), delimiter=",", skiprows=1)
    arrays = codec.decode(store.get(row.samples_uri))
    assert arrays["position_mm"].tobytes() == expected[:, 0].astype("<f8").tobytes()
    assert arrays["radius_deviation_um"].tobytes() == expected[:, 1].astype("<f8").tobytes()
    assert codec.content_hash("profile", arrays) == row.content_hash
    prof = repo.profile_samples(row, store)
    assert np.array_equal(prof.radius_deviation_um, expected[:, 1])
    # the figures recompute from the file
    fig = client.get(f"{URL}/{row.id}/figures/order-spectrum", headers=auth("reader"))
    assert fig.status_code == 200, fig.text


def test_recording_round_trip_through_its_file(client, auth, app):
    r = _up(client, auth, recording_csv(7.0, seconds=4.0), url=REC_URL)
    assert r.status_code == 201, r.text
    row = _row(app, AxleboxRecording, r.json()["id"])
    assert row.samples is None and row.samples_uri == sample_key("axlebox", row.content_hash)
    rec = repo.recording_samples(row, _store(app))
    assert rec.n_samples == 8000 and rec.sample_rate_hz == pytest.approx(2000.0)
    # re-analysed from the file: the stored peak RMS again (RMS of a 7 g sine + 1 % noise)
    from wheelpoly_core.axlebox import analyze_recording

    again = analyze_recording(rec, radius_m=row.radius_m, unit="g").to_dict()
    assert again["moving_rms"]["p99_85"] == pytest.approx(row.rms_p99_85_g, rel=1e-12)
    assert row.rms_mean_g == pytest.approx(7.0, rel=0.02)
    fig = client.get(f"{REC_URL}/{row.id}/figures/moving-rms", headers=auth("reader"))
    assert fig.status_code == 200, fig.text


def test_duplicate_uploads_share_one_file(client, auth, app):
    raw = profile_csv(18, 9.0, seed=11)
    first = _up(client, auth, raw)
    again = _up(client, auth, raw)
    assert (first.status_code, again.status_code) == (201, 200)
    assert again.json()["id"] == first.json()["id"]
    assert _keys(_store(app)) == {_row(app, Profile, first.json()["id"]).samples_uri}
    # the same samples in another file format: same hash, same file
    text = raw.decode().replace(",", ";")
    third = client.post(
        URL, files={"file": ("p.txt", text.encode())}, data=form(), headers=auth("uploader")
    )
    assert third.status_code == 200, third.text
    assert len(_keys(_store(app))) == 1


def test_a_crash_between_file_and_row_leaves_only_an_orphan_that_is_collected(
    app, settings, monkeypatch
):
    """The process dies after the file is written, before the row commits (simulated by an
    exception in the transaction): no row, one orphan file; the collector removes it once it
    is past the grace period; the retried upload stores row and file again."""
    import app.services.ingest.storage as storage

    def die(*_a, **_k):
        raise RuntimeError("killed")

    monkeypatch.setattr(storage, "refresh_health", die)
    meta = UploadMeta("CR400-0101", 1, 1, "L", datetime(2026, 11, 2, 8, tzinfo=UTC), 1000.0)
    data = profile_csv(20, 10.0, seed=2)
    with app.state.sessionmaker() as s, pytest.raises(RuntimeError, match="killed"):
        ingest_profile(s, settings, data=data, meta=meta)
    store = _store(app)
    orphans = _keys(store)
    assert len(orphans) == 1 and _count(app, Profile) == 0
    (key,) = orphans
    # young: kept (an upload may be between its file and its commit)
    report = collector.collect_orphans(app.state.sessionmaker, settings)
    assert report.deleted == 0 and _keys(store) == orphans
    _age(store, key, settings.samples_gc_grace_s + 60)
    report = collector.collect_orphans(app.state.sessionmaker, settings)
    assert (report.files, report.old, report.named, report.deleted) == (1, 1, 0, 1)
    assert _keys(store) == set() and store.held() == []
    # the retry after the crash: row and file, readable
    monkeypatch.undo()
    with app.state.sessionmaker() as s:
        res = ingest_profile(s, settings, data=data, meta=meta)
    assert res.created and res.record.samples_uri == key and store.exists(key)
    assert repo.profile_samples(res.record, store).n_samples == 1024


def test_collector_leaves_live_files_alone(client, auth, app, settings):
    store = _store(app)
    live = _up(client, auth, profile_csv(20, 10.0, seed=1))
    rec = _up(client, auth, recording_csv(5.0, seconds=4.0), url=REC_URL)
    assert live.status_code == 201 and rec.status_code == 201
    live_key = _row(app, Profile, live.json()["id"]).samples_uri
    rec_key = _row(app, AxleboxRecording, rec.json()["id"]).samples_uri
    # a withdrawn record keeps its samples (and its file)
    withdrawn = _up(client, auth, profile_csv(20, 10.0, seed=9), mileage_km=12500.0)
    wkey = _row(app, Profile, withdrawn.json()["id"]).samples_uri
    d = client.delete(f"{URL}/{withdrawn.json()['id']}?reason=test", headers=auth("uploader"))
    assert d.status_code == 200, d.text
    old_orphan = sample_key("profile", "ab" * 32)
    young_orphan = sample_key("axlebox", "cd" * 32)
    store.put(old_orphan, codec.encode({"x": np.arange(3.0)}))
    store.put(young_orphan, codec.encode({"x": np.arange(4.0)}))
    for key in (live_key, rec_key, wkey, old_orphan):
        _age(store, key, 10 * settings.samples_gc_grace_s)
    report = collector.collect_orphans(app.state.sessionmaker, settings)
    assert (report.files, report.old, report.named, report.deleted) == (5, 4, 3, 1)
    assert _keys(store) == {live_key, rec_key, wkey, young_orphan}
    # the live records still read back
    assert repo.profile_samples(_row(app, Profile, live.json()["id"]), store).n_samples == 1024


def test_an_upload_committing_during_a_collection_keeps_its_file(
    client, auth, app, settings, monkeypatch
):
    """An old orphan (a crashed upload) is moved aside by the collector; the retried upload
    of the same samples commits before the collector's second look: the file stays."""
    store = _store(app)
    data = profile_csv(21, 8.0, seed=4)
    from wheelpoly_core.formats import read_profile

    prof = read_profile(data, fmt="csv")
    h = codec.content_hash(
        "profile",
        {"position_mm": prof.position_mm, "radius_deviation_um": prof.radius_deviation_um},
    )
    key = sample_key("profile", h)
    store.put(key, codec.encode({"position_mm": prof.position_mm,
                                 "radius_deviation_um": prof.radius_deviation_um}))  # fmt: skip
    _age(store, key, 10 * settings.samples_gc_grace_s)
    hold = SampleStore.hold
    seen = []

    def hold_then_upload(self, k):
        ok = hold(self, k)
        if k == key:  # between the collector's two phases: the upload runs and commits
            r = _up(client, auth, data)
            seen.append(r.status_code)
        return ok

    monkeypatch.setattr(SampleStore, "hold", hold_then_upload)
    report = collector.collect_orphans(app.state.sessionmaker, settings)
    assert seen == [201]
    assert report.deleted == 0 and report.restored == 1
    assert _keys(store) == {key} and store.held() == []
    with app.state.sessionmaker() as s:
        row = repo.get_by_hash(s, Profile, h)
        assert row.samples_uri == key
        assert repo.profile_samples(row, store).radius_deviation_um.tobytes() == (
            prof.radius_deviation_um.tobytes()
        )


def test_a_file_collected_between_write_and_commit_is_written_again(client, auth, app, monkeypatch):
    """The worst interleaving: a collector removes the upload's file after it was written and
    before the row commits (simulated inside the transaction); the upload's post-commit check
    writes it again from the blob it holds."""
    import app.services.ingest.storage as storage

    store = _store(app)
    health = storage.refresh_health
    removed = []

    def collect_meanwhile(session, wheel, settings):
        for f in store.files():
            os.remove(store.path(f.key))
            removed.append(f.key)
        return health(session, wheel, settings)

    monkeypatch.setattr(storage, "refresh_health", collect_meanwhile)
    r = _up(client, auth, profile_csv(20, 10.0, seed=6))
    assert r.status_code == 201, r.text
    row = _row(app, Profile, r.json()["id"])
    assert removed == [row.samples_uri]
    assert store.exists(row.samples_uri)
    assert repo.profile_samples(row, store).n_samples == 1024


def test_rows_with_samples_in_the_database_still_read(client, auth, app, settings):
    """Rows written with ``samples_storage = "database"`` (and before sample files) keep
    their samples in the row; with files switched on they still read, figures and forecasts
    included; new rows then go to files."""
    app.state.settings = settings.model_copy(update={"samples_storage": "database"})
    raw = profile_csv(20, 15.0, seed=8)
    r = _up(client, auth, raw)
    assert r.status_code == 201, r.text
    old = _row(app, Profile, r.json()["id"])
    assert old.samples is not None and old.samples_uri is None
    assert _keys(_store(app)) == set()
    app.state.settings = settings  # files from now on
    expected = np.loadtxt(io.BytesIO(raw), delimiter=",", skiprows=1)
    assert np.array_equal(repo.profile_samples(old, _store(app)).radius_deviation_um,
                          expected[:, 1])  # fmt: skip
    fig = client.get(f"{URL}/{old.id}/figures/polar", headers=auth("reader"))
    assert fig.status_code == 200, fig.text
    new = _up(client, auth, profile_csv(20, 15.5, seed=8), mileage_km=12600.0)
    assert new.status_code == 201, new.text
    assert _row(app, Profile, new.json()["id"]).samples_uri is not None


def test_a_store_that_cannot_write_is_a_503_and_nothing_is_stored(client, auth, app, monkeypatch):
    def broken(self, key, blob):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(SampleStore, "put", broken)
    r = _up(client, auth, profile_csv(20, 10.0, seed=12))
    assert r.status_code == 503, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["errors"][0]["field"] == "samples"
    assert _count(app, Profile) == 0


def test_sample_key_refuses_what_is_not_a_hash():
    with pytest.raises(ValueError, match="content_hash"):
        sample_key("profile", "../../etc/passwd")
    with pytest.raises(ValueError, match="kind"):
        sample_key("other", "ab" * 32)


class TestMemoryURL:
    """Any fsspec URL: ``memory://`` (process-local) as the stand-in for an object store."""

    @pytest.fixture
    def settings(self, db_url, tmp_path):
        from app.core.config import Settings

        return Settings(database_url=db_url, data_dir=tmp_path / "data",
                        samples_url=f"memory://wheelpoly-test-{uuid.uuid4().hex}")  # fmt: skip

    def test_uploads_reads_and_collection_on_memory(self, client, auth, app, settings):
        store = _store(app)
        assert not store.local and store.url.startswith("memory://")
        r = _up(client, auth, profile_csv(20, 10.0, seed=3))
        assert r.status_code == 201, r.text
        row = _row(app, Profile, r.json()["id"])
        assert store.exists(row.samples_uri)
        assert not os.path.exists(settings.data_dir / "samples")  # nothing on the disk
        assert repo.profile_samples(row, store).n_samples == 1024
        fig = client.get(f"{URL}/{row.id}/figures/order-spectrum", headers=auth("reader"))
        assert fig.status_code == 200, fig.text
        orphan = sample_key("profile", "ef" * 32)
        store.put(orphan, codec.encode({"x": np.arange(2.0)}))
        assert _keys(store) == {row.samples_uri, orphan}
        report = collector.collect_orphans(app.state.sessionmaker, settings, grace_s=0)
        assert (report.named, report.deleted) == (1, 1)
        assert _keys(store) == {row.samples_uri}


def _in_row_uploads(client, auth, app, settings, n: int) -> list[int]:
    app.state.settings = settings.model_copy(update={"samples_storage": "database"})
    ids = []
    for i in range(n):
        r = _up(client, auth, profile_csv(20, 12.0 + i, seed=30 + i), mileage_km=12000.0 + 500 * i)
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    r = _up(client, auth, recording_csv(seed=5), url=REC_URL)
    assert r.status_code == 201, r.text
    app.state.settings = settings
    return ids


def test_migration_moves_every_in_row_sample_to_its_file(client, auth, app, settings):
    """Rows uploaded with samples in the database (issue 17, item 5: the upgrade of an
    existing fleet): after the migration every row names its file, holds no samples, and
    reads the same arrays and figures as before; a second run has nothing to do."""
    ids = _in_row_uploads(client, auth, app, settings, 3)
    before = {i: _row(app, Profile, i).samples for i in ids}
    fig0 = client.get(f"{URL}/{ids[0]}/figures/order-spectrum", headers=auth("reader")).json()
    seen = []
    report = collector.migrate_to_files(app.state.sessionmaker, settings, batch=2,
                                        progress=lambda n, t: seen.append((n, t)))  # fmt: skip
    assert (report.rows, report.moved, report.skipped, report.remaining) == (4, 4, 0, 0)
    assert seen[-1] == (4, 4) and len(seen) == 3  # profiles in 2 batches, the recording in 1
    store = _store(app)
    for i in ids:
        row = _row(app, Profile, i)
        assert row.samples is None and row.samples_uri == sample_key("profile", row.content_hash)
        assert store.get(row.samples_uri) == before[i]
    with app.state.sessionmaker() as s:
        rec = s.scalars(select(AxleboxRecording)).one()
        assert rec.samples is None and store.exists(rec.samples_uri)
    fig1 = client.get(f"{URL}/{ids[0]}/figures/order-spectrum", headers=auth("reader")).json()
    assert fig1 == fig0
    again = collector.migrate_to_files(app.state.sessionmaker, settings)
    assert (again.rows, again.moved) == (0, 0)
    assert collector.collect_orphans(app.state.sessionmaker, settings, grace_s=0).deleted == 0


def test_a_migration_that_dies_leaves_no_row_without_samples(client, auth, app, settings,
                                                             monkeypatch):  # fmt: skip
    """The store fails on the third file: the first batch (two rows) has moved, the rest is
    still in the row; nothing is lost, and a second run finishes the job."""
    ids = _in_row_uploads(client, auth, app, settings, 3)
    real_put = SampleStore.put
    calls = []

    def failing(self, key, blob):
        calls.append(key)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real_put(self, key, blob)

    monkeypatch.setattr(SampleStore, "put", failing)
    with pytest.raises(OSError, match="No space"):
        collector.migrate_to_files(app.state.sessionmaker, settings, batch=2)
    monkeypatch.setattr(SampleStore, "put", real_put)
    store = _store(app)
    states = []
    for i in ids:
        row = _row(app, Profile, i)
        states.append(row.samples_uri is not None)
        assert (row.samples is not None) != (row.samples_uri is not None)  # exactly one place
        if row.samples_uri:
            assert store.exists(row.samples_uri)
    assert states == [True, True, False]
    report = collector.migrate_to_files(app.state.sessionmaker, settings)
    assert (report.rows, report.moved, report.remaining) == (2, 2, 0)  # the profile + recording


def test_a_row_changed_during_the_migration_is_left_alone(client, auth, app, settings,
                                                          monkeypatch):  # fmt: skip
    """Compare-and-set: a row another run moved between this run's read and its update is
    not written again (counted as skipped)."""
    ids = _in_row_uploads(client, auth, app, settings, 1)
    real_put = SampleStore.put

    def racing(self, key, blob):  # another migration takes the rows while this one writes
        monkeypatch.setattr(SampleStore, "put", real_put)
        collector.migrate_to_files(app.state.sessionmaker, settings)
        return real_put(self, key, blob)

    monkeypatch.setattr(SampleStore, "put", racing)
    report = collector.migrate_to_files(app.state.sessionmaker, settings)
    assert (report.rows, report.moved, report.skipped, report.remaining) == (2, 0, 1, 0)
    assert _row(app, Profile, ids[0]).samples_uri is not None
