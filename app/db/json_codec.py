"""JSON of the database's document columns: the serializer of every engine
(:func:`app.db.session.make_engine`) and documents encoded once for several writes.

A fleet job writes each forecast document twice (its ``forecast_result`` row and, adopted,
the wheel's ``wheel_forecast`` row): :func:`encode` turns it into JSON text once (orjson: ≈ 10×
the standard library's speed on these 30 kB documents of floats) and the engines'
:func:`dumps` writes that text as it is; everything else is encoded as before (``json.dumps``).
The text parses to the same values (floats in their shortest round-trip form); documents must
hold no non-finite floats (the forecast documents are cleaned of them: orjson writes them as
``null``).

Reads go through :func:`loads` (orjson, the standard library for what orjson refuses): the
stored profile analyses (≈ 9 kB each) the forecast refresh reads for a wheel's band amplitudes,
the forecast and health documents, the own fits.
"""

from __future__ import annotations

import json
import sys
from typing import Any

import orjson

__all__ = ["Encoded", "dumps", "encode", "loads"]


class Encoded:
    """A JSON document already encoded: its *text*. Not a ``str`` on purpose: an engine
    without :func:`dumps` refuses it (``not JSON serializable``) instead of storing a JSON
    string. *fields*: plain values read from the document before it was encoded, for a writer
    that needs a few of them beside the text (a fleet job's forecast task encodes its
    documents on the worker and keeps the row columns the coordinator writes: it then
    neither parses nor walks the document). Cheap to size (``__sizeof__``: Dask's memory
    accounting reads it instead of walking a nested document) and to pickle."""

    __slots__ = ("fields", "text")

    def __init__(self, text: str, fields: dict[str, Any] | None = None):
        self.text = text
        self.fields = fields

    def __repr__(self) -> str:
        return f"Encoded({len(self.text)} chars)"

    def __reduce__(self):
        return (Encoded, (self.text, self.fields))

    def __sizeof__(self) -> int:
        extra = 0 if self.fields is None else sys.getsizeof(self.fields) + 64 * len(self.fields)
        return object.__sizeof__(self) + sys.getsizeof(self.text) + extra


def encode(doc: Any, fields: dict[str, Any] | None = None) -> Encoded:
    """*doc* as JSON text, once (orjson; the standard library for what orjson refuses, e.g.
    integers beyond 64 bits or non-string keys); *fields* kept beside it (:class:`Encoded`)."""
    try:
        return Encoded(orjson.dumps(doc).decode(), fields)
    except TypeError:
        return Encoded(json.dumps(doc), fields)


def dumps(obj: Any) -> str:
    """The engines' JSON serializer: an :class:`Encoded` document's text as it is, anything
    else ``json.dumps`` (the default it replaces)."""
    if type(obj) is Encoded:
        return obj.text
    return json.dumps(obj)


#: digits → "1", "." kept, everything else → " " (:func:`loads` looks for 19 digits in a row
#: not right after a decimal point: an integer orjson may read as a float, beyond 64 bits, or
#: the integer part or exponent of a float — then the standard library reads the text:
#: slower, the same values). A fraction's digits (``0.0012345678901234567``: a float below
#: 0.01 in its shortest form, common in the stored analyses) are read by orjson, as
#: correctly rounded as the standard library (tests/app/test_json_reads.py). A C pass,
#: ≈ 10 µs for 9 kB.
_DIGITS = bytes(0x31 if 0x30 <= i <= 0x39 else 0x2E if i == 0x2E else 0x20 for i in range(256))
_LONG_RUN = b"1" * 19
_LONG_INTEGER = b" " + _LONG_RUN


def loads(text: str | bytes) -> Any:
    """The engines' JSON deserializer: orjson (≈ 3–5× the standard library's speed on the
    stored documents), the standard library for what orjson refuses or reads otherwise —
    ``NaN``/``Infinity`` literals (``json.dumps`` writes them: rows stored by it before),
    lone surrogates, and any text with 19 digits in a row outside a fraction (orjson reads
    integers beyond 64 bits as floats) — so every text reads as the same values as
    ``json.loads`` gives."""
    raw = text.encode(errors="surrogatepass") if type(text) is str else bytes(text)
    digits = raw.translate(_DIGITS)
    if _LONG_INTEGER not in digits and not digits.startswith(_LONG_RUN):
        try:
            return orjson.loads(text)
        except orjson.JSONDecodeError:
            pass
    return json.loads(text)
