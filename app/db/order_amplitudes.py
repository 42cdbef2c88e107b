"""The ``profile.order_amplitudes_um`` column (migration 0009): every order's amplitude [µm]
of the stored analysis as a compact binary array, so that a forecast reads a profile's
band-order amplitudes without parsing its analysis JSON (≈ 10–20 kB).

Format: little-endian float64, element ``n − 1`` the amplitude of order ``n`` for ``n = 1 …
N`` (N the highest order ≥ 1 of the analysis; 8·N bytes, 320 B for the default 40 orders),
NaN where the analysis has no such order, its amplitude is ``null`` or not finite — exactly
what :func:`band` must report as "this band cannot be read" (None), as the JSON reading
``app.services.forecasts._band_amplitudes`` does. An analysis without orders is the empty
array (every band None).

NULL means "read the analysis JSON": rows written before 0009 by a process of an older
release (a rolling upgrade) and analyses this format cannot represent exactly (a row that is
not a dict, a non-numeric amplitude, an order that is not an integer — the JSON reading then
behaves as it always did). Migration 0009 fills existing rows with its own copy of
:func:`encode` (a test holds the two equal byte for byte).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["MAX_ORDERS", "band", "encode"]

#: Orders beyond this are not stored (NULL: the JSON is read), a guard against odd documents.
MAX_ORDERS = 4_096

_F8 = np.dtype("<f8")


def encode(analysis: Any) -> bytes | None:
    """The column's value for a stored *analysis* document (the parsed JSON, or None), or
    None when the format cannot represent it exactly.

    The amplitude of order n is the last row with ``order == n`` (as the dict the JSON reading
    builds keeps it); orders < 1 are never part of a band (``order_band_low ≥ 1``) and left out.
    """
    try:
        rows = (analysis or {}).get("orders") or []
        amp: dict[int, Any] = {int(o["order"]): o.get("amplitude_um") for o in rows}
    except Exception:
        return None
    n = max((k for k in amp if k >= 1), default=0)
    if n > MAX_ORDERS:
        return None
    out = np.full(n, np.nan, dtype=_F8)
    for k, v in amp.items():
        if k < 1 or v is None:
            continue
        if not isinstance(v, int | float):  # bool is an int, as math.isfinite takes it
            return None
        try:
            if math.isfinite(v):
                out[k - 1] = v
        except OverflowError:  # an integer beyond float64
            return None
    return out.tobytes()


def band(blob: bytes, order_band: tuple[int, int]) -> np.ndarray | None:
    """The amplitudes [µm] of orders ``low … high`` (1 ≤ low ≤ high) from the column's *blob*
    (a read-only float64 array), None when one of them is missing or not finite."""
    low, high = order_band
    if not 1 <= low <= high:
        raise ValueError(f"order band {order_band}: needs 1 ≤ low ≤ high")
    a = np.frombuffer(blob, dtype=_F8)
    if high > a.shape[0]:
        return None
    seg = a[low - 1 : high]
    if not np.isfinite(seg).all():
        return None
    out = seg.astype(np.float64)  # a copy in the native dtype (does not keep the blob)
    out.setflags(write=False)
    return out
