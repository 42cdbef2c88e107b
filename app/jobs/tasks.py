"""The forecast job: claim, fan out one task per bogie (several bogies per task in a large
screening job: ``task_size``; per car in ``full`` mode), write each
result as it arrives, finish; and the lease that makes recovery exactly-once.

The coordinator (:func:`run_forecast_job`) runs in the service process; the tasks
(:func:`forecast_group`) are pure functions of plain data, so an in-process thread pool or a
Dask cluster can run them (``executor``: anything with ``submit(fn, *args)`` returning a
future, and ``as_completed(futures, timeout)``).

Lease (docs/decisions/forecast_jobs.md): a job is *claimed* by one compare-and-set UPDATE
(``status='queued'`` → ``running`` with ``lease_owner`` = this process, ``attempts + 1``);
every result written refreshes ``heartbeat_at`` under ``lease_owner = me``; a job whose
heartbeat is older than ``forecast_lease_s`` is taken over by another compare-and-set UPDATE
(re-queued once; failed on its second interruption). The same statements work on SQLite
(one writer at a time) and PostgreSQL (row lock, the WHERE re-checked after the wait), so two
processes recovering together cannot both take a job. Results are unique per (job, wheel): a
resumed job computes only the wheels without one.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import socket
import threading
import time
import uuid
from collections import defaultdict, deque
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

import numpy as np
from sqlalchemy.orm import sessionmaker

from app.core.config import Settings
from app.db import json_codec
from app.db import repositories as repo
from app.db.base import utcnow
from app.db.models import ForecastJob, Wheel
from app.db.session import writing
from app.jobs.progress import JobProgress
from app.services import forecasts as fsvc
from app.services.health import refresh_health, refresh_health_many
from app.services.shape_choice import candidate_shapes

__all__ = [
    "MAX_ATTEMPTS",
    "OWNER",
    "claim",
    "forecast_group",
    "group_wheels",
    "job_outcome",
    "recover_stale",
    "run_fleet_forecast_now",
    "run_forecast_job",
]

log = logging.getLogger("wheelpoly.jobs")
#: This process's lease owner id.
OWNER = f"{socket.gethostname()[:30]}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
#: A job interrupted this many times is failed instead of re-queued.
MAX_ATTEMPTS = 2
#: Results are written in transactions of this many wheels (or every WRITE_EVERY_S)
WRITE_BATCH = 256
WRITE_EVERY_S = 2.0


class Cancelled(Exception):
    """The job was cancelled or its lease was lost while it ran."""


def group_wheels(wheels: list[Any], mode: str) -> list[list[Any]]:
    """One group per bogie (axles 1–2, 3–4, … of a car) in ``screening`` mode, per car in
    ``full`` mode (the time-domain loop simulates the whole car); in fleet order."""
    groups: dict[tuple, list] = defaultdict(list)
    for w in wheels:
        bogie = None if mode == "full" else (w.axle - 1) // 2 if w.axle >= 1 else 0
        groups[(w.trainset, w.car, bogie)].append(w)
    return [groups[k] for k in sorted(groups, key=lambda k: (k[0], k[1], k[2] or 0))]


#: Most wheels per forecast or held-out-records task of a large screening job, and the
#: fewest tasks a job is split into before its tasks grow past one bogie (or
#: ``RECORDS_CHUNK`` wheels): Dask's cost per task (the scheduler's transitions, the
#: worker's bookkeeping, a round trip per result fetched) was ≈ a third of a fleet job's CPU
#: with one bogie per task (docs/decisions/fleet.md, "Dask's share, cut").
TASK_WHEELS_MAX = 32
TASK_SPLIT = 16


def task_size(n_wheels: int, smallest: int) -> int:
    """Wheels per task for a job of *n_wheels*: *smallest* up to ``TASK_SPLIT`` × it, then
    ``n_wheels // TASK_SPLIT`` (at least ``TASK_SPLIT`` tasks) up to ``TASK_WHEELS_MAX``."""
    return max(smallest, min(TASK_WHEELS_MAX, n_wheels // TASK_SPLIT))


#: Tasks a job keeps submitted and not yet collected: ``IN_FLIGHT_PER_SLOT`` × the tasks the
#: executor runs at once (``slots``), at least ``IN_FLIGHT_MIN``. The rest are submitted as
#: results come back, so neither the coordinator's process (which also hosts the scheduler of
#: a local cluster) nor the scheduler holds the payloads of a 64 000-wheel job's 2 000 tasks
#: at once, while every worker always has the next task queued.
IN_FLIGHT_PER_SLOT = 4
IN_FLIGHT_MIN = 16


def in_flight(executor) -> int:
    """Tasks a job keeps in flight on *executor* (``IN_FLIGHT_PER_SLOT`` × its slots)."""
    slots = getattr(executor, "slots", None)
    n = slots() if slots is not None else 1
    return max(IN_FLIGHT_MIN, IN_FLIGHT_PER_SLOT * int(n))


def pack_groups(groups: list[list[Any]], size: int) -> list[list[Any]]:
    """Consecutive *groups* (bogies, in fleet order) joined into tasks of at most *size*
    wheels (a group larger than *size* stays whole); each wheel's forecast is computed alone,
    so a task's wheels give the same documents whatever they are grouped with."""
    out: list[list[Any]] = []
    for g in groups:
        if out and len(out[-1]) + len(g) <= size:
            out[-1].extend(g)
        else:
            out.append(list(g))
    return out


@dataclass(frozen=True)
class WheelRef:
    """What a job keeps of a wheel between reading its inputs for the own fit and reading
    them again for its task (the columns ``load_inputs_bulk`` and ``group_wheels`` read)."""

    id: int
    key: str
    trainset: str
    car: int
    axle: int
    side: str
    nominal_radius_m: float | None

    @classmethod
    def of(cls, w) -> WheelRef:
        return cls(w.id, w.key, w.trainset, w.car, w.axle, w.side, w.nominal_radius_m)


class _Reloader:
    """A screening job's inputs read again as its tasks are submitted: the wheels of the
    groups still to submit, ``BULK_WHEELS`` at a time in submission order, each dropped once
    its task has it (so the coordinator holds one chunk, not the fleet)."""

    def __init__(self, factory, settings, lease=None):
        self.factory, self.settings, self.ready = factory, settings, {}
        self.lease = lease or contextlib.nullcontext  # the job's lease kept while it reads

    def take(self, group: list[WheelRef], later) -> list:
        """The inputs of *group*'s wheels (*later*: the groups after it, in order)."""
        if any(r.id not in self.ready for r in group):
            chunk = list(group)
            for g in later:
                if len(chunk) + len(g) > fsvc.BULK_WHEELS:
                    break
                chunk += g
            chunk = [r for r in chunk if r.id not in self.ready]
            with self.lease(), self.factory() as rs:
                self.ready |= fsvc.load_inputs_bulk(rs, chunk, self.settings)
        return [self.ready.pop(r.id) for r in group]


def forecast_group(
    items: list[tuple],
    limits,
    options: dict[str, Any],
    pool=None,
    candidates=None,
    prior=None,
    profile: dict[str, Any] | None = None,
    notes: dict[int, str | None] | None = None,
) -> list[tuple]:
    """Forecast the wheels of one group (pure; runs on a worker).

    *items*: ``(inputs, growth, calibration[, own records, fleet records])`` per wheel
    (:class:`~wheelpoly_core.prognosis.model_choice.SkillRecords`: with them the forecast
    weighs the growth shapes and takes the conformal band, as the upload refresh does; the
    fleet records may be given as the ``(start, stop)`` of the wheel's own rows in *pool*,
    the job's pooled records, :func:`app.services.forecasts.fleet_pool`; own records None:
    computed here with the job's fleet prior *prior*, :func:`records_group`'s function, for a
    wheel outside the job's :func:`~app.services.forecasts.fleet_sample`);
    *candidates*: the shapes the forecasts may weigh (``shape_choice.candidate_shapes``);
    returns ``(wheel_id, doc, error)`` per wheel — one wheel's failure does not fail its
    group — and ``(wheel_id, doc, error, own records)`` for a wheel whose own records were
    computed here (the coordinator stores them with its own fit). With the job's operating
    *profile* (and *notes*: wheel id → its growth source's note) each document is finished
    here (:func:`finish_doc`) and returned encoded (``fsvc.encode_forecast``: the JSON text
    the coordinator writes, with the few row columns it writes beside it), so Dask sizes and
    moves a string per wheel instead of a nested ≈ 30 kB dict, and the coordinator neither
    walks nor encodes it; without, the document itself, as the coordinator finished it
    before.
    """
    out = []
    for inputs, growth, cal, *records in items:
        computed = None
        if inputs.start is None and inputs.start_ref is None:  # (withdrawn meanwhile)
            out.append((inputs.wheel_id, None, inputs.error or "no profile to start from"))
            continue
        try:
            inputs = fsvc.resolve_start(inputs)  # bulk loads: the latest profile analysed here
            shapes = None
            if records:  # (own, fleet) held-out records: the growth shapes and conformal band
                own, fleet = records
                if own is None:  # not in the job's fleet sample: its records computed here
                    own = computed = fsvc.records_of(inputs.mileage_km, inputs.band_amplitude_um,
                                                     growth, limits.band, prior)  # fmt: skip
                if isinstance(fleet, tuple):  # the wheel's span in the job's pool
                    fleet = fsvc.records_without(pool, fleet)
                shapes = fsvc.shape_plan_for(inputs, growth, limits.band, cal, (),
                                             own=own, fleet=fleet,
                                             candidates=candidates)  # fmt: skip
            doc = fsvc.compute(inputs, growth, cal, limits, shapes=shapes, **options)
            if profile is not None:
                note = None if notes is None else notes.get(inputs.wheel_id)
                doc = fsvc.encode_forecast(finish_doc(doc, note, profile))
            row = (inputs.wheel_id, doc, None)
        except Exception as exc:  # recorded per wheel
            row = (inputs.wheel_id, None, f"{type(exc).__name__}: {exc}"[:1000])
        out.append(row if computed is None else (*row, computed))
    return out


def finish_doc(doc: dict[str, Any], note: str | None, profile: dict[str, Any]) -> dict:
    """A job's forecast document as it is stored: the growth source's *note* appended to its
    ``notes``, the job's operating *profile* (``operating_profile``) set; in place."""
    if note:
        doc["notes"] = [*(doc.get("notes") or []), note]
    doc["operating_profile"] = profile
    return doc


def records_group(items: list[tuple], band: tuple[int, int], prior) -> list[tuple]:
    """The held-out records of a chunk of wheels (pure; runs on a worker): *items*
    ``(wheel_id, mileage_km, band amplitudes, growth)``, *prior* the job's fleet prior of the
    multiplier; returns ``(wheel_id, SkillRecords)`` per wheel
    (:func:`app.services.forecasts.records_of`, as the coordinator computed them)."""
    return [(wid, fsvc.records_of(d, a, g, band, prior)) for wid, d, a, g in items]


def full_car_group(
    group: list, limits, options: dict[str, Any], loop: dict[str, Any], progress=None
) -> list[tuple]:
    """``full`` mode for the wheels of one car (pure; runs on a worker): one run of the
    time-domain wear loop (:func:`wheelpoly_core.wear.iteration.wear_iterate`) from the
    wheels' latest measured profiles (wheels of the car without one stay round), each wheel's
    per-order rates from the run (``growth_from_wear_loop``), calibrated on the wheel's own
    history against those rates (no fleet prior: the loop's rates differ per car), then the
    forecast. A failed loop fails the car's wheels with its reason."""
    import dataclasses

    from wheelpoly_core.prognosis.growth import growth_from_wear_loop
    from wheelpoly_core.sim.roughness import from_profile
    from wheelpoly_core.sim.scenario import Scenario
    from wheelpoly_core.wear import iteration as it
    from wheelpoly_core.wear.initial import initial_profiles, parse_wheel

    try:
        labels = {inp.wheel_id: parse_wheel(f"{inp.axle}{inp.side}") for inp in group}
        per_wheel = {labels[inp.wheel_id]: from_profile(inp.analysis) for inp in group}
        radius = float(np.mean([inp.radius_m for inp in group]))
        cfg = dataclasses.replace(it.WearLoopConfig(), **loop)
        sc = Scenario().with_overrides({"wheelset.wheel_radius": radius})
        state = it.wear_iterate(
            initial_profiles(per_wheel), scenario=sc, config=cfg, progress=progress
        )
    except Exception as exc:
        reason = f"wear loop failed: {type(exc).__name__}: {exc}"[:1000]
        return [(inp.wheel_id, None, reason) for inp in group]
    note = (
        f"full: wear loop of car {group[0].car}, {state.iteration} iterations, "
        f"{state.cumulative_distance_m / 1e3:.0f} km simulated at {cfg.speed_kmh:g} km/h"
    )
    out = []
    for inp in group:
        try:
            rates = np.zeros(fsvc.N_ORDERS)
            r = growth_from_wear_loop(state, labels[inp.wheel_id])
            rates[: min(len(r), fsvc.N_ORDERS)] = r[: fsvc.N_ORDERS]
            fit = fsvc.own_fit(inp, rates, limits.band)
            cal = fsvc.calibration_for(fit, None)
            doc = fsvc.compute(inp, rates, cal, limits, notes=(note,), **options)
            out.append((inp.wheel_id, doc, None))
        except Exception as exc:
            out.append((inp.wheel_id, None, f"{type(exc).__name__}: {exc}"[:1000]))
    return out


def claim(factory: sessionmaker, job_id: int, owner: str = OWNER) -> bool:
    """Take a queued job (compare-and-set); True when this caller got it."""
    with factory() as s, writing(s):
        got = repo.claim_job(s, job_id, owner, utcnow())
        s.commit()
        return got


def recover_stale(factory: sessionmaker, lease_s: float, owner: str = OWNER) -> list[int]:
    """Re-queue (or, after ``MAX_ATTEMPTS``, fail) running jobs whose heartbeat is older
    than *lease_s*; returns the ids this caller re-queued (to submit). Exactly once: each
    take-over is a compare-and-set on (status, lease_owner, attempts)."""
    cutoff = utcnow() - timedelta(seconds=lease_s)
    requeued = []
    with factory() as s:
        stale = repo.stale_jobs(s, cutoff)
        s.rollback()
        for jid, old_owner, attempts in stale:
            again = attempts < MAX_ATTEMPTS
            values: dict[str, Any] = (
                {"status": "queued", "lease_owner": None,
                 "error": f"re-queued by {owner}: the process running it ({old_owner}) stopped"}
                if again
                else {"status": "failed", "finished_at": utcnow(), "lease_owner": None,
                      "error": f"interrupted {attempts} times (last runner {old_owner}): failed"}
            )  # fmt: skip
            with writing(s):
                taken = repo.take_over(s, jid, old_owner, attempts, values)
                s.commit()
            if taken:
                log.warning("job %s %s", jid, "re-queued" if again else "failed (interrupted)")
                if again:
                    requeued.append(jid)
    return requeued


def _beat(s, job_id: int, owner: str, **values) -> None:
    if not repo.beat(s, job_id, owner, **values):
        s.rollback()
        raise Cancelled(job_id)


def _resolve(s, request: dict[str, Any]) -> list[Wheel]:
    if request.get("wheels"):
        keys = list(dict.fromkeys(request["wheels"]))  # each wheel once (POST refuses repeats)
        found = repo.wheels_by_keys(s, keys)
        missing = [k for k in keys if k not in found]
        if missing:
            raise ValueError(f"wheels: unknown {missing[:5]}")
        return [found[k] for k in keys]
    if request.get("trainset"):
        return repo.wheels_of_trainset(s, request["trainset"])
    if request.get("fleet"):
        return repo.all_wheels(s)
    raise ValueError("request: give wheels, trainset or fleet")


def _config(request: dict[str, Any]) -> fsvc.GrowthConfig:
    dist = request.get("speed_distribution")
    if dist:
        return fsvc.GrowthConfig(
            speed_distribution=tuple((float(b["speed_kmh"]), float(b["share"])) for b in dist)
        )
    return fsvc.GrowthConfig(speed_kmh=float(request["speed_kmh"]))


def run_forecast_job(
    job_id: int,
    factory: sessionmaker,
    settings: Settings,
    executor,
    *,
    owner: str = OWNER,
    claimed: bool = False,
) -> str | None:
    """Run job *job_id* to its end (module docstring); returns its final status (None when
    another process has it). Tasks go to *executor*; each result is written as it arrives."""
    if not claimed and not claim(factory, job_id, owner):
        return None
    t0 = time.monotonic()
    limits = fsvc.limits_of(settings)
    with factory() as s:
        job = s.get(ForecastJob, job_id)
        request = dict(job.request or {})
        try:
            wheels = _resolve(s, request)
            wheel_ids = [w.id for w in wheels]  # plain data: the ORM rows expire below
            config = _config(request)
            mode = request.get("mode", "screening")
            adopt = bool(request.get("adopt", False))  # the what-if/adopt rule (ForecastIn)
            if mode not in ("screening", "full"):
                raise ValueError(f"mode: unknown {mode!r}")
        except (ValueError, KeyError, TypeError) as exc:
            s.rollback()
            with writing(s):
                _finish(s, job_id, owner, "failed", f"{exc}")
            return "failed"
        # the lease is renewed from a thread of its own while this reads and fits (at
        # 64 000 wheels minutes: another process's sweep would take the job over)
        with _lease_kept(factory, job_id, owner, settings.forecast_lease_s, len(wheels)):
            done = repo.done_wheel_ids(s, job_id)
            inputs, items, errors = {}, {}, {}
            fits = {}
            full = mode == "full"
            # screening: every wheel's inputs in a few bulk queries, the latest profiles analysed
            # on the workers; full: per wheel, analysed here (the car's wear loop starts from it)
            # screening: BULK_WHEELS wheels' inputs at a time for the own fits, kept only as
            # far as the fits need them (read again when their tasks are submitted: a
            # national fleet's inputs are ≈ 6 kB per wheel); full: per wheel, analysed here
            # (the car's wear loop starts from it)
            refs = {w.id: WheelRef.of(w) for w in wheels}
            latest: dict[int, int | None] = {}
            step = len(wheels) if full else fsvc.BULK_WHEELS
            for i in range(0, len(wheels), max(1, step)):
                chunk = wheels[i : i + step]
                bulk = None if full else fsvc.load_inputs_bulk(s, chunk, settings)
                for w in chunk:
                    inp = (fsvc.load_inputs(s, w, settings, keep_analysis=True) if full
                           else bulk[w.id])  # fmt: skip
                    if inp.start is None and inp.start_ref is None:
                        errors[w.id] = inp.error
                        continue
                    if full:  # the rates (and the fit on them) come from the car's wear loop
                        inputs[w.id] = inp
                        fits[w.id], items[w.id] = None, (inp, None, None)
                        continue
                    g, note = fsvc.growth_rates(config, inp.radius_m)
                    fits[w.id] = fsvc.own_fit(inp, g, limits.band)
                    items[w.id] = (None, g, note)
                    latest[w.id] = inp.profile_id
                del bulk
            # the trainsets' stored own fits (the prior's and the pool's), parsed only for
            # wheels whose fit this job does not compute
            trainsets = {w.trainset for w in wheels}
            rows = [] if full else repo.stored_own_fits_except(s, trainsets, items)
            candidates = candidate_shapes(s, settings)  # the setting, or the fleet's choice
            # the fleet prior needs every wheel's own fit: computed here (≈ 0.5 ms per wheel);
            # the held-out records, which need the prior, are computed on the workers (below)
            prior = None if full else fsvc.fleet_prior_for(s, None, fits, rows=rows)
        t_load = time.monotonic() - t0
        s.rollback()  # end the read transaction; writes below are one writer at a time
        with writing(s):
            _beat(
                s, job_id, owner, n_wheels=len(wheels), n_done=len(done),
                progress=len(done) / max(1, len(wheels)),
                step={"phase": "submitted", "wheel": None, "iteration": None,
                      "load_s": round(t_load, 3)},
            )  # fmt: skip
            for wid, err in errors.items():
                if wid not in done:
                    _write(s, job_id, wid, None, err, None, settings, mode, adopt)
                    done.add(wid)
            _beat(s, job_id, owner, n_done=len(done), progress=len(done) / max(1, len(wheels)))
            s.commit()
    del wheels  # (64 000 ORM rows at a national fleet; the job goes on with *wheel_ids*)

    options = dict(
        mode=mode, speed_kmh=config.max_speed_kmh,
        km_per_day=float(request.get("km_per_day") or settings.forecast_km_per_day),
        horizon_km=float(request.get("horizon_km") or settings.forecast_horizon_km),
        n_points=fsvc.TRAJECTORY_POINTS, risk=settings.forecast_risk,
    )  # fmt: skip
    # full mode: the wheels' inputs; screening: the wheels, their inputs read when submitted
    todo = [
        (inputs if full else refs)[wid] for wid in wheel_ids if wid in items and wid not in done
    ]
    lease = functools.partial(_lease_kept, factory, job_id, owner, settings.forecast_lease_s,
                              len(wheel_ids), loading=False)  # fmt: skip
    reload = None if full else _Reloader(factory, settings, lease)
    futures: dict[Any, list[int]] = {}
    loop = {"speed_kmh": config.max_speed_kmh}
    if request.get("iterations"):
        loop["n_iterations"] = int(request["iterations"])
    if request.get("revolutions"):
        loop["revolutions"] = int(request["revolutions"])
    tracker = JobProgress(len(wheel_ids), done, started=t0) if mode == "full" else None
    own_recs: dict[int, Any] = {}
    notes = {wid: it[2] for wid, it in items.items()}
    n_total = len(wheel_ids)
    profile = config.to_dict() | {"km_per_day": options["km_per_day"]}

    pending: list[tuple] = []
    last_flush = [time.monotonic()]

    def record(s, rows, last_wheel, *, final=False):
        """Buffer one task's rows; write the buffer and the progress in one write transaction
        once it holds ``WRITE_BATCH`` wheels, ``WRITE_EVERY_S`` after the previous write, or
        at the end."""
        for row in rows:  # (wheel, doc, error[, own records computed by the task])
            if len(row) > 3:
                own_recs[row[0]] = row[3]
            pending.append(row[:3])
        due = time.monotonic() - last_flush[0] >= WRITE_EVERY_S
        if not pending or not (final or due or len(pending) >= WRITE_BATCH):
            return
        rows = list(pending)
        pending.clear()
        last_flush[0] = time.monotonic()
        s.rollback()
        with writing(s):
            for wid, doc, _err in rows:
                if type(doc) is dict:  # full mode (the screening tasks finish theirs)
                    finish_doc(doc, notes.get(wid), profile)
            _write_batch(s, job_id, rows, fits, settings, mode, adopt, skills=own_recs)
            for wid, _, _ in rows:  # written: a large job's coordinator does not keep them
                fits.pop(wid, None)
                own_recs.pop(wid, None)
            done.update(wid for wid, _, _ in rows)
            fraction = len(done) / max(1, n_total) if tracker is None else tracker.fraction()
            _beat(
                s, job_id, owner, n_done=len(done), progress=fraction,
                step={"phase": "forecasting", "wheel": last_wheel, "iteration": None,
                      "load_s": round(t_load, 3)},
            )  # fmt: skip
            s.commit()

    timeout_s = settings.forecast_task_timeout_s
    # the coordinator waits in slices of a third of the lease (at most the task timeout):
    # after each slice it renews the lease even when no task has finished (a full-mode car
    # longer than the lease was taken over by this very process's sweep), writes what has
    # finished, notices a cancellation, and fails the tasks running longer than the timeout
    slice_s = max(0.05, min(settings.forecast_lease_s / 3, timeout_s))
    running_since: dict[Any, float] = {}
    try:
        if not full and items:
            # every wheel's held-out records (its shapes' skill) on the workers, then pooled
            # here for the others with the stored records of the trainsets' wheels outside
            # the job (model_choice): each wheel's forecast needs every other wheel's
            # of a job of more wheels than FLEET_SAMPLE_WHEELS only those of its fleet
            # sample (the wheels pooled), the others' in their forecast tasks
            sample = fsvc.fleet_sample(items, rows)
            with lease(), factory() as rs:  # the sampled wheels' inputs, read again
                again = fsvc.load_inputs_bulk(
                    rs, [refs[wid] for wid in items if wid in sample], settings
                )
            got = _held_out_records(
                executor,
                {wid: (again[wid], *items[wid][1:]) for wid in items
                 if wid in sample and again[wid].start_ref is not None},
                limits.band, prior, factory, job_id, owner, settings, futures,
            )  # fmt: skip
            del again
            own_recs.update(got)
            pool, spans = fsvc.fleet_pool(
                own_recs, [r for r in rows if r[0] in sample and r[0] not in items]
            )
            rows = []  # (pooled)
            share = getattr(executor, "share", None)  # Dask: sent to each worker once
            pool_arg = share(pool) if share is not None else pool
        groups = group_wheels(todo, mode)
        if not full:  # several bogies per task in a large job (``task_size``)
            groups = pack_groups(groups, task_size(len(todo), 4))

        def submit(group):
            if mode == "full":
                # an in-process executor reports each loop iteration (a Dask worker cannot)
                cb = (_iteration_beat(factory, job_id, owner, group, tracker)
                      if executor.local else None)  # fmt: skip
                f = executor.submit(full_car_group, group, limits, options, loop, cb)
            else:
                payload = []
                for inp in reload.take(group, later):
                    wid = inp.wheel_id
                    g = items[wid][1]
                    if inp.start_ref is not None and inp.profile_id != latest[wid]:
                        fits[wid] = fsvc.own_fit(inp, g, limits.band)  # measured meanwhile
                    payload.append((inp, g, fsvc.calibration_for(fits[wid], prior),
                                    own_recs.get(wid), spans.get(wid, (0, 0))))  # fmt: skip
                f = executor.submit(forecast_group, payload, limits, options, pool_arg,
                                    candidates, prior, profile,
                                    {w.id: notes[w.id] for w in group if notes[w.id]})  # fmt: skip
            futures[f] = [w.wheel_id if full else w.id for w in group]
            for w in group:  # submitted: only its key is read again (the progress step)
                wid = w.wheel_id if full else w.id
                keys[wid] = w.key
                inputs.pop(wid, None)
                items.pop(wid, None)
            return f

        # submitted as results come back (``in_flight``); a submitted group's inputs are
        # dropped here (the deque and the dicts held the only references)
        later, keys, window = deque(groups), {}, in_flight(executor)
        del groups, todo
        waiting: set = set()

        def top_up() -> None:
            while later and len(waiting) < window:
                waiting.add(submit(later.popleft()))

        top_up()
        with factory() as s:
            while waiting:
                try:
                    for f in executor.as_completed(list(waiting), slice_s):
                        waiting.discard(f)
                        top_up()
                        try:
                            rows = f.result()
                        except Exception as exc:  # the task failed (e.g. its worker died)
                            lost = getattr(executor, "lost", None)
                            if lost is not None and lost(exc):  # the scheduler went, not the task
                                from app.jobs.runner import ExecutorUnavailable

                                record(s, [], None, final=True)  # what is finished stays
                                raise ExecutorUnavailable(
                                    f"Dask scheduler {getattr(executor, 'address', '')} lost "
                                    f"while the job ran ({type(exc).__name__}); finished wheels "
                                    "are kept"
                                ) from exc
                            reason = f"task failed: {type(exc).__name__}: {exc}"[:1000]
                            rows = [(wid, None, reason) for wid in futures[f]]
                        record(s, rows, keys.get(rows[-1][0]) if rows else None)
                        _forget(executor, futures, f)
                except TimeoutError:
                    pass
                if not waiting:
                    break
                late = _late_tasks(executor, waiting, running_since, timeout_s)
                rows = []
                for f in late:  # per task: the time it has been running, not the job's
                    waiting.discard(f)
                    f.cancel()
                    msg = f"task timed out: running for more than {timeout_s:g} s"
                    rows += [(wid, None, msg) for wid in futures[f]]
                    _forget(executor, futures, f)
                record(s, rows, None)  # written when due (WRITE_EVERY_S) or at the end
                _keep_lease(s, job_id, owner)
                top_up()  # (the late tasks' places)
            record(s, [], None, final=True)
            n_ok, n_failed = repo.count_results(s, job_id)
            status, err = job_outcome(n_ok, n_failed)
            s.rollback()
            with writing(s):
                _finish(s, job_id, owner, status, err, time.monotonic() - t0)
            return status
    except Cancelled:
        return "cancelled"
    finally:  # a failed, cancelled or taken-over job leaves no task running for it
        for f in list(futures):
            try:
                if not f.done():
                    f.cancel()
            except Exception:  # a lost scheduler cannot cancel: its tasks are gone anyway
                log.debug("cancel of a task of job %s failed", job_id, exc_info=True)
            _forget(executor, futures, f)


def _forget(executor, futures: dict, f) -> None:
    """Drop *f* (its result taken, or its task given up) from the job's *futures* and from
    the executor (``forget``: Dask then frees the task's result on its worker)."""
    futures.pop(f, None)
    forget = getattr(executor, "forget", None)
    if forget is not None:
        forget(f)


def _late_tasks(executor, waiting: set, running_since: dict, timeout_s: float) -> list:
    """The futures of *waiting* that have been running on a worker for more than
    *timeout_s* [s] (the task timeout counts from the task's start, not the job's);
    *running_since* keeps when each was first seen running."""
    now = time.monotonic()
    for f in [f for f in running_since if f not in waiting]:  # collected: forgotten here too
        del running_since[f]  # (an in-process future holds its result: a large job's results)
    for f in executor.running(list(waiting)):
        running_since.setdefault(f, now)
    return [f for f in waiting if now - running_since.get(f, now) > timeout_s]


#: Wheels per task of the held-out records (the round before the forecasts) in a job of up
#: to ``TASK_SPLIT`` × as many wheels (``task_size``: more per task in a larger job)
RECORDS_CHUNK = 16


class _Records(list):
    """The wheel ids of a held-out-records task (told apart from a forecast task's)."""


def _held_out_records(
    executor, items, band, prior, factory, job_id, owner, settings, futures
) -> dict[int, Any]:
    """Wheel id → held-out records of every wheel of *items* (in its order), computed on
    the executor in chunks of ``task_size(len(items), RECORDS_CHUNK)`` wheels
    (:func:`records_group`). The
    coordinator waits as for the forecasts: the lease renewed every slice, a cancellation
    noticed, a lost scheduler an :class:`~app.jobs.runner.ExecutorUnavailable`; a chunk whose
    task failed or ran past the task timeout is computed here (the same pure function: the
    same records). The tasks' futures are added to *futures* (cancelled with the job's)."""
    plain = [(wid, it[0].mileage_km, it[0].band_amplitude_um, it[1]) for wid, it in items.items()]
    size = task_size(len(plain), RECORDS_CHUNK)
    chunks = [plain[i : i + size] for i in range(0, len(plain), size)]
    mine: dict[Any, list] = {}
    for chunk in chunks:
        f = executor.submit(records_group, chunk, band, prior)
        futures[f] = _Records(wid for wid, *_ in chunk)
        mine[f] = chunk
    got: dict[int, Any] = {}
    timeout_s = settings.forecast_task_timeout_s
    slice_s = max(0.05, min(settings.forecast_lease_s / 3, timeout_s))
    running_since: dict[Any, float] = {}
    waiting = set(mine)
    with factory() as s:
        while waiting:
            try:
                for f in executor.as_completed(list(waiting), slice_s):
                    waiting.discard(f)
                    try:
                        got.update(f.result())
                    except Exception as exc:
                        lost = getattr(executor, "lost", None)
                        if lost is not None and lost(exc):  # the scheduler went, not the task
                            from app.jobs.runner import ExecutorUnavailable

                            raise ExecutorUnavailable(
                                f"Dask scheduler {getattr(executor, 'address', '')} lost "
                                f"while the job ran ({type(exc).__name__})"
                            ) from exc
                        log.warning("job %s: a records task failed (%s: %s); computed here",
                                    job_id, type(exc).__name__, exc)  # fmt: skip
                        got.update(records_group(mine[f], band, prior))
                    _forget(executor, futures, f)
            except TimeoutError:
                pass
            if not waiting:
                break
            for f in _late_tasks(executor, waiting, running_since, timeout_s):
                waiting.discard(f)
                f.cancel()
                log.warning("job %s: a records task timed out; computed here", job_id)
                got.update(records_group(mine[f], band, prior))
                _forget(executor, futures, f)
            _keep_lease(s, job_id, owner)
    return {wid: got[wid] for wid in items}


def job_outcome(n_ok: int, n_failed: int) -> tuple[str, str | None]:
    """(status, error) of a job whose wheels ended *n_ok* succeeded and *n_failed* failed:
    ``succeeded`` (none failed), ``failed`` (none succeeded), else ``partial``."""
    if n_failed == 0:
        return "succeeded", None
    if n_ok == 0:
        return "failed", f"every wheel failed ({n_failed}; see errors)"
    return "partial", f"{n_failed} of {n_ok + n_failed} wheels failed (see errors)"


@contextlib.contextmanager
def _lease_kept(
    factory, job_id: int, owner: str, lease_s: float, n_wheels: int, *, loading: bool = True
):
    """Renew the job's lease every third of *lease_s* from a thread of its own, with the step
    ``{"phase": "loading"}``, while the block runs: the coordinator's read of the inputs, the
    own fits and the fleet prior take minutes at 64 000 wheels (≈ 2.3 min of inputs alone),
    and a heartbeat older than the lease lets any process's sweep (:func:`recover_stale`)
    re-queue the job under its running coordinator — which then lost the lease, and so did
    the next one. Best effort: a failed beat is logged; a job cancelled or taken meanwhile
    is noticed by the coordinator's next own beat. (*loading* False: the step is left as it
    is — the reads of the inputs again while the tasks run.)"""
    stop = threading.Event()
    step = {"phase": "loading", "wheel": None, "iteration": None, "n_wheels": n_wheels}
    values = {"step": step} if loading else {}

    def run() -> None:
        while not stop.wait(max(0.05, lease_s / 3.0)):
            try:
                with factory() as s, writing(s):
                    held = repo.beat(s, job_id, owner, **values)
                    s.commit()
                if not held:
                    return
            except Exception:  # the coordinator's own beats decide; this only keeps time
                log.exception("lease renewal of job %s failed", job_id)

    t = threading.Thread(target=run, name=f"wheelpoly-lease-{job_id}", daemon=True)
    t.start()
    try:
        yield
    finally:
        stop.set()
        t.join(lease_s + 5.0)


def _keep_lease(s, job_id: int, owner: str) -> None:
    """Renew the job's lease (heartbeat) while its tasks run; ``Cancelled`` when the job was
    cancelled or another process holds it."""
    s.rollback()
    with writing(s):
        _beat(s, job_id, owner)
        s.commit()


def _iteration_beat(factory, job_id: int, owner: str, group: list, tracker=None):
    """A wear-loop progress callback that writes the job's step (car, iteration, ETA) and,
    with a :class:`~app.jobs.progress.JobProgress`, the job's progress counting the car's
    iterations (issue 16, item 25: 0 % for minutes while a car was at iteration 34 of 50)."""
    car = f"{group[0].trainset}/{group[0].car}"
    wheel_ids = [inp.wheel_id for inp in group]

    def beat(p) -> None:
        try:
            n_it = max(1, int(p.n_iterations))
            step = {
                "phase": "full", "car": car, "wheel": group[0].key,
                "iteration": int(p.iteration), "n_iterations": int(p.n_iterations),
                "distance_km": round(float(p.distance_km), 1),
            }  # fmt: skip
            values = {}
            with factory() as s, writing(s):
                if tracker is not None:
                    tracker.report(car, int(p.iteration) / n_it, wheel_ids)
                    values["progress"] = tracker.fraction()
                    eta = tracker.eta_s()
                    step["eta_s"] = None if eta is None else round(eta, 1)
                _beat(s, job_id, owner, step=step, **values)
                s.commit()
        except Cancelled:
            raise
        except Exception:  # progress is best effort
            log.exception("progress write of job %s failed", job_id)

    return beat


def _write(s, job_id, wheel_id, doc, err, fit, settings, mode, adopt=False, skill=None) -> None:
    """The (job, wheel) result, once: a second write of the same pair is ignored; a success
    of an adopted job (``adopt: true``) also becomes the wheel's latest forecast and
    refreshes its health (a what-if job's results stay its own), its own fit stored with its
    held-out records *skill*, as the upload refresh stores them."""
    store = doc is not None and adopt
    # the wheel's row lock first, as every writer of a wheel takes it (uploads, the drainer)
    wheel = repo.wheel_for_write(s, wheel_id) if store else None
    if repo.add_result(s, job_id, wheel_id, doc, err) and store:
        _store(s, job_id, wheel, doc, fit, settings, mode, skill=skill)


def _store(s, job_id, wheel, doc, fit, settings, mode, skill=None) -> bool:
    """The wheel's latest forecast from *doc* and its health; True when the forecast was
    stored."""
    own = fsvc.own_fit_doc(fit, skill)  # the fit and the wheel's held-out records
    stored = fsvc.store_latest(s, wheel.id, wheel.trainset, doc, mode=mode, own=own, job_id=job_id)
    if stored:
        refresh_health(s, wheel, settings)
    return stored is not None


def _write_batch(s, job_id, rows, fits, settings, mode, adopt=False, skills=None) -> set[int]:
    """:func:`_write` for a batch of ``(wheel_id, doc, error)``: each document encoded once
    (``json_codec.encode``: the result row and the wheel's forecast row write the same text;
    a screening task's documents arrive encoded, with their row columns: written as they are),
    the results in one insert; for an adopted job the wheels read in one query, their
    forecast rows upserted in bulk (:func:`app.services.forecasts.store_latest_many`), their
    health refreshed in bulk; the wheel ids written. *skills*: wheel id → held-out records,
    stored with the own fit."""
    encoded = {
        wid: doc if isinstance(doc, json_codec.Encoded) else json_codec.encode(doc)
        for wid, doc, _ in rows
        if doc is not None
    }  # (a screening task's documents come encoded)
    repo.fast_compression(s)  # PostgreSQL: the documents compressed by lz4, not pglz
    if adopt:  # the wheels' row locks first, in id order, before the results' inserts (their
        # foreign keys share-lock the wheel rows): as every writer of a wheel takes them
        wheels = repo.wheels_by_ids(s, [wid for wid, doc, _ in rows if doc is not None],
                                    for_write=True)  # fmt: skip
    written = repo.add_results(s, job_id, rows, encoded)
    if not adopt:
        return written
    skills = skills or {}
    ok = [(wid, doc) for wid, doc, _ in rows if doc is not None and wid in written]
    if ok:
        # the own fits encoded by orjson as the documents are (the same values read back;
        # ``json.dumps`` through the engine was ≈ 13 % of a 64 000-wheel job's coordinator)
        owns = {wid: fsvc.own_fit_doc(fits.get(wid), skills.get(wid)) for wid, _ in ok}
        entries = [
            (wid, wheels[wid].trainset, doc, encoded[wid],
             None if owns[wid] is None else json_codec.encode(owns[wid]))
            for wid, doc in ok
        ]  # fmt: skip
        stored = fsvc.store_latest_many(s, entries, mode=mode, job_id=job_id)
        refresh_health_many(s, [wheels[wid] for wid, _ in ok if wid in stored], settings)
    return written


def _finish(s, job_id, owner, status, error=None, elapsed_s=None) -> None:
    step = repo.job_step(s, job_id) or {}
    step = dict(step) | {"phase": "finished"}
    if elapsed_s is not None:
        step["elapsed_s"] = round(elapsed_s, 3)
    values = dict(status=status, error=error, finished_at=utcnow(), step=step)
    if status == "succeeded":
        values["progress"] = 1.0
    _beat(s, job_id, owner, **values)
    s.commit()


def run_fleet_forecast_now(factory, settings, trainset: str, *, workers: int = 2) -> dict:
    """Create a screening job for *trainset* at the service's forecast speed and run it here,
    to its end (``serve --demo`` and the benchmark: every wheel's forecast pooled over the
    fleet in one pass, instead of one forecast per upload). Returns the job's JSON."""
    from app.jobs.runner import ThreadExecutor
    from app.schemas.forecasts import ForecastIn
    from app.services.forecast_jobs import create_job, get_job, job_out

    body = ForecastIn(trainset=trainset, speed_kmh=settings.forecast_speed_kmh, adopt=True)
    executor = ThreadExecutor(workers)
    try:
        with factory() as s:
            job, _ = create_job(s, body, None, None, settings)
            jid = job.id
        if claim(factory, jid):
            run_forecast_job(jid, factory, settings, executor, claimed=True)
        else:  # a runner's sweep took it first: wait for that run
            deadline = time.monotonic() + settings.forecast_task_timeout_s
            while time.monotonic() < deadline:
                with factory() as s:
                    if get_job(s, jid).status in ("succeeded", "failed", "cancelled"):
                        break
                time.sleep(0.1)
    finally:
        executor.shutdown()
    with factory() as s:
        return job_out(s, get_job(s, jid), results=False)
