"""Read and write wheel roughness profiles: device ``.dat`` ("WheelAnalyse"), CSV, JSON.

Pure functions on bytes/str.  The device export looks like::

    [HEADER]
    H01=Project No.:<TAB>1
    ...
    H11=Measurement points:<TAB>2881
    H12=Measurement:<TAB>o.k.
    H13=Extended comment:<TAB>
    [MeasurementData]
    [mm] [µm]                      <- µ in a legacy Windows encoding (GBK bytes A6 CC)
    0<TAB>0,0<TAB>                 <- position mm, radius deviation µm, decimal comma, CRLF
    1<TAB>-1,9<TAB>

CSV: a header ``position_mm,radius_deviation_um[,track_mm]`` (``#`` lines before it hold
``key=value`` metadata); several tracks repeat the same positions with their ``track_mm``.
A header separated by ``;`` (or tabs) switches the delimiter, and then decimal commas are
accepted.
JSON: ``{"position_mm": [...], "radius_deviation_um": [...], "track_mm": ..., "metadata": {}}``
(``radius_deviation_um`` may be a list of lists, one per track; ``position_mm`` may be
replaced by ``spacing_mm``).
"""

from __future__ import annotations

import csv
import io
import json
import re
from datetime import datetime
from typing import Any

import numpy as np

from wheelpoly_core.errors import InvalidProfile
from wheelpoly_core.formats._jsontext import loads_bounded
from wheelpoly_core.formats.csv_convention import (
    check_cell_counts,
    sniff_csv_convention,
    universal_newlines,
)
from wheelpoly_core.profiles import RoughnessProfile, make_profile

__all__ = [
    "DAT_HEADER_FIELDS",
    "read_profile",
    "sniff_format",
    "write_profile_csv",
    "write_profile_dat",
    "write_profile_json",
]

#: Header keys of the device export and the metadata names they map to.
DAT_HEADER_FIELDS = {
    "H01": ("Project No.", "project_no"),
    "H02": ("Project Comment", "project_comment"),
    "H03": ("User", "user"),
    "H04": ("Measurement Date", "measurement_date"),
    "H05": ("Measurement Time", "measurement_time"),
    "H06": ("File Name", "device_file_name"),
    "H07": ("Vehicle No.", "vehicle"),
    "H08": ("Wheelset", "wheelset"),
    "H09": ("Base Distance", "base_distance_mm"),
    "H10": ("Trace offset", "trace_offset_mm"),
    "H11": ("Measurement points", "declared_points"),
    "H12": ("Measurement", "measurement_status"),
    "H13": ("Extended comment", "extended_comment"),
}
_NUMERIC_HEADER = {"base_distance_mm", "trace_offset_mm"}
_HEADER_RE = re.compile(r"^(H\d\d)=([^:\t]*):?\t?(.*)$")
_MU = ("µ", "μ", "u")  # micro sign, Greek mu (what GBK A6 CC decodes to), ASCII


def _decode(data: bytes | str) -> str:
    """Text of *data*: UTF-8, else GBK, else Latin-1; CR-only line breaks become LF (every
    reader below splits on LF and accepts CRLF).

    A device export's only non-ASCII bytes are usually its unit line's (``µ`` in GBK): when
    all after that line is ASCII, only the part up to it goes through the codecs and the
    rest is decoded as ASCII (the same text: the cut is just after a LF, a whole character
    in UTF-8 and GBK alike, and ASCII decodes to itself in all three codecs, so each codec
    accepts the whole iff it accepts the part). A GBK decode of a 2 800-row file took
    ≈ 0.25 ms."""
    if isinstance(data, str):
        return universal_newlines(data)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    # CR and LF bytes are whole characters in all three codecs (no other byte sequence
    # decodes to them, a lead byte before them is invalid either way): the line breaks are
    # made LF before decoding, where they are counted cheaper
    data = universal_newlines(data)
    head, tail = data, ""
    cut = data.find(b"[MeasurementData]")
    if cut >= 0:
        cut = data.find(b"\n", cut)  # the marker's line, then the unit line
        cut = data.find(b"\n", cut + 1) if cut >= 0 else -1
        if cut >= 0 and data[cut + 1 :].isascii():
            head, tail = data[: cut + 1], data[cut + 1 :].decode("ascii")
    for enc in ("utf-8", "gbk"):
        try:
            return head.decode(enc) + tail
        except UnicodeDecodeError:
            continue
    return head.decode("latin-1") + tail


def sniff_format(head: bytes | str, filename: str | None = None) -> str:
    """The format of a profile file (``dat`` | ``csv`` | ``json``): the content decides
    (``[HEADER]``/``[MeasurementData]`` → dat, ``{`` → json, a ``#`` line or the
    ``position_mm`` column → csv), the file name's extension only when the content says
    none of these, else csv. :func:`read_profile` parses with this, so the format stored
    for an upload is the one that was parsed."""
    if isinstance(head, bytes):
        head = head[:256].decode("latin-1")
    full = head.lstrip("\ufeff\xef\xbb\xbf \t\r\n")
    head = full[:64]
    if head.startswith("[HEADER]") or head.startswith("[MeasurementData]"):
        return "dat"
    if head.startswith("{"):
        return "json"
    if head.startswith("#") or "position_mm" in full[:256]:
        return "csv"
    if filename:
        ext = filename.rsplit(".", 1)[-1].lower()
        if ext in ("dat", "csv", "json"):
            return ext
    return "csv"


def read_profile(
    data: bytes | str, *, filename: str | None = None, fmt: str | None = None
) -> RoughnessProfile:
    """Parse a roughness profile from the device ``.dat``, CSV or JSON.

    Parameters
    ----------
    data : bytes or str
        File content.  Bytes are decoded as UTF-8, else GBK (the device's legacy encoding).
    filename : str, optional
        Used only as a format hint (extension) and stored as ``metadata["source_name"]``.
    fmt : {"dat", "csv", "json"}, optional
        Force a format instead of sniffing the content.

    Returns
    -------
    RoughnessProfile

    Raises
    ------
    InvalidProfile
        Naming the field and (text formats) the 1-based line of the first problem.
    """
    text = _decode(data)
    if fmt is None:
        fmt = sniff_format(text[:256], filename)
    fmt = fmt.lower()
    if fmt == "dat":
        prof = _read_dat(text)
    elif fmt == "csv":
        prof = _read_csv(text)
    elif fmt == "json":
        prof = _read_json(text)
    else:
        raise InvalidProfile(f"unknown format {fmt!r}; use dat, csv or json", field="fmt")
    if filename:
        prof.metadata["source_name"] = filename.replace("\\", "/").rsplit("/", 1)[-1]
    prof.metadata["format"] = fmt
    return prof


def _number(s: str, *, field: str, line: int | None, decimal: bool = True) -> float:
    """A cell as a float; *decimal*: a ``,`` is a decimal comma (else it is refused)."""
    try:
        return float(s.strip().replace(",", ".") if decimal else s.strip())
    except ValueError:
        raise InvalidProfile(f"not a number: {s.strip()!r}", field=field, line=line) from None


_DATA_MARKER_RE = re.compile(r"^[ \t]*\[MeasurementData\][ \t]*\r?$", re.M)


def _read_dat(text: str) -> RoughnessProfile:
    """The device export: the header is split into lines, the measurement block is parsed
    in one pass by pandas' C reader (a few bytes of memory per byte of input; a list of
    line strings took ≈ 35×), falling back to a line-by-line pass that names the first
    offending line."""
    marker = _DATA_MARKER_RE.search(text)
    lines = text[: marker.start()].splitlines() if marker else text.splitlines()
    meta: dict[str, Any] = {"device": "WheelAnalyse"}
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i < len(lines) and lines[i].strip() == "[HEADER]":
        i += 1
    while i < len(lines):
        raw = lines[i].strip("\r\n")
        m = _HEADER_RE.match(raw.strip(" "))
        if raw.strip() and m:
            key, label, value = m.group(1), m.group(2).strip(), m.group(3).strip()
            name = DAT_HEADER_FIELDS.get(key, (label, key.lower()))[1]
            meta[name] = value
        elif raw.strip():
            raise InvalidProfile(f"unexpected header line {raw.strip()[:40]!r}", line=i + 1)
        i += 1
    if marker is None:
        raise InvalidProfile("no [MeasurementData] section", field="[MeasurementData]")
    data_start = len(lines) + 1  # 0-based index of the line after the marker
    rest = text[marker.end() :]
    rest = rest[1:] if rest.startswith("\n") else rest
    # unit line: "[mm] [µm]"
    if rest.lstrip(" \t").startswith("["):
        cut = rest.find("\n")
        unit_line, rest = (rest, "") if cut < 0 else (rest[:cut], rest[cut + 1 :])
        units = unit_line.split()
        ok = (
            len(units) >= 2
            and units[0] == "[mm]"
            and len(units[1]) == 4
            and units[1][1] in _MU
            and units[1].endswith("m]")
        )
        if not ok:
            raise InvalidProfile(
                f"unit line must be '[mm] [µm]', got {unit_line.strip()!r}",
                field="units",
                line=data_start + 1,
            )
        data_start += 1
    lines.extend(["[MeasurementData]"])  # header lines for _header_line look-ups
    for name in _NUMERIC_HEADER:
        if meta.get(name) not in (None, ""):
            meta[name] = _number(meta[name], field=name, line=_header_line(lines, name))
    declared = meta.get("declared_points")
    if declared not in (None, ""):
        try:
            meta["declared_points"] = int(declared)
        except ValueError:
            raise InvalidProfile(
                f"point count {declared!r} is not an integer",
                field="H11",
                line=_header_line(lines, "declared_points"),
            ) from None
    meta["measured_at"] = _measured_at(meta, lines)

    body_text = rest.rstrip("\r\n\t ")
    fast = _fast_rows(body_text)
    if fast is not None:
        pos, val = fast
        where = np.arange(data_start + 1, data_start + 1 + pos.size)
    else:
        body = body_text.splitlines()
        pos, val, where = _slow_rows(body, data_start)
    if isinstance(meta.get("declared_points"), int) and meta["declared_points"] != len(pos):
        raise InvalidProfile(
            f"header declares {meta['declared_points']} points but the data has {len(pos)} rows",
            field="H11",
            line=_header_line(lines, "declared_points"),
        )
    return make_profile(pos, val, metadata=meta, lines=where)


def _fast_rows(body: str):
    """(positions, values) when every row is exactly 'number<TAB>number[<TAB>]' with
    decimal commas and no blank line; else None (the slow pass names the problem). The
    device's plain rows are read by :func:`_dat_rows_numpy`, the others by pandas."""
    if not body:
        return None
    fast = _dat_rows_numpy(body) if len(body) <= _NUMPY_BLOCK_CHARS else None
    if fast is not None:
        return fast
    return _pandas_rows(body)


def _pandas_rows(body: str):
    """:func:`_fast_rows` by pandas' C reader: (positions, values), or None unless every row
    has two numbers and nothing in a third column."""
    cols = _read_numeric(body, sep="\t", names=["p", "v", "x"], decimal=",")
    if cols is None:
        return None
    p, v, x = cols
    if np.isnan(p).any() or np.isnan(v).any() or not np.isnan(x).all():
        return None
    return p, v


#: Most bytes of a cell that :func:`_dat_rows_numpy` reads: at most 15 digits, so that
#: the cell's integer m < 10¹⁵ is exact in float64.
_NUMPY_CELL_BYTES = 15
#: Longest block [characters] that :func:`_dat_rows_numpy` reads (≈ 20 000 device rows):
#: its arrays peak at ≈ 18× the block against pandas' ≈ 6×, so longer blocks (where
#: pandas' fixed cost is small anyway) keep pandas' memory bound.
_NUMPY_BLOCK_CHARS = 1 << 18
_POW10_INT = 10 ** np.arange(_NUMPY_CELL_BYTES + 1, dtype=np.int64)
_POW10 = np.array([10.0**k for k in range(_NUMPY_CELL_BYTES + 1)])  # exact: k ≤ 22
_DAT_BYTES = b"0123456789-,\t\r\n"


def _dat_rows_numpy(body: str):
    """(positions, values) of a measurement block whose every row is exactly
    ``[-]D+[,D+]<TAB>[-]D+[,D+]`` then LF, CRLF, TAB LF or TAB CRLF (ASCII, at most
    15 bytes a cell; the last row without its end), else None: then pandas' reader of
    :func:`_read_numeric` decides, as before (its fixed cost, ≈ 0.7 ms a call, is most of a
    2 800-row profile's read).

    Vectorised over the bytes: a cell with the digits d₁…d_n, k of them after the comma,
    is ±m / 10^k with the integer m = Σ dᵢ·10^(n−i) < 10¹⁵ and 10^k both exact in float64,
    so the one division is correctly rounded: the double nearest to the decimal, which is
    what pandas' converter (at most 17 digits, then one division by an exact power of ten)
    and ``float()`` give, bit for bit (``-0`` is −0.0)."""
    try:
        raw = body.encode("ascii")
    except UnicodeEncodeError:
        return None
    if not raw or raw.translate(None, _DAT_BYTES):
        return None
    a = np.frombuffer(raw, np.uint8)
    n = a.size
    gap = a <= 13  # TAB 9, LF 10, CR 13; the other bytes left are ≥ 44
    if gap[0] or a[-1] < 48:  # the block ends with a digit
        return None
    edge = np.flatnonzero(gap[1:] != gap[:-1]) + 1  # alternately: a gap starts, a cell starts
    ends = np.empty(edge.size // 2 + 1, np.intp)  # one past each cell's last byte
    ends[:-1], ends[-1] = edge[0::2], n
    starts = np.empty_like(ends)
    starts[0], starts[1:] = 0, edge[1::2]
    cells = ends.size
    if cells % 2:
        return None
    # the gap inside a row: one TAB; after a row: LF, CR LF, TAB LF or TAB CR LF
    inner, outer, after = ends[0:-1:2], ends[1:-1:2], starts[2::2]
    if (starts[1::2] - inner != 1).any() or (a[inner] != 9).any():
        return None
    size, first, mid = after - outer, a[outer], a[np.minimum(outer + 1, n - 1)]
    tab, cr = first == 9, first == 13
    row_end = (size == 1) | ((size == 2) & (tab | cr)) | ((size == 3) & tab & (mid == 13))
    if not (row_end & (a[after - 1] == 10)).all():
        return None
    length = ends - starts
    if length.max() > _NUMPY_CELL_BYTES:
        return None
    # a cell: '-' only first and before a digit; at most one ',', between two digits
    digits = length.copy()
    minus = np.flatnonzero(a == 45)
    of_minus = np.searchsorted(starts, minus, side="right") - 1
    if minus.size:
        if (starts[of_minus] != minus).any() or (a[minus + 1] < 48).any():
            return None
        digits[of_minus] -= 1
    commas = np.flatnonzero(a == 44)
    of_comma = np.searchsorted(starts, commas, side="right") - 1
    decimals = np.zeros(cells, np.intp)
    behind = np.full(cells, _NUMPY_CELL_BYTES + 1, np.intp)  # digits after the comma
    if commas.size:
        if (
            (np.diff(of_comma) <= 0).any()
            or (commas == starts[of_comma]).any()
            or (commas + 1 >= ends[of_comma]).any()
            or (a[commas - 1] < 48).any()
            or (a[commas + 1] < 48).any()
        ):
            return None
        decimals[of_comma] = behind[of_comma] = ends[of_comma] - commas - 1
        digits[of_comma] -= 1
    # m = Σ_r (the r-th digit from the cell's end)·10^r, the comma skipped
    m = np.zeros(cells, np.int64)
    for r in range(int(digits.max())):
        d = a[np.maximum(ends - 1 - r - (r >= behind), 0)] - np.uint8(48)
        m += np.where(r < digits, d, np.uint8(0)) * _POW10_INT[r]
    val = m / _POW10[decimals]
    val[of_minus] = -val[of_minus]
    return np.ascontiguousarray(val[0::2]), np.ascontiguousarray(val[1::2])


def _read_numeric(text: str, *, sep: str, names: list[str], decimal: str, skiprows: int = 0):
    """Columns *names* of *text* as float64 arrays, parsed by pandas' C reader (exact
    round-trip floats), or None when any cell is not a number or a row has more cells than
    *names* (missing cells and blank lines come back as NaN for the caller to judge)."""
    import pandas as pd

    # the frame's columns are labelled 0, 1, ... (not *names*): string labels cost pandas an
    # Arrow-backed string index per call, ≈ 0.6 of a 2 800-row profile's 1.6 ms; the same
    # C reader and float converter, so the same values
    cols = list(range(len(names)))
    try:
        df = pd.read_csv(
            io.StringIO(text), sep=sep, header=None, names=cols, skiprows=skiprows,
            dtype=np.float64, decimal=decimal, skip_blank_lines=False, engine="c",
            keep_default_na=False, na_values=[""], on_bad_lines="error",
            skipinitialspace=True, index_col=False,
        )  # fmt: skip
    except (ValueError, TypeError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None
    return [df[c].to_numpy(dtype=np.float64) for c in cols]


def _slow_rows(body: list[str], data_start: int):
    pos, val, where = [], [], []
    for k, row in enumerate(body):
        ln = data_start + k + 1
        if not row.strip():
            raise InvalidProfile("empty line inside the measurement data", line=ln)
        cells = row.strip("\r\n").rstrip("\t").split("\t")
        if len(cells) != 2:
            raise InvalidProfile(
                f"expected 'position<TAB>value' (two tab-separated cells), got {len(cells)}",
                line=ln,
            )
        pos.append(_number(cells[0], field="position_mm", line=ln))
        val.append(_number(cells[1], field="radius_deviation_um", line=ln))
        where.append(ln)
    return pos, val, where


def _header_line(lines: list[str], name: str) -> int | None:
    key = next((k for k, (_, n) in DAT_HEADER_FIELDS.items() if n == name), None)
    for j, ln in enumerate(lines):
        if key and ln.startswith(key + "="):
            return j + 1
    return None


def _measured_at(meta: dict[str, Any], lines: list[str]) -> str | None:
    d, t = meta.get("measurement_date"), meta.get("measurement_time")
    if not d:
        return None
    for fmt in ("%d.%m.%Y %H:%M:%S", "%d.%m.%Y %H:%M", "%d.%m.%Y"):
        try:
            stamp = f"{d} {t}".strip() if t and "%H" in fmt else d
            return datetime.strptime(stamp, fmt).isoformat()
        except ValueError:
            continue
    raise InvalidProfile(
        f"date/time {d!r} {t!r} is not DD.MM.YYYY HH:MM:SS",
        field="H04",
        line=_header_line(lines, "measurement_date"),
    )


def _read_csv(text: str) -> RoughnessProfile:
    meta: dict[str, Any] = {}
    k = 0  # 0-based index of the header row
    offset = 0
    n = len(text)
    while offset < n:
        end = text.find("\n", offset)
        end = n if end < 0 else end
        row = text[offset:end]
        if row.strip() and not row.lstrip().startswith("#"):
            break
        body = row.lstrip().lstrip("#").strip()
        if "=" in body:
            key, value = body.split("=", 1)
            meta[key.strip()] = _json_scalar(value.strip(), key.strip(), k + 1)
        k += 1
        offset = end + 1
    if offset >= n:
        raise InvalidProfile("no header row", field="header")
    end = text.find("\n", offset)
    head = text[offset : n if end < 0 else end].strip("\r")
    delim, decimal = sniff_csv_convention(head, error=InvalidProfile)
    header = [h.strip() for h in next(csv.reader([head], delimiter=delim))]
    for need in ("position_mm", "radius_deviation_um"):
        if need not in header:
            raise InvalidProfile(
                f"missing column; header must be position_mm,radius_deviation_um[,track_mm], "
                f"got {','.join(header)!r}",
                field=need,
                line=k + 1,
            )
    ip, ir = header.index("position_mm"), header.index("radius_deviation_um")
    it = header.index("track_mm") if "track_mm" in header else None
    data = "" if end < 0 else text[end + 1 :].rstrip("\r\n\t ")
    # every row has the header's cells: pandas would drop a decimal comma's extra cell of
    # a first row ("67,35,9" under two names) with a warning, and read 35 for 35.9
    check_cell_counts(data.encode("utf-8", "surrogatepass"), delim, len(header),
                      first_line=k + 2, error=InvalidProfile)  # fmt: skip
    cols = _read_numeric(data, sep=delim, names=[f"c{j}" for j in range(len(header))],
                         decimal=decimal) if data else None  # fmt: skip
    if cols is not None and not any(np.isnan(c).any() for c in cols):
        pos, val = cols[ip], cols[ir]
        trk = cols[it] if it is not None else np.empty(0)
        where = np.arange(k + 2, k + 2 + pos.size)
    else:
        pos, val, trk, where = _csv_rows(data, delim, header, (ip, ir, it), k)
    if it is None or len(set(np.asarray(trk).tolist())) <= 1:
        track = [float(trk[0])] if len(trk) else None
        return make_profile(pos, val, metadata=meta, track_mm=track, lines=where)
    # several tracks: each must carry the same positions
    tracks = list(dict.fromkeys(trk))
    pos_a, val_a, trk_a, where_a = map(np.asarray, (pos, val, trk, where))
    first = pos_a[trk_a == tracks[0]]
    rows = []
    for t in tracks:
        sel = trk_a == t
        if pos_a[sel].shape != first.shape or not np.array_equal(pos_a[sel], first):
            bad = where_a[sel][0]
            raise InvalidProfile(
                f"track {t:g} mm does not repeat the positions of track {tracks[0]:g} mm",
                field="track_mm",
                line=int(bad),
            )
        rows.append(val_a[sel])
    return make_profile(
        first, np.vstack(rows), metadata=meta, track_mm=tracks, lines=where_a[trk_a == tracks[0]]
    )


def _csv_rows(data: str, delim: str, header: list[str], idx, k: int):
    """Row by row (the slow path): names the first bad line. Every row must have exactly
    as many cells as the header (an extra cell is what a decimal comma under a ``,``
    header produces); blank lines are skipped."""
    ip, ir, it = idx
    pos, val, trk, where = [], [], [], []
    for j, row in enumerate(csv.reader(io.StringIO(data), delimiter=delim)):
        ln = k + 2 + j
        if not row or not "".join(row).strip():
            continue
        if len(row) != len(header):
            hint = " (a decimal comma? use ';' between cells)" if delim == "," else ""
            raise InvalidProfile(
                f"{len(row)} cells, the header has {len(header)}{hint}",
                field="header",
                line=ln,
            )
        pos.append(_number(row[ip], field="position_mm", line=ln, decimal=delim != ","))
        val.append(_number(row[ir], field="radius_deviation_um", line=ln, decimal=delim != ","))
        if it is not None:
            trk.append(_number(row[it], field="track_mm", line=ln, decimal=delim != ","))
        where.append(ln)
    return pos, val, trk, where


def _json_scalar(s: str, key: str, line: int) -> Any:
    """A ``# key=value`` value: JSON when it parses (nesting bounded), else the text."""
    try:
        return loads_bounded(s, field=key, error=InvalidProfile)
    except InvalidProfile as exc:
        if "nested deeper" in exc.problem:
            raise InvalidProfile(exc.problem, field=key, line=line) from None
        return s


def _read_json(text: str) -> RoughnessProfile:
    doc = loads_bounded(text, field="file", error=InvalidProfile, syntax_field=None)
    if not isinstance(doc, dict):
        raise InvalidProfile("top level must be an object", field="$")
    if "radius_deviation_um" not in doc:
        raise InvalidProfile("missing", field="radius_deviation_um")
    try:
        r = np.asarray(doc["radius_deviation_um"], dtype=float)
    except (TypeError, ValueError):
        raise InvalidProfile(
            "must be a list of numbers (or of lists, one per track)", field="radius_deviation_um"
        ) from None
    if "position_mm" in doc:
        try:
            x = np.asarray(doc["position_mm"], dtype=float)
        except (TypeError, ValueError):
            raise InvalidProfile("must be a list of numbers", field="position_mm") from None
    elif "spacing_mm" in doc:
        dx = doc["spacing_mm"]
        if not isinstance(dx, int | float) or not dx > 0:
            raise InvalidProfile("must be a positive number", field="spacing_mm")
        x = np.arange(r.shape[-1]) * float(dx)
    else:
        raise InvalidProfile("give position_mm (or spacing_mm)", field="position_mm")
    meta = doc.get("metadata") or {}
    if not isinstance(meta, dict):
        raise InvalidProfile("must be an object", field="metadata")
    for key in ("nominal_radius_m", "vehicle", "wheelset", "measured_at"):
        if key in doc:
            meta[key] = doc[key]
    return make_profile(x, r, metadata=meta, track_mm=doc.get("track_mm"))


def _fmt_comma(v: float, decimals: int) -> str:
    return f"{v:.{decimals}f}".replace(".", ",")


def write_profile_dat(profile: RoughnessProfile, *, decimals: int = 1) -> bytes:
    """Write *profile* in the device format (CRLF, decimal comma, GBK unit line, H01–H13).

    Only single-track profiles can be written.  Header values come from ``profile.metadata``
    (the names in :data:`DAT_HEADER_FIELDS`); H11 is the actual number of rows.  Values are
    written with *decimals* decimals (the device uses 1, i.e. 0.1 µm).
    """
    if profile.radius_deviation_um.ndim != 1:
        raise InvalidProfile("the device format holds one track", field="radius_deviation_um")
    meta = dict(profile.metadata)
    meta["declared_points"] = profile.n_samples
    if meta.get("measured_at") and not meta.get("measurement_date"):
        ts = datetime.fromisoformat(str(meta["measured_at"]))
        meta["measurement_date"] = ts.strftime("%d.%m.%Y")
        meta["measurement_time"] = ts.strftime("%H:%M:%S")
    out = ["[HEADER]"]
    for key, (label, name) in DAT_HEADER_FIELDS.items():
        value = meta.get(name, "")
        if isinstance(value, float):
            value = f"{value:g}"
        out.append(f"{key}={label}:\t{'' if value is None else value}")
    out.append("[MeasurementData]")
    out.append("[mm] [\u03bcm]")  # Greek mu: GBK bytes A6 CC, as the device writes
    pdec = 0 if np.allclose(profile.position_mm, np.round(profile.position_mm)) else 3
    # Python floats format ~10x faster than numpy scalars (the same digits)
    xs, rs = profile.position_mm.tolist(), profile.radius_deviation_um.tolist()
    out += [
        f"{x:.{pdec}f}\t{r:.{decimals}f}\t".replace(".", ",") for x, r in zip(xs, rs, strict=True)
    ]
    return ("\r\n".join(out) + "\r\n").encode("gbk", errors="replace")


def write_profile_csv(profile: RoughnessProfile) -> bytes:
    """Write *profile* as CSV (``# key=value`` metadata lines, then the columns)."""
    buf = io.StringIO()
    for key, value in profile.metadata.items():
        if isinstance(value, str | int | float | bool) and key not in ("format",):
            buf.write(f"# {key}={json.dumps(value) if not isinstance(value, str) else value}\n")
    multi = profile.track_mm is not None
    buf.write("position_mm,radius_deviation_um" + (",track_mm" if multi else "") + "\n")
    tracks = profile.tracks()
    for ti, r in enumerate(tracks):
        for x, v in zip(profile.position_mm, r, strict=True):
            row = f"{x:.6g},{v:.6g}"
            if multi:
                row += f",{profile.track_mm[ti]:.6g}"
            buf.write(row + "\n")
    return buf.getvalue().encode("utf-8")


def write_profile_json(profile: RoughnessProfile) -> bytes:
    """Write *profile* as JSON (the shape :func:`read_profile` accepts)."""
    doc: dict[str, Any] = {
        "position_mm": profile.position_mm.tolist(),
        "radius_deviation_um": profile.radius_deviation_um.tolist(),
        "metadata": {k: v for k, v in profile.metadata.items() if k != "format"},
    }
    if profile.track_mm is not None:
        doc["track_mm"] = profile.track_mm.tolist()
    return json.dumps(doc).encode("utf-8")
