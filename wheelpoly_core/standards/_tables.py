"""Band tables: rows of half-open bands (lower, upper] and a value, loaded from CSV text.

A table row matches a query when every banded quantity q satisfies lower < q ≤ upper; an
empty bound is open (−∞ or +∞).  An empty value means the source gives no value for that
configuration ("x" in the printed table).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

from wheelpoly_core.errors import InvalidParameter


@dataclass(frozen=True)
class Band:
    """A half-open interval (lower, upper]; None is an open end."""

    lower: float | None
    upper: float | None

    def contains(self, q: float) -> bool:
        return (self.lower is None or q > self.lower) and (self.upper is None or q <= self.upper)

    def to_dict(self) -> dict[str, Any]:
        return {"lower": self.lower, "upper": self.upper, "closed": "upper"}

    def __str__(self) -> str:
        lo = "-inf" if self.lower is None else f"{self.lower:g}"
        hi = "inf)" if self.upper is None else f"{self.upper:g}]"
        return f"({lo}, {hi}"


@dataclass(frozen=True)
class Row:
    """One table row: its kind, bands by quantity name, the value and its source line."""

    kind: str
    bands: dict[str, Band]
    value: float | None
    line: int
    index: int  # 1-based position among rows of the same kind

    def matches(self, **q: float) -> bool:
        return all(b.contains(q[name]) for name, b in self.bands.items() if name in q)


@dataclass(frozen=True)
class BandTable:
    """A parsed band table with its provenance (the ``#`` comment lines of the CSV)."""

    rows: tuple[Row, ...]
    source: str
    provenance: tuple[str, ...] = field(default_factory=tuple)

    def lookup(self, kind: str, **q: float) -> Row | None:
        """First row of *kind* whose bands all contain the query values, else None."""
        for row in self.rows:
            if row.kind == kind and row.matches(**q):
                return row
        return None


def _float(cell: str, *, field: str, line: int) -> float | None:
    cell = cell.strip()
    if cell == "" or cell.lower() == "x":
        return None
    try:
        v = float(cell)
    except ValueError:
        raise InvalidParameter(f"not a number: {cell!r}", field=field, line=line) from None
    if not math.isfinite(v):
        raise InvalidParameter(f"not finite: {cell!r}", field=field, line=line)
    return v


def parse_band_table(csv_text: str, *, source: str, quantities: tuple[str, ...]) -> BandTable:
    """Parse a CSV with columns ``kind, <q>_min_<unit>, <q>_max_<unit>, ..., limit_mm``.

    Parameters
    ----------
    csv_text : str
        The table; ``#`` lines are kept as provenance.
    source : str
        A name for the table (reported in every verdict's rule).
    quantities : tuple of str
        Column stems of the banded quantities, e.g. ``("axle_load", "speed", "diameter")``.
    """
    provenance, body, first = [], [], None
    for i, ln in enumerate(csv_text.splitlines(), start=1):
        if ln.lstrip().startswith("#"):
            provenance.append(ln.lstrip()[1:].strip())
        elif ln.strip():
            body.append((i, ln))
    if not body:
        raise InvalidParameter("table has no header row", field="table")
    first = body[0]
    header = next(csv.reader([first[1]]))
    header = [h.strip() for h in header]
    cols: dict[str, tuple[int, int]] = {}
    for q in quantities:
        lo = [j for j, h in enumerate(header) if h.startswith(q + "_min")]
        hi = [j for j, h in enumerate(header) if h.startswith(q + "_max")]
        if not lo or not hi:
            raise InvalidParameter(
                f"missing columns {q}_min_*/{q}_max_*", field="table", line=first[0]
            )
        cols[q] = (lo[0], hi[0])
    if "kind" not in header or "limit_mm" not in header:
        raise InvalidParameter("needs columns kind and limit_mm", field="table", line=first[0])
    ik, iv = header.index("kind"), header.index("limit_mm")
    rows, counts = [], {}
    for line, text in body[1:]:
        cells = next(csv.reader(io.StringIO(text)))
        if len(cells) != len(header):
            raise InvalidParameter(
                f"{len(cells)} cells, header has {len(header)}", field="table", line=line
            )
        kind = cells[ik].strip()
        bands = {}
        for q, (jl, jh) in cols.items():
            lo = _float(cells[jl], field=header[jl], line=line)
            hi = _float(cells[jh], field=header[jh], line=line)
            if lo is not None and hi is not None and hi <= lo:
                raise InvalidParameter(f"empty band ({lo:g}, {hi:g}]", field=header[jl], line=line)
            bands[q] = Band(lo, hi)
        counts[kind] = counts.get(kind, 0) + 1
        value = _float(cells[iv], field="limit_mm", line=line)
        rows.append(Row(kind, bands, value, line, counts[kind]))
    return BandTable(tuple(rows), source, tuple(provenance))


def package_text(name: str) -> str:
    """Text of a CSV shipped in ``wheelpoly_core/data``."""
    return resources.files("wheelpoly_core").joinpath("data", name).read_text(encoding="utf-8")
