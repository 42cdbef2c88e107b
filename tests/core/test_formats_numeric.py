"""The numeric block reader of the profile formats (``_read_numeric``) labels its frame's
columns by position instead of by name (a cheaper index per call): the values, NaN cells and
refusals are those of the reader with named columns (kept here as the reference) on device
blocks, CSV blocks, decimal commas, blank lines, missing and extra cells and bad numbers."""

from __future__ import annotations

import io

import numpy as np
import pytest

from wheelpoly_core.formats import profile_io as pio


def _named(text, *, sep, names, decimal, skiprows=0):
    """The former reader: the frame's columns labelled by *names*."""
    import pandas as pd

    try:
        df = pd.read_csv(
            io.StringIO(text), sep=sep, header=None, names=names, skiprows=skiprows,
            dtype=np.float64, decimal=decimal, skip_blank_lines=False, engine="c",
            keep_default_na=False, na_values=[""], on_bad_lines="error",
            skipinitialspace=True, index_col=False,
        )  # fmt: skip
    except (ValueError, TypeError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None
    return [df[c].to_numpy(dtype=np.float64) for c in names]


def _dat_body(n: int, seed: int) -> str:
    rng = np.random.default_rng(seed)
    v = rng.normal(0, 80, n)
    return "\r\n".join(f"{i}\t{x:.1f}\t".replace(".", ",") for i, x in enumerate(v))


CASES = [
    (_dat_body(2800, 1), "\t", ["p", "v", "x"], ","),
    (_dat_body(5, 2) + "\r\n\r\n7\t1,5\t", "\t", ["p", "v", "x"], ","),  # blank line: NaN
    ("0\t1,25\t\r\n1\t\t\r\n", "\t", ["p", "v", "x"], ","),  # a missing cell
    ("0\t1,2\t3\t4\r\n", "\t", ["p", "v", "x"], ","),  # one cell too many: refused
    ("0\tabc\t\r\n", "\t", ["p", "v", "x"], ","),  # not a number: refused
    ("0.0,1.5,2\n0.5,-1e-3,2\n1.0,0.1234567890123456789,2", ",", ["c0", "c1", "c2"], "."),
    ("0;1,5\n1;2,25", ";", ["c0", "c1"], ","),
    ("1e308,-0.0\n5e-324,2.2250738585072014e-308", ",", ["c0", "c1"], "."),
]


@pytest.mark.parametrize("text,sep,names,decimal", CASES)
def test_positional_columns_read_the_same_values(text, sep, names, decimal):
    ref = _named(text, sep=sep, names=names, decimal=decimal)
    got = pio._read_numeric(text, sep=sep, names=names, decimal=decimal)
    if ref is None:
        assert got is None
        return
    assert got is not None and len(got) == len(ref)
    for a, b in zip(got, ref, strict=True):
        assert a.dtype == b.dtype == np.float64
        # bit for bit, NaN where NaN (the content hash is over these bytes)
        assert a.tobytes() == b.tobytes()


def test_a_device_file_parses_to_the_same_arrays():
    from app import demo

    model = demo.fleet_model()
    spec = model.wheels[3]
    x, r = demo.profile_samples(model, spec, 2)
    data = demo.profile_bytes(x, r, "dat", demo.profile_metadata(model, spec, 2))
    prof = pio.read_profile(data, filename="p.dat")
    text = pio._decode(data)
    body = text[pio._DATA_MARKER_RE.search(text).end() :].split("\n", 2)[2].rstrip("\r\n\t ")
    p, v, _ = _named(body, sep="\t", names=["p", "v", "x"], decimal=",")
    assert prof.position_mm.tobytes() == p.tobytes()
    assert prof.radius_deviation_um.tobytes() == v.tobytes()
