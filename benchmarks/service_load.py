"""Load benchmark of the HTTP service on loopback (bounded in requests and in time).

Starts uvicorn on 127.0.0.1 (a free port, one worker, a temporary SQLite database), seeds the
demo fleet (64 wheels, 448 profiles, 112 axle-box recordings) through the ingestion service,
then drives it with concurrent asyncio httpx clients and prints, per scenario, requests/s and
the p50/p99 latency:

- ``GET /api/v1/fleet/health`` full body (200) and as dashboards poll it (If-None-Match → 304);
- ``GET /api/v1/wheels/{key}/health`` over the 64 wheels;
- the two health reads again at a fixed offered rate (open loop, ``--rate``, default the
  500/s target), latency counted from when each request was due;
- ``GET /api/v1/profiles/{id}/figures/order-spectrum|polar`` (16 clients, no ETag: the
  polar figure re-runs the analysis on the stored samples);
- ``POST /api/v1/profiles`` (multipart device ``.dat``, new samples each time, analysed and
  stored on upload);
- profile figures with 64 clients: every figure's first request (cold: no body cached) and
  a mixed stream over those figures (as a dashboard fleet would ask), p50/p99 beside the
  health figures;
- peak server memory per upload size: axle-box CSV recordings of growing size, one at a
  time; before each, the server's peak-RSS mark is reset (``/proc/PID/clear_refs``) and the
  increase of ``VmHWM`` over the RSS before the upload is reported, also as a multiple of
  the body size (Linux only).

Targets on a 2-core machine: ≥ 500 health reads/s with p99 ≤ 50 ms (64 clients), ≥ 50 profile
uploads/s. The load generator shares the machine with the server, so the figures are a lower
bound of what the server alone sustains; the baseline line (``GET /healthz``, no database)
measures the same path without the application's work, for a ratio in the same run.

Usage::

    python benchmarks/service_load.py [--clients 64] [--requests 3000] [--seconds 20]
                                      [--uploads 300] [--upload-clients 8] [--rate 500]
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import io
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def seed(data_dir: Path, url: str) -> tuple[dict[str, str], list[str], float]:
    """Migrate, load the demo fleet, create keys; return (keys, wheel url keys, seconds)."""
    from app import demo
    from app.core.config import Settings
    from app.db.migrate import upgrade
    from app.db.session import make_engine, make_sessionmaker
    from app.services.keys import create_key

    settings = Settings(data_dir=data_dir, database_url=url)
    upgrade(url)
    engine = make_engine(url)
    factory = make_sessionmaker(engine)
    t0 = time.perf_counter()
    demo.load_demo(factory, settings)
    dt = time.perf_counter() - t0
    with factory() as session:
        keys = {r: create_key(session, r, name=f"bench {r}") for r in ("reader", "uploader")}
    engine.dispose()
    model = demo.fleet_model()
    wheels = [f"{w.trainset}.{w.car}.{w.axle}.{w.side}" for w in model.wheels]
    return keys, wheels, dt


def upload_bodies(n: int) -> list[tuple[dict, bytes]]:
    """``n`` new profiles (demo wheels at new mileages): form fields and device bytes."""
    from app import demo

    model = demo.fleet_model()
    out = []
    base = model.mileages_km[-1]
    extra = tuple(base + 500.0 * (k + 1) for k in range(-(-n // len(model.wheels))))
    model2 = dataclasses.replace(model, mileages_km=extra)
    for j in range(len(extra)):
        for spec in model2.wheels:
            if len(out) == n:
                return out
            x, r = demo.profile_samples(model2, spec, j)
            data = demo.profile_bytes(x, r, "dat", demo.profile_metadata(model2, spec, j))
            fields = {
                "trainset": spec.trainset,
                "car": str(spec.car),
                "axle": str(spec.axle),
                "side": spec.side,
                "measured_at": model2.measured_at(spec, extra[j]).isoformat(),
                "mileage_km": f"{model2.odometer_km(extra[j]):.0f}",
                "radius_m": f"{spec.radius_m}",
            }
            out.append((fields, data))
    return out


@dataclasses.dataclass
class Result:
    name: str
    n: int
    seconds: float
    latencies_ms: list[float]
    statuses: dict[int | str, int]

    def line(self) -> str:
        lat = sorted(self.latencies_ms)
        p50 = float(np.percentile(lat, 50))
        p99 = float(np.percentile(lat, 99))
        rate = self.n / self.seconds
        st = ", ".join(f"{k}×{v}" for k, v in sorted(self.statuses.items(), key=str))
        return (
            f"{self.name:<44} {rate:8.1f} req/s   p50 {p50:6.1f} ms   p99 {p99:6.1f} ms"
            f"   ({self.n} requests in {self.seconds:.1f} s; {st})"
        )


class Connection:
    """A minimal HTTP/1.1 keep-alive client (the load generator shares the two cores with
    the server: httpx costs several times more CPU per request than this). A response with
    ``Connection: close`` (the server's connection age limit) closes the socket; the next
    request opens a new one, as any HTTP client does."""

    def __init__(self, host: str, port: int):
        self.host, self.port = host, port
        self.reader = self.writer = None
        self.connects = 0

    async def get(self, path: str, headers: dict[str, str]) -> int:
        return await self.request("GET", path, headers)

    async def post(self, path: str, headers: dict[str, str], body: bytes) -> int:
        """POST a body encoded beforehand (*headers* give its Content-Type)."""
        return await self.request("POST", path, headers, body)

    async def request(self, method: str, path: str, headers: dict[str, str],
                      body: bytes = b"") -> int:  # fmt: skip
        if self.writer is None:
            self.reader, self.writer = await asyncio.open_connection(self.host, self.port)
            self.connects += 1
        head = "".join(f"{k}: {v}\r\n" for k, v in headers.items())
        if body or method != "GET":
            head += f"Content-Length: {len(body)}\r\n"
        self.writer.write(
            f"{method} {path} HTTP/1.1\r\nHost: {self.host}\r\n{head}\r\n".encode() + body
        )
        raw = await self.reader.readuntil(b"\r\n\r\n")
        lines = raw.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        length, close = 0, False
        for line in lines[1:]:
            name, _, value = line.partition(":")
            name = name.lower()
            if name == "content-length":
                length = int(value)
            elif name == "connection" and "close" in value.lower():
                close = True
            elif name == "transfer-encoding" and "chunked" in value.lower():
                raise RuntimeError("chunked responses are not supported by this client")
        if length:
            await self.reader.readexactly(length)
        if close:
            await self.close()
        return status

    async def close(self):
        if self.writer is not None:
            self.writer.close()
            await self.writer.wait_closed()
            self.reader = self.writer = None


async def run_load(
    name, base, make_request, *, clients, total, max_seconds, rate: float | None = None
) -> Result:
    """``clients`` workers share ``total`` requests; stop early after ``max_seconds``.

    Closed loop by default (each client sends its next request when the last one is
    answered). With ``rate`` [requests/s] it is open loop: request i is due at i/rate, the
    first free client sends it, and its latency counts from when it was due (queueing
    included, no coordinated omission).

    ``make_request(conn, i, rng)`` returns the status code; ``conn`` is a keep-alive
    :class:`Connection` or, for uploads (``make_request.httpx = True``), an httpx client.
    """
    import httpx

    latencies: list[float] = []
    statuses: dict[int | str, int] = {}
    counter = iter(range(total))
    deadline = time.perf_counter() + max_seconds
    host, port = base.removeprefix("http://").split(":")
    use_httpx = getattr(make_request, "httpx", False)
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)

    async def worker(w: int, http):
        rng = random.Random(w)
        conn = http if use_httpx else Connection(host, int(port))
        try:
            for i in counter:
                if time.perf_counter() > deadline:
                    return
                t0 = time.perf_counter()
                if rate is not None:
                    due = t_start + i / rate
                    if due > t0:
                        await asyncio.sleep(due - t0)
                    t0 = due
                try:
                    code = await asyncio.wait_for(make_request(conn, i, rng), timeout=10.0)
                except (httpx.HTTPError, OSError, asyncio.IncompleteReadError, TimeoutError) as exc:
                    code = type(exc).__name__  # counted, with its latency
                    if not use_httpx:
                        await conn.close()
                latencies.append((time.perf_counter() - t0) * 1e3)
                statuses[code] = statuses.get(code, 0) + 1
        finally:
            if not use_httpx:
                await conn.close()

    t_start = time.perf_counter()
    async with httpx.AsyncClient(base_url=base, limits=limits, timeout=10.0) as http:
        t_start = time.perf_counter()
        await asyncio.gather(*(worker(w, http) for w in range(clients)))
        elapsed = time.perf_counter() - t_start
    return Result(name, len(latencies), elapsed, latencies, statuses)


async def scenarios(base: str, keys: dict, wheels: list[str], args) -> list[Result]:
    import httpx

    reader = {"X-API-Key": keys["reader"]}
    uploader = {"X-API-Key": keys["uploader"]}
    async with httpx.AsyncClient(base_url=base) as http:
        r = await http.get("/api/v1/fleet/health", headers=reader)
        r.raise_for_status()
        etag = r.headers.get("etag")
        n_wheels = len(r.json().get("wheels", []))
        profile_ids = []
        for key in wheels[:8]:
            listed = await http.get(f"/api/v1/wheels/{key}/profiles", headers=reader)
            profile_ids += [p["id"] for p in listed.json()]
    print(f"fleet health: {n_wheels} wheels, {len(r.content)} bytes, ETag {etag}")

    async def healthz(conn, i, rng):
        return await conn.get("/healthz", {})

    async def fleet(conn, i, rng):
        return await conn.get("/api/v1/fleet/health", reader)

    async def fleet_304(conn, i, rng):
        return await conn.get("/api/v1/fleet/health", {**reader, "If-None-Match": etag})

    async def wheel(conn, i, rng):
        return await conn.get(f"/api/v1/wheels/{rng.choice(wheels)}/health", reader)

    common = {"clients": args.clients, "total": args.requests, "max_seconds": args.seconds}
    results = []
    # warm-up (connections, caches, imports), not reported; then the baseline
    await run_load("warm-up", base, wheel, clients=args.clients, total=300, max_seconds=10)
    results.append(await run_load("baseline GET /healthz (no database)", base, healthz, **common))
    results.append(
        await run_load("GET /api/v1/fleet/health (200, full body)", base, fleet, **common)
    )
    results.append(
        await run_load("GET /api/v1/fleet/health (If-None-Match, 304)", base, fleet_304, **common)
    )
    results.append(await run_load("GET /api/v1/wheels/{key}/health", base, wheel, **common))
    if args.rate:
        for label, fn in (("wheels/{key}/health", wheel), ("fleet/health 304", fleet_304)):
            results.append(
                await run_load(
                    f"open loop {args.rate:g}/s: {label}",
                    base,
                    fn,
                    clients=args.clients,
                    total=min(args.requests, int(args.rate * args.seconds)),
                    max_seconds=args.seconds,
                    rate=args.rate,
                )
            )

    async def figure(conn, i, rng):
        pid = rng.choice(profile_ids)
        kind = rng.choice(("order-spectrum", "polar"))
        return await conn.get(f"/api/v1/profiles/{pid}/figures/{kind}", reader)

    results.append(
        await run_load(
            "GET profile figures (order-spectrum|polar)",
            base,
            figure,
            clients=16,
            total=min(args.requests, 600),
            max_seconds=args.seconds,
        )
    )

    # profile figures under 64 clients: first the cold requests (each figure once), then a
    # mixed stream over the same figures
    fig_paths = [
        f"/api/v1/profiles/{pid}/figures/{kind}"
        for pid in sorted(set(profile_ids))
        for kind in ("order-spectrum", "polar", "third-octave")
    ]

    async def figure_cold(conn, i, rng):
        return await conn.get(fig_paths[i % len(fig_paths)], reader)

    async def figure_mixed(conn, i, rng):
        return await conn.get(rng.choice(fig_paths), reader)

    results.append(
        await run_load(
            f"GET profile figures, cold ({len(fig_paths)} distinct, 64 clients)",
            base,
            figure_cold,
            clients=64,
            total=len(fig_paths),
            max_seconds=args.seconds,
        )
    )
    results.append(
        await run_load(
            "GET profile figures, mixed (64 clients)",
            base,
            figure_mixed,
            clients=64,
            total=min(args.requests, 1200),
            max_seconds=args.seconds,
        )
    )

    bodies = upload_bodies(args.uploads)

    async def upload(http, i, rng):
        fields, data = bodies[i]
        files = {"file": (f"bench-{i}.dat", data, "application/octet-stream")}
        resp = await http.post("/api/v1/profiles", data=fields, files=files, headers=uploader)
        return resp.status_code

    upload.httpx = True

    results.append(
        await run_load(
            f"POST /api/v1/profiles ({args.upload_clients} clients, .dat)",
            base,
            upload,
            clients=args.upload_clients,
            total=len(bodies),
            max_seconds=args.seconds,
        )
    )
    return results


def _proc_kb(pid: int, field: str) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def recording_csv(seconds: float, fs: float = 5000.0) -> bytes:
    """An axle-box CSV (time_s, accel_g, speed_kmh) of *seconds* at *fs* (≈ 45 bytes/row)."""
    n = int(seconds * fs)
    t = np.arange(n) / fs
    a = 5.0 * np.sin(2 * np.pi * 150.0 * t) + np.random.default_rng(n).normal(0, 0.3, n)
    buf = io.StringIO()
    buf.write("time_s,accel_g,speed_kmh\n")
    np.savetxt(buf, np.column_stack([t, a, np.full(n, 250.0)]), fmt="%.6f,%.5f,%.1f")
    return buf.getvalue().encode()


async def upload_memory(base: str, keys: dict, pid: int, seconds_list) -> list[str]:
    """Peak server RSS increase per axle-box upload size (Linux /proc)."""
    import httpx

    if _proc_kb(pid, "VmHWM") is None:
        return ["peak memory: /proc not available, skipped"]
    lines = []
    async with httpx.AsyncClient(base_url=base, timeout=120) as http:
        # (the first upload of the first size also pays the parsers' lazy imports: a small
        # unreported upload first)
        for k, secs in enumerate([2.0, *seconds_list]):
            data = recording_csv(secs)
            fields = {
                "trainset": "BENCH-MEM",
                "car": "1",
                "axle": str(1 + k % 4),
                "side": "L",
                "measured_at": "2026-12-01T08:00:00Z",
                "mileage_km": str(1000 + k),
            }
            await asyncio.sleep(0.5)
            rss0 = _proc_kb(pid, "VmRSS")
            try:
                Path(f"/proc/{pid}/clear_refs").write_text("5")  # reset the peak-RSS mark
            except OSError:
                pass
            t0 = time.perf_counter()
            r = await http.post(
                "/api/v1/axlebox-recordings",
                data=fields,
                files={"file": (f"mem-{k}.csv", data, "text/csv")},
                headers={"X-API-Key": keys["uploader"]},
            )
            dt = time.perf_counter() - t0
            peak = _proc_kb(pid, "VmHWM")
            grow_mb = max(0, peak - rss0) / 1024
            body_mb = len(data) / 2**20
            if k == 0:
                continue
            lines.append(
                f"upload {body_mb:6.1f} MB CSV ({secs:g} s at 5 kHz): {r.status_code}, "
                f"{dt:5.2f} s, peak RSS +{grow_mb:7.1f} MB = {grow_mb / body_mb:5.1f} × body "
                f"(RSS before {rss0 / 1024:.0f} MB)"
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clients", type=int, default=64)
    parser.add_argument("--requests", type=int, default=3000, help="per read scenario")
    parser.add_argument("--seconds", type=float, default=20.0, help="cap per scenario")
    parser.add_argument("--uploads", type=int, default=300)
    parser.add_argument("--upload-clients", type=int, default=8)
    parser.add_argument(
        "--rate", type=float, default=500.0, help="open-loop read rate [1/s] (0: skip)"
    )
    parser.add_argument(
        "--memory-seconds",
        default="10,40,160",
        help="axle-box upload lengths [s at 5 kHz] for the peak-memory lines ('' to skip)",
    )
    args = parser.parse_args(argv)
    sys.stdout.reconfigure(line_buffering=True)

    with tempfile.TemporaryDirectory(prefix="wheelpoly-bench-") as tmp:
        data_dir = Path(tmp)
        url = f"sqlite:///{data_dir / 'bench.db'}"
        keys, wheels, t_seed = seed(data_dir, url)
        print(f"demo fleet seeded through the ingest service in {t_seed:.1f} s")
        port = free_port()
        env = dict(os.environ, WHEELPOLY_DATABASE_URL=url, WHEELPOLY_DATA_DIR=str(data_dir))
        # the server's own log (tracebacks under overload) goes to a file, not the report
        log = open(data_dir / "uvicorn.log", "w")
        cmd = [
            sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory",
            "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning",
            "--no-access-log",
        ]  # fmt: skip
        server = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            import httpx

            base = f"http://127.0.0.1:{port}"
            deadline = time.monotonic() + 60
            while True:
                try:
                    if httpx.get(base + "/healthz", timeout=1.0).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.monotonic() > deadline or server.poll() is not None:
                    print("uvicorn did not start", file=sys.stderr)
                    return 1
                time.sleep(0.2)
            print(
                f"uvicorn on 127.0.0.1:{port}, 1 worker, SQLite; {args.clients} concurrent "
                f"clients, ≤ {args.requests} requests or {args.seconds:g} s per scenario"
            )
            results = asyncio.run(scenarios(base, keys, wheels, args))
            secs = [float(x) for x in args.memory_seconds.split(",") if x.strip()]
            memory = asyncio.run(upload_memory(base, keys, server.pid, secs)) if secs else []
        finally:
            server.terminate()
            try:
                server.wait(10)
            except subprocess.TimeoutExpired:
                server.kill()
            log.close()
            errors = (data_dir / "uvicorn.log").read_text(errors="replace").count("Traceback")
            print(f"server log: {errors} traceback(s)")
    print()
    for r in results:
        print(r.line())
    base_rate = results[0].n / results[0].seconds
    print()
    for r in results[1:]:
        print(f"{r.name:<44} {r.n / r.seconds / base_rate:6.2f} × baseline throughput")
    print()
    for line in memory:
        print(line)
    print("targets: health reads ≥ 500 req/s with p99 ≤ 50 ms; profile uploads ≥ 50/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
