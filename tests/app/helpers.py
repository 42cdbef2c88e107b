"""Synthetic measurements for the service tests (numpy; no shared data)."""

from __future__ import annotations

import io
import math
import time

import numpy as np

RADIUS_M = 0.43
N = 1024


def profile_csv(
    order: int = 20, amplitude_um: float = 10.0, *, radius_m: float = RADIUS_M, n: int = N,
    seed: int | None = None, extra: float = 0.0,
) -> bytes:  # fmt: skip
    """One revolution (circumference 2πR) with a sine of *order*, as the contract's CSV.

    r(x) = a·sin(2π·order·x/C) (+ a small seeded noise when *seed* is given, so different
    seeds give different content), x = k·C/n.
    """
    c_mm = 2 * math.pi * radius_m * 1e3
    x = np.arange(n) * c_mm / n
    r = amplitude_um * np.sin(2 * np.pi * order * x / c_mm) + extra
    if seed is not None:
        r = r + np.random.default_rng(seed).normal(0, 0.05, n)
    lines = ["position_mm,radius_deviation_um"] + [
        f"{float(a)!r},{float(b)!r}" for a, b in zip(x, r, strict=True)
    ]
    return ("\n".join(lines) + "\n").encode()


def recording_csv(rms_g: float = 5.0, *, fs: float = 2000.0, seconds: float = 6.0,
                  speed_kmh: float = 200.0, seed: int = 0) -> bytes:  # fmt: skip
    """A sine of RMS *rms_g* [g] at 150 Hz (plus 1 % noise): every 2 s window's RMS ≈ rms_g."""
    t = np.arange(int(fs * seconds)) / fs
    a = rms_g * math.sqrt(2) * np.sin(2 * np.pi * 150.0 * t)
    a = a + np.random.default_rng(seed).normal(0, 0.01 * rms_g, t.size)
    buf = io.StringIO()
    buf.write("time_s,accel_g,speed_kmh\n")
    for ti, ai in zip(t, a, strict=True):
        buf.write(f"{float(ti)!r},{float(ai)!r},{float(speed_kmh)!r}\n")
    return buf.getvalue().encode()


def form(trainset="CR400-0101", car=1, axle=4, side="L", measured_at="2026-12-01T08:00:00Z",
         mileage_km=12000.0, **extra) -> dict[str, str]:  # fmt: skip
    d = {"trainset": trainset, "car": str(car), "axle": str(axle), "side": side,
         "measured_at": measured_at, "mileage_km": str(mileage_km)}  # fmt: skip
    d.update({k: str(v) for k, v in extra.items()})
    return d


def level_db(amplitude_um: float) -> float:
    """Order level of a sine of amplitude a: 20·log10(a/√2 / 1 µm) (analytics.md)."""
    return 20 * math.log10(amplitude_um / math.sqrt(2))


def upload_order20(client, auth, trainset: str, axle: int, mileage_km: float, amp: float,
                   seed: int, day: int) -> None:  # fmt: skip
    """Upload a profile of wheel ``trainset/1/axle/L``: order 20 at *amp* µm (seeded noise),
    at *mileage_km*, measured on day *day* of 2026 (08:00 UTC); asserts the 201."""
    r = client.post(
        "/api/v1/profiles",
        files={"file": ("p.csv", profile_csv(20, amp, seed=seed))},
        data=form(trainset=trainset, car=1, axle=axle, side="L", mileage_km=mileage_km,
                  measured_at=f"2026-0{1 + day // 28}-{1 + day % 28:02d}T08:00:00Z"),
        headers=auth("uploader"),
    )  # fmt: skip
    assert r.status_code == 201, r.text


def wait_for(predicate, what: str, timeout_s: float = 60.0, poll_s: float = 0.05):
    """*predicate*'s first true value, polled every *poll_s*: a wait on a state, not on a time
    (the bound only stops a hung test, naming *what* it waited for)."""
    deadline = time.monotonic() + timeout_s
    while not (value := predicate()):
        assert time.monotonic() < deadline, f"still waiting for {what}"
        time.sleep(poll_s)
    return value
