"""Readers and writers of wheelpoly's input formats: bytes/text in, dataclasses out.

No file-system access happens here: callers read the bytes (the CLI from a path, the service
from an upload) and hand them in.

- profiles: the "WheelAnalyse" device export (``.dat``), CSV, JSON  (:mod:`.profile_io`)
- axle-box recordings: CSV, Parquet  (:mod:`.axlebox_io`)
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "read_profile": "profile_io",
    "write_profile_dat": "profile_io",
    "write_profile_csv": "profile_io",
    "write_profile_json": "profile_io",
    "read_axlebox": "axlebox_io",
    "write_axlebox_csv": "axlebox_io",
    "write_axlebox_parquet": "axlebox_io",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)
