"""``_decode`` decodes a device export's ASCII block after its unit line as ASCII and only
the part before it with the codecs: the text is the one the whole-file codec chain gives
(kept here as the reference) on device files, BOMs, CR-only files, UTF-8 and Latin-1 units,
non-ASCII bytes after the unit line, cuts next to a GBK lead byte and random byte changes."""

from __future__ import annotations

import random

import pytest

from wheelpoly_core.formats import profile_io as pio
from wheelpoly_core.formats.csv_convention import universal_newlines


def _whole(data: bytes) -> str:
    """The decoder before: the whole file through UTF-8, else GBK, else Latin-1."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    for enc in ("utf-8", "gbk"):
        try:
            return universal_newlines(data.decode(enc))
        except UnicodeDecodeError:
            continue
    return universal_newlines(data.decode("latin-1"))


def _device_file() -> bytes:
    head = "[HEADER]\r\nH01=Project No.:\t1\r\nH11=Measurement points:\t40\r\n"
    rows = "".join(f"{i}\t{(i % 7) - 3},{i % 10}\t\r\n" for i in range(40))
    return head.encode() + b"[MeasurementData]\r\n[mm] [\xa6\xccm]\r\n" + rows.encode()


D = _device_file()
K = D.index(b"[MeasurementData]")
VARIANTS = [
    D,
    b"\xef\xbb\xbf" + D,
    D.replace(b"\r\n", b"\r"),
    D.replace(b"\r\n", b"\n"),
    D.replace(b"\xa6\xcc", "µ".encode()),  # UTF-8 unit line
    D.replace(b"\xa6\xcc", b"\xb5"),  # Latin-1
    D[:K] + b"[MeasurementData]",
    D[:K] + b"[MeasurementData]\r\n",
    D[:K] + b"[MeasurementData]\r\n[mm] [\xa6\xccm]\r\n",
    D.replace(b"[mm] [\xa6\xccm]\r\n", b""),  # no unit line: the cut falls after a data row
    D + b"\xa6",  # a GBK lead byte at the end
    D + "µ".encode(),
    D.replace(b"\xa6\xcc", b"\xa6\n"),  # a lead byte just before the cut's LF
    D.replace(b"H01=", "H01=é".encode()),
    D.replace(b"H01=", b"H01=\xe9"),
    D.replace(b"1\t", b"1\xa6\xcc\t", 1),
]


@pytest.mark.parametrize("data", VARIANTS)
def test_the_text_is_the_whole_file_decode(data):
    assert pio._decode(data) == _whole(data)


def test_random_byte_changes_decode_as_the_whole_file():
    rng = random.Random(11)
    for _ in range(400):
        b = bytearray(D)
        i = rng.randrange(len(b)) if rng.random() < 0.5 else rng.randrange(K - 10, K + 40)
        b[i] = rng.randrange(256)
        assert pio._decode(bytes(b)) == _whole(bytes(b))


def test_line_break_counts_are_the_byte_counts():
    from wheelpoly_core.formats.csv_convention import count_line_breaks

    rng = random.Random(12)
    cases = [b"", b"\r", b"\n", b"\r\n", b"a\rb\nc\r\n", b"\r\r\n\n\r", D]
    cases.append(D.replace(b"\r\n", b"\r"))
    cases += [bytes(rng.choice(b"\r\nab") for _ in range(rng.randint(0, 60))) for _ in range(300)]
    for data in cases:
        lf, cr, crlf = data.count(b"\n"), data.count(b"\r"), data.count(b"\r\n")
        assert count_line_breaks(data) == lf + cr - crlf
        old = data if cr == crlf else data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        assert universal_newlines(data) == old
        text = data.decode("latin-1")
        assert universal_newlines(text) == old.decode("latin-1")
        assert pio._decode(data) == _whole(data)
