"""Lossless storage of raw samples: named float64 arrays in a compressed ``.npz``.

The content hash is the SHA-256 over a kind tag and each array's name, shape and
little-endian float64 bytes (in a fixed order), so it depends on the samples only, not on
the file format they arrived in or on compression details.
"""

from __future__ import annotations

import hashlib
import io

import numpy as np


def encode(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v, dtype="<f8") for k, v in arrays.items()})
    return buf.getvalue()


def decode(blob: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def content_hash(kind: str, arrays: dict[str, np.ndarray], extra: str = "") -> str:
    h = hashlib.sha256(kind.encode() + b"\0" + extra.encode() + b"\0")
    for name in sorted(arrays):
        a = np.ascontiguousarray(np.asarray(arrays[name], dtype="<f8"))
        h.update(f"{name}:{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()
