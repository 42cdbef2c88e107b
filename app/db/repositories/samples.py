"""Where a record's samples are: in its row (``samples``, the layout before sample files and
``samples_storage = "database"``) or in a sample file named by ``samples_uri``
(:mod:`app.db.sample_files`); and which sample files rows name (the orphan collector)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from app.db import samples as sample_codec
from app.db.models import AxleboxRecording, Profile

__all__ = [
    "count_in_row_samples",
    "in_row_samples",
    "move_samples_to_file",
    "named_sample_keys",
    "stored_arrays",
    "stored_blob",
]

#: how many keys one ``IN (...)`` query checks
_CHUNK = 500


def stored_blob(record, store=None) -> bytes:
    """The sample blob of a profile or recording row: from its file when the row names one
    (*store* is the :class:`~app.db.sample_files.SampleStore` of the settings), else from the
    row's own ``samples`` column (rows written before sample files)."""
    uri = record.samples_uri
    if uri:
        if store is None:
            raise ValueError(
                f"{type(record).__name__} {record.id}: its samples are in the file {uri}; "
                "pass the sample store"
            )
        return store.get(uri)
    if record.samples is None:
        raise ValueError(f"{type(record).__name__} {record.id}: no samples stored")
    return record.samples


def stored_arrays(record, store=None) -> dict[str, np.ndarray]:
    """The named sample arrays of a profile or recording row (see :func:`stored_blob`)."""
    return sample_codec.decode(stored_blob(record, store))


def named_sample_keys(session: Session, keys: Iterable[str]) -> set[str]:
    """Which of the sample-file *keys* (``<kind>/../<hash>.wps1``) a profile or recording
    row names in ``samples_uri`` (withdrawn rows included: they keep their samples). Looked
    up by content hash (the file's name; unique and indexed per table), then compared."""
    by_model: dict[type, dict[str, str]] = {Profile: {}, AxleboxRecording: {}}
    for key in dict.fromkeys(keys):
        kind, _, name = key.partition("/")
        model = {"profile": Profile, "axlebox": AxleboxRecording}.get(kind)
        if model is None:
            continue
        h = name.rsplit("/", 1)[-1].split(".", 1)[0]
        by_model[model][h] = key
    out: set[str] = set()
    for model, keyed in by_model.items():
        hashes = list(keyed)
        for i in range(0, len(hashes), _CHUNK):
            chunk = hashes[i : i + _CHUNK]
            rows = session.execute(
                select(model.content_hash, model.samples_uri).where(model.content_hash.in_(chunk))
            )
            out.update(uri for h, uri in rows if uri is not None and uri == keyed.get(h))
    return out


def in_row_samples(session: Session, model, after_id: int, limit: int) -> list[tuple]:
    """``(id, content_hash, samples)`` of up to *limit* rows of *model* (``Profile`` or
    ``AxleboxRecording``) with id > *after_id* whose samples are still in the row, by id."""
    rows = session.execute(
        select(model.id, model.content_hash, model.samples)
        .where(model.id > after_id, model.samples_uri.is_(None), model.samples.is_not(None))
        .order_by(model.id)
        .limit(limit)
    )
    return [tuple(r) for r in rows]


def count_in_row_samples(session: Session, model) -> int:
    """How many rows of *model* still hold their samples in the row."""
    return int(
        session.scalar(
            select(func.count())
            .select_from(model)
            .where(model.samples_uri.is_(None), model.samples.is_not(None))
        )
        or 0
    )


def move_samples_to_file(session: Session, model, record_id: int, key: str) -> bool:
    """Name the sample file *key* in row *record_id* and drop its in-row samples — only if the
    row still holds them (compare-and-set: a concurrent migration or correction is not
    overwritten). True when this call moved them."""
    done = session.execute(
        update(model)
        .where(model.id == record_id, model.samples_uri.is_(None), model.samples.is_not(None))
        .values(samples=None, samples_uri=key)
        .execution_options(synchronize_session=False)
    )
    return done.rowcount == 1
