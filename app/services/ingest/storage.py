"""Storing an assessed upload: the row's fields from the core's typed result, and the one
write transaction (the wheel created on first sight and locked on PostgreSQL, the mileage
plausibility beside its neighbours, the record, the forecast and health refresh, commit). A
concurrent identical upload loses the race on the unique hash constraint and returns the
winner's record."""

from __future__ import annotations

import json
import logging
import math
from datetime import UTC, datetime
from typing import Any

import numpy as np
import orjson
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value

from app.core.config import Settings
from app.core.errors import TYPE_BASE, Problem, field_error
from app.db import order_amplitudes
from app.db import repositories as repo
from app.db import samples as codec
from app.db.json_codec import Encoded
from app.db.models import Profile, Wheel
from app.db.sample_files import sample_key, store_for
from app.db.session import writing
from app.services.forecasts import refresh_forecast
from app.services.health import refresh_health
from app.services.ingest.types import IngestResult, UploadMeta
from app.services.ingest.validation import check_mileage, existing_duplicate

log = logging.getLogger("wheelpoly")

__all__ = [
    "json_document",
    "json_ready",
    "jsonable",
    "profile_fields",
    "recording_fields",
    "write_new",
]


def _finite_or_none(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _str_or_none(x) -> str | None:
    return None if x is None else str(x)[:120]


def json_ready(obj):
    """*obj* itself when it is already strict JSON (the usual case: one fast C-encoder
    pass), else :func:`jsonable` of it."""
    try:
        json.dumps(obj, allow_nan=False)
    except (TypeError, ValueError):
        return jsonable(obj)
    return obj


def jsonable(obj):
    """Plain JSON types (numpy scalars/arrays → Python, non-finite floats → None)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, datetime):
        return obj.isoformat()
    if obj is None or isinstance(obj, str | int | float | bool):
        return obj
    return str(obj)


#: orjson refuses (TypeError) what the standard encoder would refuse too: datetimes,
#: dataclasses and subclasses of str/int/dict/list go to ``default`` (none: refused)
_STRICT = orjson.OPT_PASSTHROUGH_DATETIME | orjson.OPT_PASSTHROUGH_DATACLASS
_STRICT |= orjson.OPT_PASSTHROUGH_SUBCLASS


def json_document(obj) -> tuple[Any, Any]:
    """``(column value, document)`` of a JSON column: *obj* encoded once (orjson, ≈ 20× the
    standard encoder on a 10 kB analysis) when it holds plain JSON types only, written as it
    is (:class:`~app.db.json_codec.Encoded`), with the document as stored (the text parsed
    back: non-finite floats are null, as :func:`jsonable` makes them); otherwise
    ``jsonable(obj)`` for both (numpy values, datetimes, non-string keys, ...). The stored
    values are those of :func:`json_ready` either way (test: tests/app/test_upload_queries.py).
    """
    try:
        text = orjson.dumps(obj, option=_STRICT)
    except TypeError:
        doc = jsonable(obj)
        return doc, doc
    return Encoded(text.decode()), orjson.loads(text)


def _common(meta: UploadMeta, metadata: dict, filename: str | None, source_format: str):
    return dict(
        mileage_km=meta.mileage_km,
        device=meta.device or _str_or_none(metadata.get("device")),
        filename=(filename or None) and filename[-255:],
        source_format=source_format,
    )


def profile_fields(
    assessment,
    profile,
    arrays: dict[str, np.ndarray],
    content_hash: str,
    meta: UploadMeta,
    *,
    source_format: str,
    filename: str | None,
) -> dict[str, Any]:
    """The ``profile`` row's columns from the core's ``ProfileAssessment`` (analysis JSON,
    verdicts, key figures, the effective radius) and the upload."""
    column, a = json_document(assessment.analysis.to_dict())
    return dict(
        measured_at=meta.measured_at.astimezone(UTC),
        **_common(meta, profile.metadata, filename, source_format),
        spacing_mm=float(profile.spacing_mm),
        n_samples=int(profile.n_samples),
        radius_m=float(assessment.radius_m),
        content_hash=content_hash,
        samples=codec.encode(arrays),
        device_metadata=jsonable(profile.metadata)
        | ({"override_metadata": True} if meta.override_metadata else {}),
        analysis=column,
        order_amplitudes_um=order_amplitudes.encode(a),  # from the JSON's values, as read
        verdicts=assessment.verdicts_dict(),
        dominant_order=a.get("dominant_order"),
        peak_to_peak_um=_finite_or_none(a.get("peak_to_peak_um")),
        band_max_level_db=assessment.band_max_level_db,
        band_max_order=assessment.band_max_order,
        max_flat_length_mm=assessment.max_flat_length_mm,
        oor_mm=_finite_or_none(a.get("oor_mm")),
    )


def recording_fields(
    assessment,
    rec,
    arrays: dict[str, np.ndarray],
    content_hash: str,
    meta: UploadMeta,
    *,
    source_format: str,
    filename: str | None,
) -> dict[str, Any]:
    """The ``axlebox_recording`` row's columns from the core's ``RecordingAssessment``."""
    device_meta = jsonable(rec.metadata) | {"unit": rec.unit}
    if meta.override_metadata:
        device_meta["override_metadata"] = True
    return dict(
        recorded_at=meta.measured_at.astimezone(UTC),
        **_common(meta, rec.metadata, filename, source_format),
        sample_rate_hz=float(rec.sample_rate_hz),
        n_samples=int(rec.n_samples),
        radius_m=float(assessment.radius_m),
        speed_kmh_mean=assessment.speed_mean_kmh,
        content_hash=content_hash,
        samples=codec.encode(arrays),
        device_metadata=device_meta,
        analysis=json_document(assessment.analysis.to_dict())[0],
        rms_max_g=assessment.rms_max_g,
        rms_p99_85_g=assessment.rms_p99_85_g,
        rms_mean_g=assessment.rms_mean_g,
    )


def _file_first(settings: Settings, model, fields: dict[str, Any]):
    """``(fields, blob, store, key)``: with sample files, the blob written to its file and
    the row's fields naming it instead of holding it; else the fields unchanged."""
    if settings.samples_storage != "files":
        return fields, None, None, None
    store = store_for(settings)
    kind = "profile" if model is Profile else "axlebox"
    key = sample_key(kind, fields["content_hash"])
    blob = fields["samples"]
    try:
        store.put(key, blob)
    except Exception as exc:
        raise Problem(
            503,
            f"the sample store cannot take the file now: {type(exc).__name__}: {exc}"[:400],
            title="Service Unavailable",
            type_=TYPE_BASE + "storage-unavailable",
            errors=[field_error("samples", "sample store unavailable")],
            headers={"Retry-After": "30"},
        ) from exc
    return {**fields, "samples": None, "samples_uri": key}, blob, store, key


def _ensure(store, key: str, blob: bytes) -> None:
    try:
        if store.ensure(key, blob):
            log.warning("sample file %s was collected during its upload: written again", key)
    except Exception:  # the row is committed: say so loudly, the upload itself succeeded
        log.error("sample file %s could not be checked after its commit", key, exc_info=True)


def _wheel(session: Session, wheel_id: int | None, pos: repo.WheelPosition) -> Wheel:
    """The wheel for the write (looked up once: by id from the pre-analysis query, locked
    on PostgreSQL), created on first sight."""
    if wheel_id is None:
        wheel = repo.get_or_create_wheel(session, pos)
        return repo.wheel_for_write(session, wheel.id)
    return repo.wheel_for_write(session, wheel_id)


def write_new(
    session: Session,
    settings: Settings,
    model,
    fields: dict[str, Any],
    meta: UploadMeta,
    wheel_id: int | None,
    *,
    analysis=None,
) -> IngestResult:
    """One write transaction: the wheel, the mileage check, the record, its wheel's forecast
    (profiles; *analysis* is the fresh ``ProfileAnalysis`` it starts from instead of
    re-analysing the stored samples) and health; commit. On a hash race, the winner.

    With ``samples_storage = "files"`` the samples' file is written first, under its content
    hash (:mod:`app.db.sample_files`), and the row names it; a failure or crash before the
    commit leaves at most that file, which the orphan collector removes after its grace
    period (an identical upload meanwhile re-uses and refreshes it)."""
    pos = meta.position
    fields, blob, store, key = _file_first(settings, model, fields)
    with writing(session):
        wheel = _wheel(session, wheel_id, pos)
        marks = check_mileage(session, wheel.id, meta.measured_at, meta.mileage_km, settings)
        since = marks.since(meta.mileage_km)
        record = model(wheel=wheel, mileage_since_reprofiling_km=since, **fields)
        try:
            session.add(record)
            session.flush()
            for name, value in fields.items():  # the row object holds documents again
                if type(value) is Encoded:
                    set_committed_value(record, name, orjson.loads(value.text))
            # a new record is not withdrawn (the column was left out of the INSERT: NULL).
            # Loaded, it stays loaded: the forecast refresh's load_only read of the wheel's
            # profiles would otherwise defer it on this object, and the response's read of
            # it cost one more SELECT (≈ 1.8 ms of CPU per upload)
            set_committed_value(record, "withdrawn_at", None)
            if isinstance(record, Profile):  # the screening forecast first: the health reads it
                refresh_forecast(
                    session, record.wheel, settings, latest=record, latest_analysis=analysis,
                    reprofilings=marks,
                )  # fmt: skip
            refresh_health(session, record.wheel, settings)
            session.commit()
            if store is not None:  # a collection may have moved it meanwhile: back in place
                _ensure(store, key, blob)
        except IntegrityError:
            session.rollback()
            winner = repo.get_by_hash(session, model, fields["content_hash"])
            if winner is None:
                raise
            existing = existing_duplicate(session, model, winner.id, pos.key)
            session.commit()
            return IngestResult(existing, False)
        return IngestResult(record, True)
