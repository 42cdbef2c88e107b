"""Checks of an upload, each a 4xx naming the field (no database unless stated):

- parsing within the expansion limits (:func:`parse_profile`, :func:`parse_recording`:
  rows counted, Parquet footers read, before any value is decoded → 413);
- sizes and durations of parsed samples, dates not in the future, plausible radii and
  circumferences, the file's own position metadata against the form, NUL in texts;
- against stored data: a duplicate of another wheel's or a withdrawn record (409,
  :func:`existing_duplicate`) and the mileage beside the wheel's neighbours in time
  (:func:`check_mileage`, inside the write transaction).
"""

from __future__ import annotations

import math
import re
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy.orm import Session

from app.core.config import Settings
from app.core.errors import Problem, field_error
from app.db import repositories as repo
from wheelpoly_core.formats.csv_convention import count_line_breaks

__all__ = [
    "check_file_position",
    "check_mileage",
    "check_not_future",
    "check_profile_geometry",
    "check_profile_size",
    "check_radius",
    "check_recording_size",
    "existing_duplicate",
    "invalid",
    "parse_profile",
    "parse_recording",
    "refuse_nul",
    "too_large",
]


def invalid(field: str, problem: str, status: int = 422, line: int | None = None) -> Problem:
    return Problem(
        status,
        f"{field}: {problem}",
        title="Invalid input" if status == 422 else "Too large",
        errors=[field_error(field, problem, line)],
    )


def too_large(what: str, n: int, limit: int, setting: str) -> Problem:
    return invalid("file", f"{what} {n} exceeds the limit {limit} ({setting})", status=413)


# parsing with expansion limits ------------------------------------------------------------


def parse_profile(
    data: bytes, settings: Settings, *, filename: str | None = None, fmt: str | None = None
):
    """Parse a profile file, refusing (413) one with more rows than ``max_profile_samples``
    before decoding any value. The profile's ``metadata["format"]`` is the parsed format."""
    from wheelpoly_core import formats
    from wheelpoly_core.formats.profile_io import sniff_format

    fmt = fmt or sniff_format(data[:256], filename)
    # an upper bound of the samples: rows for text tables, numbers for JSON
    n = data.count(b",") + 1 if fmt == "json" else count_line_breaks(data) + 1
    if n > settings.max_profile_samples:
        raise too_large("rows/values", n, settings.max_profile_samples,
                        "WHEELPOLY_MAX_PROFILE_SAMPLES")  # fmt: skip
    return formats.read_profile(data, filename=filename, fmt=fmt)


def parse_recording(
    data: bytes,
    settings: Settings,
    *,
    filename: str | None = None,
    fmt: str | None = None,
    unit: str | None = None,
    sample_rate_hz: float | None = None,
    speed_kmh: float | None = None,
):
    """(recording, source format) of an axle-box file. Parquet: the row count and the
    decoded size come from the footer before any column is decoded; CSV: the line count.
    Above ``max_recording_samples`` rows, or a Parquet file expanding to more than
    ``max_parquet_expansion`` times its size, → 413."""
    from wheelpoly_core.formats import axlebox_io

    if fmt is not None and fmt not in ("csv", "parquet"):
        raise invalid("fmt", "use csv or parquet")
    fmt = fmt or axlebox_io.sniff_format(data, filename)
    if fmt == "parquet":
        rows, cols = axlebox_io.parquet_shape(data)
        decoded = rows * max(cols, 1) * 8
        if decoded > settings.max_parquet_expansion * len(data):
            raise invalid(
                "file",
                f"the Parquet file would expand to {decoded} bytes, "
                f"{decoded / len(data):.0f}× its {len(data)} bytes (limit "
                f"{settings.max_parquet_expansion:g}×, WHEELPOLY_MAX_PARQUET_EXPANSION)",
                status=413,
            )
    else:
        rows = count_line_breaks(data)  # LF, CRLF or CR alone
    if rows > settings.max_recording_samples:
        raise too_large("rows", rows, settings.max_recording_samples,
                        "WHEELPOLY_MAX_RECORDING_SAMPLES")  # fmt: skip
    rec = axlebox_io.read_axlebox(
        data, filename=filename, fmt=fmt, unit=unit, sample_rate_hz=sample_rate_hz,
        speed_kmh=speed_kmh,
    )  # fmt: skip
    return rec, fmt


# checks without the database --------------------------------------------------------------


def check_not_future(when: datetime, field: str, s: Settings) -> None:
    """422 naming *field* when *when* lies more than ``clock_skew_s`` in the future."""
    now = datetime.now(UTC)
    if when - now > timedelta(seconds=s.clock_skew_s):
        raise invalid(
            field,
            f"{when.isoformat()} is in the future (now {now.isoformat(timespec='seconds')}; "
            f"clock skew allowed {s.clock_skew_s:g} s, WHEELPOLY_CLOCK_SKEW_S)",
        )


def check_radius(radius_m: float | None, s: Settings, *, what: str = "given") -> None:
    """422 ``radius_m`` when a given or implied radius [m] is not a plausible wheel's."""
    if radius_m is None:
        return
    if not (s.wheel_radius_min_m <= radius_m <= s.wheel_radius_max_m):
        raise invalid(
            "radius_m",
            f"{what} radius {radius_m:.4g} m is not a plausible wheel "
            f"({s.wheel_radius_min_m:g} to {s.wheel_radius_max_m:g} m, "
            "WHEELPOLY_WHEEL_RADIUS_MIN_M / _MAX_M)",
        )


def check_profile_size(profile, s: Settings) -> None:
    """413 when a parsed profile has more samples than ``max_profile_samples``."""
    if profile.n_samples > s.max_profile_samples:
        raise too_large("samples", profile.n_samples, s.max_profile_samples,
                        "WHEELPOLY_MAX_PROFILE_SAMPLES")  # fmt: skip


def check_profile_geometry(profile, s: Settings) -> None:
    """The samples may not span more than one revolution of the largest plausible wheel."""
    x = profile.position_mm
    span_m = (float(x[-1] - x[0]) + float(profile.spacing_mm)) / 1e3
    limit_m = 2 * math.pi * s.wheel_radius_max_m * 1.05
    if span_m > limit_m:
        raise invalid(
            "position_mm",
            f"the samples span {span_m:.4g} m, more than one revolution of the largest "
            f"plausible wheel (2π × {s.wheel_radius_max_m:g} m + 5 % = {limit_m:.3g} m, "
            "WHEELPOLY_WHEEL_RADIUS_MAX_M)",
        )


def check_recording_size(rec, s: Settings) -> None:
    """413 above ``max_recording_samples`` samples; 422 ``file`` when the recording lasts
    longer than ``max_recording_s`` (sample count / rate, or the time column's span)."""
    if rec.n_samples > s.max_recording_samples:
        raise too_large("samples", rec.n_samples, s.max_recording_samples,
                        "WHEELPOLY_MAX_RECORDING_SAMPLES")  # fmt: skip
    duration_s = rec.n_samples / rec.sample_rate_hz
    if rec.time_s is not None and rec.time_s.size:
        duration_s = max(duration_s, float(rec.time_s[-1] - rec.time_s[0]))
    if duration_s > s.max_recording_s:
        raise invalid(
            "file",
            f"the recording lasts {duration_s:.6g} s, longer than {s.max_recording_s:g} s "
            "(WHEELPOLY_MAX_RECORDING_S)",
        )


_WHEELSET_RE = re.compile(r"^\s*([0-9]{1,3})\s*[-/.]\s*([0-9]{1,3})\s*$", re.ASCII)


def _as_int(v) -> int | None:
    if isinstance(v, str) and not v.isascii():  # float("١") is 1.0: only ASCII digits
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return int(f) if math.isfinite(f) and f.is_integer() else None


def check_file_position(file_meta: dict[str, Any], meta) -> None:
    """422 naming both values when the file's own position metadata contradicts the form
    (``.dat`` ``Vehicle No.``/``Wheelset`` = ``car-axle``; CSV/Parquet ``trainset``, ``car``,
    ``axle``, ``side``), unless ``override_metadata`` says the form wins."""
    if meta.override_metadata:
        return
    errors = []

    def differ(field, file_key, file_value, form_value):
        errors.append(
            field_error(
                field,
                f"the file says {file_key} {file_value!r}, the form says {form_value!r} "
                "(set override_metadata=true to store the form's value)",
            )
        )

    for key in ("vehicle", "trainset"):
        v = file_meta.get(key)
        if isinstance(v, str) and v.strip() and v.strip() != meta.trainset:
            differ("trainset", key, v.strip(), meta.trainset)
    ws = file_meta.get("wheelset")
    m = _WHEELSET_RE.match(str(ws)) if ws is not None else None
    if m and (int(m[1]), int(m[2])) != (meta.car, meta.axle):
        field = "car" if int(m[1]) != meta.car else "axle"
        differ(field, "wheelset", ws, f"{meta.car}-{meta.axle}")
    for key in ("car", "axle"):
        v = _as_int(file_meta.get(key)) if file_meta.get(key) not in (None, "") else None
        if v is not None and v != getattr(meta, key):
            differ(key, key, v, getattr(meta, key))
    side = file_meta.get("side")
    if isinstance(side, str) and side.strip().upper() in ("L", "R"):
        if side.strip().upper() != meta.side:
            differ("side", "side", side.strip(), meta.side)
    if errors:
        raise Problem(
            422,
            "; ".join(f"{e['field']}: {e['problem']}" for e in errors),
            title="File metadata contradicts the form",
            errors=errors,
        )


def refuse_nul(metadata: dict, filename: str | None) -> None:
    """422 naming the field when the file name or a metadata text holds NUL (PostgreSQL's
    text and jsonb cannot store it; see app.schemas.types)."""
    from app.schemas.types import nul_path

    where = "filename" if filename and "\x00" in filename else None
    if where is None and (sub := nul_path(metadata)) is not None:
        where = f"metadata.{sub}"
    if where is not None:
        raise Problem(
            422,
            f"{where}: contains a NUL character",
            title="Invalid input",
            errors=[field_error(where, "contains a NUL character")],
        )


# checks against stored data -------------------------------------------------------------


def existing_duplicate(session: Session, model, record_id: int, wheel_key: str):
    """The stored record *record_id* with the same samples as the upload for *wheel_key*;
    409 when it belongs to another wheel or was withdrawn."""
    rec = session.get(model, record_id)
    if rec is None:  # pragma: no cover - deleted between the two reads
        return None
    wheel = rec.wheel
    if wheel.key != wheel_key:
        raise Problem(
            409,
            f"identical samples were already uploaded for wheel {wheel.key} (id {rec.id})",
            title="Duplicate content",
            errors=[field_error("file", f"same samples as record {rec.id} of {wheel.key}")],
        )
    if rec.withdrawn_at is not None:
        raise Problem(
            409,
            f"identical samples were uploaded as record {rec.id} and withdrawn "
            f"{rec.withdrawn_at.isoformat()}; restore and correct that record instead "
            "(PATCH with restore: true and the right fields)",
            title="Withdrawn content",
            errors=[field_error("file", f"same samples as withdrawn record {rec.id}")],
        )
    return rec


def check_mileage(
    session: Session,
    wheel_id: int,
    at: datetime,
    mileage_km: float,
    s: Settings,
    *,
    exclude: tuple[str, int] | None = None,
    date_field: str = "measured_at",
) -> repo.ReprofilingMarks:
    """422 naming ``mileage_km`` when *mileage_km* at time *at* is implausible beside the
    wheel's active measurements of the same re-profiling interval: lower than the one
    measured before it (or higher than the one measured after it) by more than
    ``mileage_tolerance_km``, or more than ``mileage_max_jump_km`` away from either; or
    below the mileage of the latest re-profiling done before *at* by more than the
    tolerance. 422 naming *date_field* when *at* predates a re-profiling whose mileage
    *mileage_km* exceeds by more than the tolerance.

    Returns the wheel's re-profilings (:class:`~app.db.repositories.ReprofilingMarks`, read
    once here: the caller derives the record's mileage since re-profiling from them). One
    round trip: the re-profilings and both neighbours
    (:func:`~app.db.repositories.reprofilings_and_neighbours`)."""
    marks, prev, nxt = repo.reprofilings_and_neighbours(session, wheel_id, at, exclude)
    rp_before = marks.done_at_or_before(at)
    tol, jump = s.mileage_tolerance_km, s.mileage_max_jump_km
    problems = []

    def name(n: repo.Neighbour) -> str:
        kind = "profile" if n.kind == "profile" else "axle-box recording"
        return f"{kind} {n.id} ({n.mileage_km:.0f} km at {n.at.isoformat()})"

    if prev is not None:
        if mileage_km < prev.mileage_km - tol:
            problems.append(
                f"{mileage_km:.0f} km is below the mileage of the earlier {name(prev)} by more "
                f"than {tol:g} km (WHEELPOLY_MILEAGE_TOLERANCE_KM)"
            )
        elif mileage_km - prev.mileage_km > jump:
            problems.append(
                f"{mileage_km:.0f} km is {mileage_km - prev.mileage_km:.0f} km beyond the "
                f"earlier {name(prev)}: more than {jump:g} km (WHEELPOLY_MILEAGE_MAX_JUMP_KM)"
            )
    if nxt is not None:
        if nxt.mileage_km < mileage_km - tol:
            problems.append(
                f"{mileage_km:.0f} km is above the mileage of the later {name(nxt)} by more "
                f"than {tol:g} km (WHEELPOLY_MILEAGE_TOLERANCE_KM)"
            )
        elif nxt.mileage_km - mileage_km > jump:
            problems.append(
                f"the later {name(nxt)} is {nxt.mileage_km - mileage_km:.0f} km beyond "
                f"{mileage_km:.0f} km: more than {jump:g} km (WHEELPOLY_MILEAGE_MAX_JUMP_KM)"
            )
    # a measurement taken after a re-profiling cannot read less than the odometer did then
    if rp_before is not None and mileage_km < rp_before.mileage_km - tol:
        problems.append(
            f"{mileage_km:.0f} km is below the mileage of the earlier re-profiling "
            f"({rp_before.mileage_km:.0f} km at {rp_before.done_at.isoformat()}) by more than "
            f"{tol:g} km (WHEELPOLY_MILEAGE_TOLERANCE_KM)"
        )
    # ... and one that reads beyond a re-profiling's mileage cannot predate it: health, the
    # forecast and mileage_since_reprofiling_km assign intervals by mileage, so such a record
    # would drive the new interval's alarm with its old date (issue 16: a profile PATCHed to
    # 2020-01-01 on a wheel re-profiled 2026-07-20 gave a plan date of 2020-01-01)
    rp_under = marks.last_at_mileage(mileage_km - tol)
    date_problem = None
    if rp_under is not None and rp_under.done_at > at:
        date_problem = (
            f"{at.isoformat()} is before the re-profiling of {rp_under.done_at.isoformat()} "
            f"at {rp_under.mileage_km:.0f} km, yet {mileage_km:.0f} km is beyond that "
            f"mileage by more than {tol:g} km (WHEELPOLY_MILEAGE_TOLERANCE_KM): one of the "
            "date and the mileage is wrong"
        )
    if problems or date_problem:
        errors = []
        if problems:
            problem = "; ".join(problems) + "; if a stored mileage is wrong, correct it (PATCH)"
            errors.append(field_error("mileage_km", problem))
        if date_problem:
            errors.append(field_error(date_field, date_problem))
        raise Problem(
            422,
            "; ".join(f"{e['field']}: {e['problem']}" for e in errors),
            title="Implausible mileage" if problems else "Implausible date",
            errors=errors,
        )
    return marks
