"""The delimiter and decimal convention of a numeric CSV, by explicit rules, and a check
that every row has exactly the header's number of cells.

Guessing the convention from the numbers (as ``csv.Sniffer`` does) cannot tell ``0,35,2``
(position 0, value 35, stray 2) from ``0;35,2`` written with commas; the header row holds
only names, so it decides: the one delimiter of ``,`` ``;`` TAB it contains. Under ``,``
the decimal mark is ``.``; under ``;`` or TAB (the European spreadsheet convention) it is
``,``. A row with more or fewer cells than the header is refused with its line, which is
what a decimal comma under a ``,`` header produces.
"""

from __future__ import annotations

import numpy as np

from wheelpoly_core.errors import InvalidInput

__all__ = [
    "CSV_DELIMITERS",
    "check_cell_counts",
    "count_line_breaks",
    "sniff_csv_convention",
    "universal_newlines",
]

#: Delimiters a CSV may use.
CSV_DELIMITERS = (",", ";", "\t")


def _break_counts(data: bytes) -> tuple[int, int, int]:
    """(LF, CR, CR LF) counts of the bytes *data*, by numpy compares (``bytes.count`` took
    ≈ 35 µs each on a 35 kB profile, ≈ 3× these three)."""
    a = np.frombuffer(data, np.uint8)
    cr = np.flatnonzero(a == 13)
    crlf = np.count_nonzero(a[cr[cr < a.size - 1] + 1] == 10) if cr.size else 0
    return int(np.count_nonzero(a == 10)), int(cr.size), int(crlf)


def count_line_breaks(data: bytes) -> int:
    """Line breaks of *data* in any convention (LF, CRLF, or CR alone as in classic Mac OS
    exports): what bounds the number of rows before anything is decoded; LF + CR − CR LF."""
    lf, cr, crlf = _break_counts(data)
    return lf + cr - crlf


def universal_newlines(data):
    """*data* (bytes or str) with every CR-only line break made a LF; unchanged (no copy)
    when it has none (LF and CRLF files, the usual case: the readers handle CRLF)."""
    if isinstance(data, str):
        cr, crlf = "\r", "\r\n"
        if cr not in data or data.count(cr) == data.count(crlf):
            return data
    else:
        cr, crlf = b"\r", b"\r\n"
        _, n_cr, n_crlf = _break_counts(data)
        if n_cr == n_crlf:
            return data
    return data.replace(crlf, crlf[1:]).replace(cr, crlf[1:])


def sniff_csv_convention(header: str, *, error=InvalidInput) -> tuple[str, str]:
    """(delimiter, decimal mark) from the header row *header* (names only).

    Raises *error* (field ``header``) when the header mixes delimiters.
    """
    found = [d for d in CSV_DELIMITERS if d in header]
    if len(found) > 1:
        shown = ["TAB" if d == "\t" else d for d in found]
        raise error(f"header mixes delimiters {shown}; use one of ',', ';' or TAB", field="header")
    delim = found[0] if found else ","
    return delim, "." if delim == "," else ","


def check_cell_counts(
    body: bytes, delim: str, n_cells: int, *, first_line: int, error=InvalidInput
) -> None:
    """Raise *error* naming the 1-based line of the first non-blank row of *body* whose
    number of cells differs from *n_cells* (unquoted numeric CSV; *first_line* is the line
    number of *body*'s first row). Vectorized: about two bytes of memory per input byte."""
    if not body:
        return
    b = np.frombuffer(body, dtype=np.uint8)
    nl = np.flatnonzero(b == 10)
    starts = np.concatenate(([0], nl + 1))
    ends = np.concatenate((nl, [b.size]))
    del nl
    dl = np.flatnonzero(b == ord(delim))
    cells = np.diff(np.searchsorted(dl, np.concatenate((starts, [b.size])))) + 1
    del dl
    length = ends - starts
    cr = (length > 0) & (b[np.maximum(ends - 1, 0)] == 13)
    length -= cr
    bad = (cells != n_cells) & (length > 0)
    if bad.any():
        i = int(np.argmax(bad))
        got = int(cells[i])
        hint = " (a decimal comma? use ';' between cells)" if delim == "," and got > n_cells else ""
        raise error(
            f"{got} cells, the header has {n_cells}{hint}", field="header", line=first_line + i
        )
