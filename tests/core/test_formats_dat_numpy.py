"""The device block's numpy reader (``_dat_rows_numpy``) gives pandas' arrays bit for bit.

The reference is the pandas reader it stands in front of (``_pandas_rows``: ``_read_numeric``
with the checks of ``_fast_rows``, the reader before) and ``float()`` of each cell: on random
well-formed blocks (1-13 digits a cell, signs, commas, LF and CRLF rows with and without the
trailing TAB), on signed zeros and on the real device records in ``shared/reference``. Every
block it does not read exactly (anything but ``[-]D+[,D+]`` cells) is left to pandas (None),
so every error message stays.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from wheelpoly_core.formats import profile_io as pio


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype == np.float64 and a.shape == b.shape and a.tobytes() == b.tobytes()


def _cell(rng: random.Random) -> str:
    digits = "".join(rng.choice("0123456789") for _ in range(rng.randint(1, 13)))
    if len(digits) > 1 and rng.random() < 0.6:
        k = rng.randint(1, len(digits) - 1)
        digits = f"{digits[:k]},{digits[k:]}"
    return ("-" if rng.random() < 0.4 else "") + digits


@pytest.mark.parametrize("seed", range(40))
def test_random_blocks_read_as_pandas_and_float_read_them(seed):
    rng = random.Random(seed)
    rows = [
        f"{_cell(rng)}\t{_cell(rng)}" + ("\t" if rng.random() < 0.5 else "")
        for _ in range(rng.randint(1, 300))
    ]
    body = ("\r\n" if seed % 2 else "\n").join(rows).rstrip("\r\n\t ")
    got = pio._dat_rows_numpy(body)
    ref = pio._pandas_rows(body)
    assert got is not None and ref is not None
    assert _same(got[0], ref[0]) and _same(got[1], ref[1])
    cells = [float(c.replace(",", ".")) for r in rows for c in r.rstrip("\t").split("\t")]
    assert got[0].tolist() == cells[0::2] and got[1].tolist() == cells[1::2]
    assert got[0].flags.c_contiguous and got[1].flags.c_contiguous


def test_signed_zeros_and_leading_zeros():
    body = "-0\t-0,0\r\n0\t00,050\t\r\n007\t-12,5"
    got, ref = pio._dat_rows_numpy(body), pio._pandas_rows(body)
    assert _same(got[0], ref[0]) and _same(got[1], ref[1])
    assert np.signbit(got[0]).tolist() == [True, False, False]
    assert np.signbit(got[1]).tolist() == [True, False, True]
    assert got[1].tolist() == [-0.0, 0.05, -12.5]


@pytest.mark.parametrize(
    "body",
    [
        "1\t2\n\n3\t4",  # blank row
        "1\t2\t3",  # three cells
        "1\t2\n3",  # one cell
        "1,2,3\t4",  # two commas
        "1\t\t2",
        "\t1\t2",
        "1.5\t2",  # decimal point
        "1\t2\r3\t4",  # CR alone
        "1\t2\r\r\n3\t4",
        "1\t2\t\t\n3\t4",
        "+1\t2",
        "1\t2 ",
        " 1\t2",
        "1e3\t2",
        "1\t-",
        "-\t2",
        "--1\t2",
        "1-\t2",
        "1,\t2",
        ",1\t2",
        "-,1\t2",
        "1234567890123456\t1",  # 16 bytes: beyond the exact integers
        "µ1\t2",
        "",
    ],
)
def test_other_blocks_are_left_to_pandas(body):
    assert pio._dat_rows_numpy(body) is None


def test_real_records_read_as_before(shared_reference):
    files = sorted((shared_reference / "wheel_roughness_dat").glob("*.dat"))
    assert len(files) == 30
    for f in files:
        text = pio._decode(f.read_bytes())
        body = text[text.index("[mm]") :].split("\n", 1)[1].rstrip("\r\n\t ")
        got, ref = pio._dat_rows_numpy(body), pio._pandas_rows(body)
        assert got is not None and ref is not None, f.name
        assert _same(got[0], ref[0]) and _same(got[1], ref[1]), f.name
