"""The orphan collector of sample files (:mod:`app.db.sample_files`).

An upload writes its sample file before its row's transaction; a crash, a refusal inside the
transaction (the mileage check) or a lost hash race leaves a file no row names. The collector
removes such files once they are older than ``samples_gc_grace_s``, in two phases so that an
upload committing meanwhile keeps its file:

1. list the files older than the grace period; ask the database which of them rows name;
2. for each one not named whose age still exceeds the grace period (looked at again: an
   identical upload may have just refreshed it), move it into the holding area;
3. ask the database again, in a new transaction (it sees every commit before it): a file a
   row now names is moved back, the others are deleted.

Why no committed row loses its file: an upload writes (or rewrites) its file, commits its
row, then checks the file is still there (``SampleStore.ensure``, which writes it again from
the blob it still holds). If the row commits before 3, step 3 sees it and moves the file back.
If it commits after 3, its post-commit check comes after 3 too: a file written before the
age check of 2 was too young to be moved, one written after the move of 2 is untouched (3
deletes only the moved copy), and one written between the two was moved and deleted — the
post-commit check writes it again. A reader meanwhile finds a moved file in the holding area.
Files left in the holding area by a collector that died
between its phases are checked again by the next run.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

from sqlalchemy.orm import Session, sessionmaker

from app.core.config import Settings
from app.core.periodic import PeriodicTask
from app.db import repositories as repo
from app.db.sample_files import SampleStore, sample_key, store_for
from app.db.session import writing

__all__ = ["CollectReport", "MigrateReport", "SampleCollector", "collect_orphans",
           "migrate_to_files"]  # fmt: skip

log = logging.getLogger("wheelpoly")


@dataclass(frozen=True)
class CollectReport:
    """What one collection saw and did (counts of files)."""

    files: int  #: sample files under the root
    old: int  #: of those, older than the grace period
    named: int  #: old files a row names (kept)
    deleted: int  #: orphans removed
    restored: int  #: moved aside, then named by a row committed meanwhile: moved back
    temporary: int  #: temporary files of writes that died, removed

    def to_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def _named(factory: sessionmaker[Session], keys: list[str]) -> set[str]:
    if not keys:
        return set()
    with factory() as session:
        try:
            return repo.named_sample_keys(session, keys)
        finally:
            session.rollback()


def collect_orphans(
    factory: sessionmaker[Session],
    settings: Settings,
    *,
    grace_s: float | None = None,
    store: SampleStore | None = None,
) -> CollectReport:
    """Remove the sample files no row names that are older than *grace_s* (default
    ``settings.samples_gc_grace_s``); see the module docstring for why it is safe while
    uploads run."""
    store = store or store_for(settings)
    grace = settings.samples_gc_grace_s if grace_s is None else float(grace_s)
    t0 = time.time()
    listed = list(store.files())
    old = [f.key for f in listed if t0 - f.mtime_s > grace]
    named = _named(factory, old)
    held: list[str] = []
    for key in old:
        if key in named:
            continue
        m = store.mtime(key)
        if m is None or time.time() - m <= grace:  # gone, or refreshed by an upload
            continue
        if store.hold(key):
            held.append(key)
    leftovers = [k for k in store.held() if k not in set(held)]
    held += leftovers
    now_named = _named(factory, held)
    deleted = restored = 0
    for key in held:
        if key in now_named:
            store.release(key)
            restored += 1
        else:
            store.drop_held(key)
            deleted += 1
    temporary = 0
    for path in store.temporary_files(older_than_s=grace):
        try:
            store.fs.rm_file(path)
            temporary += 1
        except FileNotFoundError:
            pass
    report = CollectReport(len(listed), len(old), len(named), deleted, restored, temporary)
    if deleted or restored or temporary:
        log.info("sample files collected: %s", report.to_dict())
    return report


class SampleCollector(PeriodicTask):
    """Runs :func:`collect_orphans` every ``samples_gc_interval_s`` in a daemon thread (the
    first run one interval after the start; several processes may run it at once: a file
    another collector moved first is skipped)."""

    name = "sample-collector"
    failure = "sample file collection failed"

    def __init__(self, factory: sessionmaker[Session], settings: Settings):
        super().__init__(log)
        self.factory = factory
        self.settings = settings

    def interval_s(self) -> float:
        return self.settings.samples_gc_interval_s

    def run_once(self):
        return collect_orphans(self.factory, self.settings)


@dataclass(frozen=True)
class MigrateReport:
    """What one migration of in-row samples to sample files did."""

    rows: int  #: rows that held their samples in the row when the migration started
    moved: int  #: rows that now name their file instead
    bytes_moved: int  #: sample bytes taken out of the database
    skipped: int  #: rows changed meanwhile by someone else (left as they were)
    remaining: int  #: rows still holding their samples in the row afterwards
    dry_run: bool

    def to_dict(self) -> dict[str, int | bool]:
        return dict(self.__dict__)


def migrate_to_files(
    factory: sessionmaker[Session],
    settings: Settings,
    *,
    batch: int = 200,
    dry_run: bool = False,
    store: SampleStore | None = None,
    progress=None,
) -> MigrateReport:
    """Move the samples of rows written with ``samples_storage = "database"`` (or before
    sample files existed) into sample files under ``settings.samples_url`` (issue 17, item 5).

    Per row, with the upload's guarantees (module :mod:`app.db.sample_files`): the file is
    written under the row's content hash and read back (the bytes must be equal) *before*
    the row's transaction names it and drops the in-row copy — so no row is ever without its
    samples; a crash in between leaves at most an orphan file, which the collector removes
    (or the next run names: the key is the same). The row update is a compare-and-set on
    "still in the row", so a concurrent run, or a correction, is never overwritten.
    Resumable: a new run picks up the rows still in the row. ``progress(done, total)`` is
    called after every batch. *dry_run* counts what would move and touches nothing."""
    from app.db.models import AxleboxRecording, Profile

    if batch < 1:
        raise ValueError(f"batch: {batch} must be at least 1")
    store = store or store_for(settings)
    models = ((Profile, "profile"), (AxleboxRecording, "axlebox"))
    with factory() as session:
        totals = {kind: repo.count_in_row_samples(session, m) for m, kind in models}
        session.rollback()
    total = sum(totals.values())
    moved = skipped = nbytes = done = 0
    if dry_run:
        with factory() as session:
            for model, _kind in models:
                after = 0
                while rows := repo.in_row_samples(session, model, after, batch):
                    nbytes += sum(len(b) for _, _, b in rows)
                    after = rows[-1][0]
            session.rollback()
        return MigrateReport(total, 0, nbytes, 0, total, True)
    for model, kind in models:
        after = 0
        while True:
            with factory() as session:
                rows = repo.in_row_samples(session, model, after, batch)
                session.rollback()
            if not rows:
                break
            after = rows[-1][0]
            written = []
            for rid, content_hash, blob in rows:
                key = sample_key(kind, content_hash)
                store.put(key, blob)
                if store.get(key) != blob:
                    raise OSError(f"sample file {key} reads back other bytes than were written")
                written.append((rid, key, blob))
            with factory() as session, writing(session):
                ok = [w for w in written if repo.move_samples_to_file(session, model, w[0], w[1])]
                session.commit()
            for _rid, key, blob in ok:  # as an upload does after its commit
                store.ensure(key, blob)
            moved += len(ok)
            skipped += len(written) - len(ok)
            nbytes += sum(len(b) for _, _, b in ok)
            done += len(rows)
            if progress is not None:
                progress(done, total)
    with factory() as session:
        remaining = sum(repo.count_in_row_samples(session, m) for m, _ in models)
        session.rollback()
    report = MigrateReport(total, moved, nbytes, skipped, remaining, False)
    log.info("in-row samples moved to files: %s", report.to_dict())
    return report
