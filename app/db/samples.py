"""Lossless storage of raw samples: named float64 arrays, byte-shuffled and deflated.

Blob layout (``WPS1``)::

    b"WPS1\\n" + header (JSON, one line) + b"\\n" + zlib(shuffled bytes of all arrays)

The header lists ``{"name", "shape"}`` per array in storage order. Each array is stored as
little-endian float64 with its bytes *shuffled* (all first bytes of the values, then all
second bytes, ...): sign/exponent bytes and the low mantissa bytes of measured data
(decimal readings, uniform positions) repeat a lot, so deflate finds them in long runs.
The shuffle is a reversible permutation of the bytes, hence bit-exact.

Why not ``np.savez_compressed``: its zip container and level-6 deflate cost ≈ 3.8 ms for a
2 800-point profile (9.9 kB); shuffle + deflate level 3 costs ≈ 0.5 ms and gives ≈ 6 kB
(level 3 beat level 1 in time and size on the demo profiles). Blobs written by earlier
versions (``.npz``, zip magic ``PK``) still decode.

The content hash is the SHA-256 over a kind tag and each array's name, shape and
little-endian float64 bytes (in a fixed order), so it depends on the samples only, not on
the file format they arrived in or on how they are compressed.
"""

from __future__ import annotations

import hashlib
import io
import json
import zlib

import numpy as np

MAGIC = b"WPS1\n"
#: deflate level (3: faster *and* smaller than 1 on shuffled profile data)
LEVEL = 3


def _f8(a) -> np.ndarray:
    # note: at least 1-d (as the hash has always seen a 0-d value); encode keeps the shape
    return np.ascontiguousarray(a, dtype="<f8")


def encode(arrays: dict[str, np.ndarray]) -> bytes:
    """Lossless blob of named float64 arrays (see the module docstring for the layout)."""
    header = []
    chunks = []
    for name, v in arrays.items():
        shape = np.shape(v)
        header.append({"name": name, "shape": list(shape)})
        # (n, 8) bytes → (8, n): byte k of every value together
        chunks.append(_f8(v).reshape(-1).view(np.uint8).reshape(-1, 8).T.tobytes())
    head = json.dumps({"arrays": header}, separators=(",", ":")).encode()
    return MAGIC + head + b"\n" + zlib.compress(b"".join(chunks), LEVEL)


def decode(blob: bytes) -> dict[str, np.ndarray]:
    """The arrays of a blob from :func:`encode` (or a legacy ``.npz``)."""
    if not blob.startswith(MAGIC):
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    end = blob.index(b"\n", len(MAGIC))
    header = json.loads(blob[len(MAGIC) : end])
    body = zlib.decompress(blob[end + 1 :])
    out: dict[str, np.ndarray] = {}
    pos = 0
    for item in header["arrays"]:
        shape = tuple(item["shape"])
        n = int(np.prod(shape, dtype=np.int64))
        raw = np.frombuffer(body, dtype=np.uint8, count=8 * n, offset=pos)
        pos += 8 * n
        out[item["name"]] = raw.reshape(8, n).T.copy().view("<f8").reshape(shape)
    if pos != len(body):
        raise ValueError(f"sample blob: {len(body) - pos} bytes left over")
    return out


def content_hash(kind: str, arrays: dict[str, np.ndarray], extra: str = "") -> str:
    h = hashlib.sha256(kind.encode() + b"\0" + extra.encode() + b"\0")
    for name in sorted(arrays):
        a = _f8(arrays[name])
        h.update(f"{name}:{a.shape}\0".encode())
        h.update(a.data)
    return h.hexdigest()
