"""The fleet-wide screening job (issue 17, item 4): every wheel's inputs read in bulk equal the
per-wheel inputs (the reference: ``load_inputs``, one wheel at a time, re-analysing in the
service), the latest profiles analysed where the forecast runs, results written in batches;
the request's ``fleet: true``."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np
import pytest
from sqlalchemy import func, select

from app.db import repositories as repo
from app.db.models import ForecastJob, ForecastResult, Reprofiling, Wheel
from app.db.sample_files import store_for
from app.jobs import tasks
from app.jobs.runner import ThreadExecutor
from app.services import forecasts as fsvc
from tests.app.fleet_helpers import TRAINSET, load_fleet

BODY = {"fleet": True, "speed_kmh": 300, "km_per_day": 1500, "horizon_km": 200_000, "adopt": True}


@pytest.fixture
def fleet(app, client, settings):
    app.state.runner.stop_sweeping()  # these tests run their jobs by hand
    keys = load_fleet(app.state.sessionmaker, settings)
    with app.state.sessionmaker() as s:
        w0 = repo.get_wheel_by_key(s, keys[0])
        # a re-profiled wheel (only its last profile counts), a wheel without profiles,
        # and a wheel whose latest profile keeps its samples in the row (written before
        # sample files)
        s.add(Reprofiling(wheel_id=w0.id, mileage_km=100_000.0 + 15_000.0,
                          done_at=datetime(2026, 11, 2, 12, tzinfo=UTC)))  # fmt: skip
        s.add(Wheel(key="CR400-0102/1/1/L", trainset="CR400-0102", car=1, axle=1, side="L"))
        w1 = repo.get_wheel_by_key(s, keys[1])
        last = repo.latest_profile(s, w1.id)
        assert last.samples_uri is not None
        last.samples = store_for(settings).get(last.samples_uri)
        last.samples_uri = None
        s.commit()
    return keys


def _same_start(a, b) -> None:
    assert np.array_equal(a.order, b.order)
    assert a.amplitude_um.tobytes() == b.amplitude_um.tobytes()
    assert a.level_db.tobytes() == b.level_db.tobytes()
    assert a.track_spectra.tobytes() == b.track_spectra.tobytes()
    assert (a.n_angles, a.radius_m) == (b.n_angles, b.radius_m)


@pytest.mark.parametrize("chunks", [None, (7, 3)])
def test_bulk_inputs_equal_the_per_wheel_inputs(app, settings, fleet, chunks, monkeypatch):
    """... also read a few wheels and analyses at a time (*chunks*: wheels, analyses; the
    bound that keeps a 64 000-wheel job's coordinator from holding every profile at once)."""
    if chunks is not None:
        fsvc._BAND_CACHE.clear()
        monkeypatch.setattr(fsvc, "BULK_WHEELS", chunks[0])
        monkeypatch.setattr(fsvc, "_ANALYSES_CHUNK", chunks[1])
    with app.state.sessionmaker() as s:
        wheels = repo.all_wheels(s)
        assert len(wheels) == 65
        bulk = fsvc.load_inputs_bulk(s, wheels, settings)
        ref = {w.id: fsvc.load_inputs(s, w, settings) for w in wheels}
    assert set(bulk) == set(ref)
    kinds = {"re-profiled": 0, "no profile": 0, "in-row": 0}
    for wid, want in ref.items():
        got = bulk[wid]
        assert got.start is None  # nothing analysed by the coordinator
        got = fsvc.resolve_start(got)  # what the worker does
        assert got.start_ref is None
        for f in ("key", "trainset", "car", "axle", "side", "radius_m", "profile_id",
                  "mileage_km", "measured", "start_date", "error"):  # fmt: skip
            assert getattr(got, f) == getattr(want, f), (want.key, f)
        assert got.band_amplitude_um.tobytes() == want.band_amplitude_um.tobytes()
        if want.start is None:
            assert got.start is None
        else:
            _same_start(got.start, want.start)
        if want.key == fleet[0]:
            kinds["re-profiled"] += 1
            assert want.mileage_km == (5_000.0,)  # 120 000 - 115 000: one profile after it
        if want.key == "CR400-0102/1/1/L":
            kinds["no profile"] += 1
            assert want.error == "no profile since the latest re-profiling"
        if want.key == fleet[1]:
            kinds["in-row"] += 1
            assert bulk[wid].start_ref.blob is not None and want.start is not None
    assert kinds == {"re-profiled": 1, "no profile": 1, "in-row": 1}


def test_a_latest_profile_that_cannot_start_is_that_wheels_error():
    ref = fsvc.StartRef(profile_id=7, samples_uri=None, samples_url=None, blob=b"not a blob",
                        spacing_mm=1.0, radius_m=0.43)  # fmt: skip
    inp = fsvc.WheelInputs(
        wheel_id=1, key="T/1/1/L", trainset="T", car=1, axle=1, side="L", radius_m=0.43,
        profile_id=7, mileage_km=(0.0,), band_amplitude_um=np.zeros((1, 21)), measured=(),
        start_ref=ref,
    )  # fmt: skip
    out = fsvc.resolve_start(inp)
    assert out.start is None and out.start_ref is None
    assert out.error.startswith("the latest profile cannot start a forecast: ")


def _run(app, settings, body, ex=None) -> int:
    """Create a job of *body* and run it on *ex* (2 threads by default), shut down after."""
    from app.schemas.forecasts import ForecastIn
    from app.services.forecast_jobs import create_job

    with app.state.sessionmaker() as s:
        job, _ = create_job(s, ForecastIn(**body), None, None)
        jid = job.id
    ex = ex or ThreadExecutor(2)
    try:
        # partial: the wheel without a profile fails, the others succeed (issue 16, item 7)
        assert tasks.run_forecast_job(jid, app.state.sessionmaker, settings, ex) == "partial"
    finally:
        ex.shutdown()
    return jid


def _results(app, jid) -> dict[int, tuple]:
    with app.state.sessionmaker() as s:
        rows = s.scalars(select(ForecastResult).where(ForecastResult.job_id == jid))
        return {r.wheel_id: (r.result, r.error) for r in rows}


def test_fleet_job_forecasts_every_wheel_in_batches(app, client, auth, settings, fleet,
                                                    monkeypatch):  # fmt: skip
    """A fleet job writes one result per wheel of every trainset, in transactions of
    WRITE_BATCH wheels; its documents are those of a job over the same wheels listed one
    by one (same wheels, same fleet prior)."""
    monkeypatch.setattr(tasks, "WRITE_BATCH", 16)
    monkeypatch.setattr(tasks, "WRITE_EVERY_S", 1e9)  # batches by size only
    writes = []
    beat = tasks._beat

    def counting_beat(s, job_id, owner, **values):
        if values.get("step", {}).get("phase") == "forecasting":
            writes.append(values["n_done"])
        return beat(s, job_id, owner, **values)

    monkeypatch.setattr(tasks, "_beat", counting_beat)
    jid = _run(app, settings, BODY)
    got = _results(app, jid)
    with app.state.sessionmaker() as s:
        job = s.get(ForecastJob, jid)
        assert (job.n_wheels, job.n_done, job.status) == (65, 65, "partial")
        assert job.error == "1 of 65 wheels failed (see errors)"
        n_wheels = s.scalar(select(func.count()).select_from(Wheel))
    assert len(got) == n_wheels == 65
    errors = {wid: e for wid, (doc, e) in got.items() if e}
    assert list(errors.values()) == ["no profile since the latest re-profiling"]
    # the wheel without a profile is written before the tasks; 64 forecast wheels in tasks
    # of one bogie (4 wheels) and batches of 16 wheels: 4 writes
    assert writes == [17, 33, 49, 65]
    # the batch's health refresh (states and profiles read in bulk) equals the per-wheel one
    from app.db.models import WheelHealth
    from app.services.health import compute_health, plan_order

    with app.state.sessionmaker() as s:
        n_health = 0
        for w in repo.all_wheels(s):
            h = s.scalar(select(WheelHealth).where(WheelHealth.wheel_id == w.id))
            if repo.latest_profile(s, w.id) is None:
                continue  # never measured: its health was never written
            status, reasons = compute_health(s, w, settings)
            assert (h.status, h.reasons) == (status, reasons), w.key
            order = plan_order(repo.latest_state(s, w.id))
            assert {k: getattr(h, k) for k in order} == order, w.key
            n_health += 1
            assert any(r["code"].startswith("forecast") for r in h.reasons) or status == "unknown"
        assert n_health == 64
    listed = _run(app, settings, {k: v for k, v in BODY.items() if k != "fleet"}
                  | {"wheels": [*fleet, "CR400-0102/1/1/L"]})  # fmt: skip
    ref = _results(app, listed)
    assert set(ref) == set(got)
    for wid, (doc, err) in ref.items():
        assert got[wid][1] == err
        if err is None:
            # the same to rounding (the fleet prior sums the same fits in another order)
            want = doc["km_to_alarm"]
            assert got[wid][0]["km_to_alarm"] == (want and pytest.approx(want, rel=1e-9))
            a, b = got[wid][0]["trajectory"], doc["trajectory"]
            assert a.keys() == b.keys()
            for k in a:  # rounded to 4 decimals: one last-digit flip allowed
                x, y = np.asarray(a[k], dtype=float), np.asarray(b[k], dtype=float)
                assert np.allclose(x, y, rtol=1e-9, atol=1.5e-4, equal_nan=True), k
    # growing wheels (identical histories) reach the alarm, at one distance
    with app.state.sessionmaker() as s:
        keys = dict(s.execute(select(Wheel.id, Wheel.key)).all())
    odd = (fleet[0], "CR400-0102/1/1/L")
    grow = {got[w][0]["km_to_alarm"] for w in got if keys[w].endswith("/L") and keys[w] not in odd}
    assert len(grow) == 1 and next(iter(grow)) is not None
    # the API: latest forecast of a wheel is the fleet job's... then the listed job's
    one = client.get(f"/api/v1/wheels/{fleet[2].replace('/', '.')}/forecast",
                     headers=auth("reader"))  # fmt: skip
    assert one.status_code == 200 and one.json()["job_id"] == listed


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"mode": "full"}, "fleet"),
        ({"trainset": TRAINSET}, "wheels"),
        ({"fleet": False}, "fleet"),
    ],
)
def test_fleet_requests_refused_name_the_field(client, auth, fleet, patch, field):
    r = client.post("/api/v1/forecasts", json=BODY | patch, headers=auth("planner"))
    assert r.status_code == 422, r.text
    assert field in [e["field"] for e in r.json()["errors"]], r.json()


def test_a_batch_with_an_existing_result_writes_the_others_once(app, fleet):
    """A batch insert that meets a result already written (a process that took the job over)
    falls back to one insert per wheel: the existing result stays, the others are written."""
    with app.state.sessionmaker() as s:
        job = ForecastJob(request={"fleet": True, "speed_kmh": 300.0})
        s.add(job)
        s.commit()
        ids = [w.id for w in repo.all_wheels(s)][:3]
        assert repo.add_result(s, job.id, ids[0], {"km_to_alarm": 1.0}, None)
        rows = [(ids[0], {"km_to_alarm": 2.0}, None), (ids[1], None, "failed"),
                (ids[2], {"km_to_alarm": 3.0}, None)]  # fmt: skip
        assert repo.add_results(s, job.id, rows) == {ids[1], ids[2]}
        s.commit()
        q = select(ForecastResult).where(ForecastResult.job_id == job.id)
        got = {r.wheel_id: (r.km_to_alarm, r.error) for r in s.scalars(q)}
    assert got == {ids[0]: (1.0, None), ids[1]: (None, "failed"), ids[2]: (3.0, None)}


# the coordinator's share (issue 17, item 4): held-out records on the workers, one pool ---------


def test_each_wheels_span_cut_from_the_pool_is_its_fleet_records_bit_for_bit():
    """``records_without(pool, span)`` gives every wheel the rows ``fleet_records`` gave it
    (the stored records of wheels outside the job, then the others' in job order), byte for
    byte — including wheels without records and a stored wheel that is also in the job."""
    from wheelpoly_core.prognosis.model_choice import SHAPES, SkillRecords

    rng = np.random.default_rng(7)

    def recs(n):
        e = np.round(rng.normal(size=(n, len(SHAPES))), 4)
        e[rng.random(e.shape) < 0.2] = np.nan
        return SkillRecords(np.round(rng.uniform(1e3, 4e4, n), 1), e)

    own = {11: recs(5), 12: SkillRecords.empty(), 13: recs(1), 14: recs(40), 15: recs(3)}
    rows = [(1, {"skill": recs(4).to_dict()}), (2, None), (3, {"multiplier": 1.0}),
            (12, {"skill": recs(2).to_dict()}), (4, {"skill": recs(6).to_dict()})]  # fmt: skip
    reference = fsvc.fleet_records(own, rows)
    pool, spans = fsvc.fleet_pool(own, rows)
    assert pool.n == 4 + 6 + 5 + 1 + 40 + 3
    for wid in own:
        got, want = fsvc.records_without(pool, spans[wid]), reference(wid)
        assert got.horizon_km.shape == want.horizon_km.shape
        assert got.error_db.shape == want.error_db.shape
        assert got.horizon_km.tobytes() == want.horizon_km.tobytes()
        assert got.error_db.tobytes() == want.error_db.tobytes()
    # a pool beyond MAX_FLEET_RECORDS: each wheel reads the same even sample of the others'
    # records as the forecast would take from its full fleet records (``thinned``)
    big = {100 + i: recs(40) for i in range(60)}  # 2 400 records
    reference = fsvc.fleet_records(big, rows)
    pool, spans = fsvc.fleet_pool(big, rows)
    for wid in (100, 131, 159):
        got, want = fsvc.records_without(pool, spans[wid]), reference(wid).thinned()
        assert want.n == 2_000 and reference(wid).n == 2_400 - 40 + 4 + 2 + 6
        assert got.horizon_km.tobytes() == want.horizon_km.tobytes()
        assert got.error_db.tobytes() == want.error_db.tobytes()
    # nothing to pool: every wheel gets the empty records
    pool, spans = fsvc.fleet_pool({5: SkillRecords.empty()}, [])
    got = fsvc.records_without(pool, spans[5])
    assert got.n == 0 and got.error_db.shape == (0, len(SHAPES))


class _Records(ThreadExecutor):
    """Counts its held-out-records tasks (failing them with *fail*: the coordinator then
    computes them) and keeps every forecast document its tasks return."""

    def __init__(self, workers, fail=False):
        super().__init__(workers)
        self.fail, self.docs, self.n_records = fail, {}, 0

    def submit(self, fn, *args):
        if fn is tasks.records_group:
            self.n_records += 1
            return super().submit(_boom if self.fail else fn, *args)

        def keep(*a):
            out = fn(*a)
            self.docs.update({wid: _decoded(doc) for wid, doc, *_ in out})
            return out

        return super().submit(keep, *args)


def _decoded(doc):
    """A task's document as a dict: screening tasks return theirs encoded (the text written)."""
    from app.db import json_codec

    return json_codec.loads(doc.text) if isinstance(doc, json_codec.Encoded) else doc


def _boom(*_):
    raise RuntimeError("worker lost its records")


@pytest.mark.parametrize("fail", [False, True], ids=["workers", "computed-here"])
def test_held_out_records_equal_those_the_coordinator_computed(app, settings, fleet, fail):
    """A fleet job's held-out records come from the workers (tasks of RECORDS_CHUNK wheels):
    each wheel's stored records equal, byte for byte, those computed as the coordinator
    computed them before (``own_records`` with the job's fleet prior, from the same stored
    fits); so do they when every records task fails (then computed in the coordinator); and
    every document read back, result and latest forecast, equals the one its task returned
    (encoded once, written twice)."""
    from app.db.models import WheelForecast
    from app.schemas.forecasts import ForecastIn
    from app.services.forecast_jobs import create_job
    from wheelpoly_core.prognosis.model_choice import SkillRecords

    limits = fsvc.limits_of(settings)
    config = fsvc.GrowthConfig(speed_kmh=300.0)
    with app.state.sessionmaker() as s:  # the reference, from what the job will read
        wheels = repo.all_wheels(s)
        inputs = fsvc.load_inputs_bulk(s, wheels, settings)
        fits, growth = {}, {}
        for w in wheels:
            if inputs[w.id].start_ref is not None:
                growth[w.id] = fsvc.growth_rates(config, inputs[w.id].radius_m)[0]
                fits[w.id] = fsvc.own_fit(inputs[w.id], growth[w.id], limits.band)
        rows = repo.stored_own_fits(s, {w.trainset for w in wheels})
        prior = fsvc.fleet_prior_for(s, None, fits, rows=rows)
        job, _ = create_job(s, ForecastIn(**BODY), None, None)
        jid = job.id
    ex = _Records(2, fail=fail)
    try:
        assert tasks.run_forecast_job(jid, app.state.sessionmaker, settings, ex) == "partial"
    finally:
        ex.shutdown()
    assert ex.n_records == 4  # 64 wheels with a profile, 16 per task
    got = _results(app, jid)
    with app.state.sessionmaker() as s:
        stored = dict(s.execute(select(WheelForecast.wheel_id, WheelForecast.own_fit)).all())
        latest = dict(s.execute(select(WheelForecast.wheel_id, WheelForecast.result)).all())
    assert len(ex.docs) == 64
    for wid, doc in ex.docs.items():  # (the task's notes and profile added)
        assert got[wid][0] == doc and latest[wid] == doc
    n_records = 0
    for wid, g in growth.items():
        want = fsvc.own_records(inputs[wid], g, limits.band, prior)
        have = SkillRecords.from_dict((stored[wid] or {}).get("skill"))
        if want.n == 0:
            assert have is None
            continue
        n_records += 1
        assert have.horizon_km.tobytes() == want.horizon_km.tobytes()
        assert np.array_equal(have.error_db, want.error_db, equal_nan=True)
    assert n_records >= 32


def test_the_fleet_sample_is_every_wheel_up_to_its_limit_then_an_even_spread():
    """``fleet_sample``: the pool's wheels in ``fleet_pool``'s order (stored rows of wheels
    outside the job, then the job's), all of them up to the limit, else those at rows
    ⌊i·(n − 1)/(limit − 1)⌉ (hand-computed); a stored row of a job wheel is the job's."""
    rows = [(1, {}), (2, None), (12, {}), (3, {})]
    job = [11, 12, 13, 14, 15, 16, 17]
    # pool order: 1, 2, 3, 11, 12, 13, 14, 15, 16, 17 (12's stored row is the job's)
    assert fsvc.fleet_sample(job, rows) == {1, 2, 3, 11, 12, 13, 14, 15, 16, 17}
    assert fsvc.fleet_sample(job, rows, limit=10) == {1, 2, 3, 11, 12, 13, 14, 15, 16, 17}
    # 10 wheels, 4 kept: positions 0, 3, 6, 9 (0, 3, 6, 9 exactly: 9/3 = 3)
    assert fsvc.fleet_sample(job, rows, limit=4) == {1, 11, 14, 17}
    # 7 wheels, 3 kept: positions 0, 3, 6
    assert fsvc.fleet_sample(job, [], limit=3) == {11, 14, 17}
    assert fsvc.fleet_sample([], [], limit=3) == set()


def test_a_wheel_sample_keeps_the_band_of_a_fleet_whose_wheels_differ():
    """Why sampling wheels is enough: 20 000 wheels of 15 records each, every wheel's errors
    scaled by a wheel effect (its records alike, the fleet's not: the case where taking
    whole wheels could mislead); the fleet records a forecast reads from the 2 000 sampled
    wheels (``fleet_sample``, then ``thinned``: ≈ one record per wheel) give a 90 %
    conformal quantile that covers the whole pool's scores to within 3 binomial standard
    deviations of 2 000 draws (±2.0 %), as the thinned whole pool does."""
    import math

    from wheelpoly_core.prognosis import conformal
    from wheelpoly_core.prognosis.model_choice import MAX_FLEET_RECORDS, SHAPES, SkillRecords

    rng = np.random.default_rng(23)
    n_wheels, per = 20_000, 15
    effect = rng.lognormal(0.0, 0.5, n_wheels)  # wheels differ by ×0.37–2.7 (2σ)
    own = {}
    for wid in range(n_wheels):
        h = rng.uniform(1e3, 6e4, per)
        own[wid] = SkillRecords(h, effect[wid] * rng.standard_t(4, size=(per, len(SHAPES))))
    pool = SkillRecords.concat(list(own.values()))
    scores = np.abs(pool.error_db[:, 0]) / conformal.scale(pool.horizon_km)
    sample = fsvc.fleet_sample(list(own), [])
    assert len(sample) == fsvc.FLEET_SAMPLE_WHEELS == MAX_FLEET_RECORDS
    read = SkillRecords.concat([own[w] for w in sorted(sample)]).thinned()
    assert read.n == MAX_FLEET_RECORDS
    q = conformal.conformal_quantile(np.abs(read.error_db[:, 0]) / conformal.scale(read.horizon_km),
                                     0.90)  # fmt: skip
    coverage = float(np.mean(scores <= q))
    assert abs(coverage - 0.90) <= 3 * math.sqrt(0.9 * 0.1 / MAX_FLEET_RECORDS), coverage


@pytest.mark.parametrize("fail", [False, True], ids=["workers", "computed-here"])
def test_a_job_beyond_its_fleet_sample_pools_only_the_samples_records(
    app, settings, fleet, monkeypatch, fail
):
    """A job of more wheels than ``FLEET_SAMPLE_WHEELS`` (10 here) computes the held-out
    records of its 10 sampled wheels before the forecasts (one records task; computed in
    the coordinator when it fails) and those of the other 54 in their forecast tasks: every
    wheel's stored records equal ``own_records`` with the job's prior byte for byte, and
    every document equals the forecast of the same wheel given its records and, as its fleet
    records, the concatenation of the *sampled* wheels' records other than its own (in job
    order) — computed here without the pool, its spans or the sample rule."""
    from app.db.models import WheelForecast
    from app.schemas.forecasts import ForecastIn
    from app.services.forecast_jobs import create_job
    from app.services.shape_choice import candidate_shapes
    from wheelpoly_core.prognosis.model_choice import SkillRecords

    monkeypatch.setattr(fsvc, "FLEET_SAMPLE_WHEELS", 10)
    limits = fsvc.limits_of(settings)
    config = fsvc.GrowthConfig(speed_kmh=300.0)
    with app.state.sessionmaker() as s:  # the reference, from what the job will read
        wheels = tasks._resolve(s, BODY)
        inputs = fsvc.load_inputs_bulk(s, wheels, settings)
        order = [w.id for w in wheels if inputs[w.id].start_ref is not None]
        fits, growth = {}, {}
        for wid in order:
            growth[wid] = fsvc.growth_rates(config, inputs[wid].radius_m)[0]
            fits[wid] = fsvc.own_fit(inputs[wid], growth[wid], limits.band)
        assert repo.stored_own_fits(s, {w.trainset for w in wheels}) == []  # no stored rows
        prior = fsvc.fleet_prior_for(s, None, fits, rows=[])
        candidates = candidate_shapes(s, settings)
        job, _ = create_job(s, ForecastIn(**BODY), None, None)
        jid = job.id
    assert len(order) == 64
    sampled = [order[i] for i in (0, 7, 14, 21, 28, 35, 42, 49, 56, 63)]  # ⌊i·63/9⌉
    own = {wid: fsvc.own_records(inputs[wid], growth[wid], limits.band, prior) for wid in order}
    options = dict(mode="screening", speed_kmh=300.0, km_per_day=1500.0, horizon_km=200_000.0,
                   n_points=fsvc.TRAJECTORY_POINTS, risk=settings.forecast_risk)  # fmt: skip
    ex = _Records(2, fail=fail)
    try:
        assert tasks.run_forecast_job(jid, app.state.sessionmaker, settings, ex) == "partial"
    finally:
        ex.shutdown()
    assert ex.n_records == 1  # the 10 sampled wheels' records, one task
    with app.state.sessionmaker() as s:
        stored = dict(s.execute(select(WheelForecast.wheel_id, WheelForecast.own_fit)).all())
    assert set(ex.docs) == set(order)
    for wid in order:
        have = SkillRecords.from_dict((stored[wid] or {}).get("skill"))
        if own[wid].n == 0:
            assert have is None
        else:
            assert have.horizon_km.tobytes() == own[wid].horizon_km.tobytes()
            assert np.array_equal(have.error_db, own[wid].error_db, equal_nan=True)
        fleet_recs = SkillRecords.concat([own[k] for k in sampled if k != wid])
        item = (inputs[wid], growth[wid], fsvc.calibration_for(fits[wid], prior), own[wid],
                fleet_recs)  # fmt: skip
        ((_, want, err),) = tasks.forecast_group([item], limits, options, None, candidates)
        assert err is None
        got = {k: v for k, v in ex.docs[wid].items() if k != "operating_profile"}
        want = want | ({"notes": got["notes"]} if "notes" in got else {})
        assert got == want, wid


class _Window(ThreadExecutor):
    """Counts the forecast tasks submitted and not yet collected by the coordinator (the
    most at any submit) and keeps every forecast document."""

    def __init__(self, workers):
        super().__init__(workers)
        self.out, self.most, self.n, self.docs = set(), 0, 0, {}

    def submit(self, fn, *args):
        f = super().submit(fn, *args)
        if fn is tasks.forecast_group:
            self.out.add(f)
            self.n += 1
            self.most = max(self.most, len(self.out))
        return f

    def as_completed(self, futures, timeout):
        for f in super().as_completed(futures, timeout):
            if f in self.out:
                self.out.discard(f)
                self.docs.update({wid: _decoded(doc) for wid, doc, *_ in f.result()})
            yield f


def test_a_job_keeps_only_a_window_of_tasks_in_flight_with_the_same_results(
    app, settings, fleet, monkeypatch
):
    """The coordinator submits a job's forecast tasks as results come back, never more
    than ``in_flight`` (here 3) uncollected at once, and the documents equal those of the
    same what-if job with every task submitted at once (the window larger than the job)."""

    body = BODY | {"adopt": False}  # what-if: the second job reads what the first read
    docs = {}
    for name, window in (("all at once", 10_000), ("window", 3)):
        monkeypatch.setattr(tasks, "IN_FLIGHT_MIN", window)
        monkeypatch.setattr(tasks, "IN_FLIGHT_PER_SLOT", 1)
        ex = _Window(2)
        jid = _run(app, settings, body, ex)
        assert ex.n == 16  # 64 wheels, one bogie (4 wheels) per task
        assert ex.most == min(window, 16), name
        docs[name] = {wid: doc for wid, doc in ex.docs.items()}
        got = _results(app, jid)
        assert all(got[wid][0] == doc for wid, doc in ex.docs.items())
    assert len(docs["window"]) == 64
    assert docs["window"] == docs["all at once"]


def test_a_screening_job_reads_its_inputs_again_a_chunk_at_a_time(
    app, settings, fleet, monkeypatch
):
    """The coordinator reads a screening job's inputs for the own fits and again, a chunk
    of wheels at a time, as their tasks are submitted (it never holds more than one chunk of
    them: ``BULK_WHEELS`` = 6 here, bogies of 4 whole), and the documents equal those of the
    same what-if job read in one chunk."""

    most = []

    class Spy(tasks._Reloader):
        def take(self, group, later):
            out = super().take(group, later)
            most.append(len(self.ready) + len(out))
            return out

    monkeypatch.setattr(tasks, "_Reloader", Spy)
    body = BODY | {"adopt": False}
    docs = {}
    for name, chunk in (("one chunk", 2_000), ("chunks of 6", 6)):
        monkeypatch.setattr(fsvc, "BULK_WHEELS", chunk)
        most.clear()
        ex = _Window(2)
        _run(app, settings, body, ex)
        docs[name] = dict(ex.docs)
        assert len(most) == 16  # one take per task
    assert max(most) == 4  # chunks of 6: one bogie (4 wheels) at a time, never 2 (8 > 6)
    assert len(docs["chunks of 6"]) == 64 and docs["chunks of 6"] == docs["one chunk"]


def test_a_wheel_measured_while_its_job_runs_is_forecast_from_its_new_history(app, settings, fleet):
    """A profile uploaded between the job's own fits and its wheel's task: the task reads
    the wheel's inputs again, so its forecast starts from the new profile and its stored own
    fit is the fit of the new history (``own_fit`` of the inputs read after the job), not the
    one the job computed before the upload."""
    from datetime import timedelta

    from app.db.models import WheelForecast
    from app.schemas.forecasts import ForecastIn
    from app.services.forecast_jobs import create_job
    from app.services.ingest import UploadMeta, ingest_profile
    from tests.app.helpers import profile_csv

    with app.state.sessionmaker() as s:
        wheel = repo.get_wheel_by_key(s, fleet[-3])  # a wheel of the last bogie
        last = repo.latest_profile(s, wheel.id)
        when, km = last.measured_at + timedelta(days=9), last.mileage_km + 12_000.0
        job, _ = create_job(s, ForecastIn(**BODY), None, None)
        jid, wid, last_id = job.id, wheel.id, last.id
        car, axle, side = wheel.car, wheel.axle, wheel.side
    uploaded = []

    class Upload(tasks._Reloader):
        def take(self, group, later):
            if not uploaded:  # before the first task: after every own fit of the job
                quiet = settings.model_copy(update={"forecast_on_upload": False})
                with app.state.sessionmaker() as s:
                    meta = UploadMeta(TRAINSET, car, axle, side, when, km)
                    ingest_profile(s, quiet, data=profile_csv(20, 15.0, seed=99), meta=meta)
                    uploaded.append(repo.latest_profile(s, wid).id)
            return super().take(group, later)

    import app.jobs.tasks as mod

    old = mod._Reloader
    mod._Reloader = Upload
    ex = _Window(2)
    try:
        assert tasks.run_forecast_job(jid, app.state.sessionmaker, settings, ex) == "partial"
    finally:
        ex.shutdown()
        mod._Reloader = old
    assert ex.docs[wid]["profile_id"] == uploaded[0] != last_id
    limits = fsvc.limits_of(settings)
    with app.state.sessionmaker() as s:
        inp = fsvc.load_inputs(s, s.get(Wheel, wid), settings)
        stored = s.scalar(select(WheelForecast.own_fit).where(WheelForecast.wheel_id == wid))
    assert inp.profile_id == uploaded[0] and len(inp.mileage_km) == 4
    g = fsvc.growth_rates(fsvc.GrowthConfig(speed_kmh=300.0), inp.radius_m)[0]
    want = fsvc.own_fit_doc(fsvc.own_fit(inp, g, limits.band), None)
    assert {k: v for k, v in stored.items() if k != "skill"} == want


def test_stored_own_fits_except_a_jobs_wheels_are_the_same_rows_unparsed_for_them(
    app, settings, fleet
):
    """``stored_own_fits_except``: the rows of ``stored_own_fits`` in the same order, the
    same parsed fits for the wheels not skipped, None for the skipped ones, read a few rows
    at a time (a batch of 3 over 64 stored rows and one without a fit)."""
    from app.db.models import WheelForecast

    ex = ThreadExecutor(2)
    _run(app, settings, BODY, ex)
    with app.state.sessionmaker() as s:
        row = s.scalars(select(WheelForecast)).first()
        row.own_fit, cleared = None, row.wheel_id
        s.commit()
        trainsets = {w.trainset for w in repo.all_wheels(s)}
        want = repo.stored_own_fits(s, trainsets)
        skip = {wid for i, (wid, _) in enumerate(want) if i % 3}
        got = repo.stored_own_fits_except(s, trainsets, skip, batch=3)
    # (a wheel whose fit was impossible has no own fit either: PostgreSQL's first row may be it)
    assert len(want) == 64 and dict(want)[cleared] is None and sum(d is None for _, d in want) <= 2
    want = sorted(want, key=lambda r: r[0])  # by wheel id (the heap's order moves)
    assert [wid for wid, _ in got] == [wid for wid, _ in want]
    for (wid, d), (_, have) in zip(want, got, strict=True):
        assert have == (None if wid in skip else d)
    kept = [d for wid, d in want if wid not in skip and d is not None]
    assert sum(d is not None for _, d in got) == len(kept) >= 20


def test_the_batch_upsert_keeps_the_rule_of_the_single_one(app, settings, fleet):
    """``store_latest_many`` stores as ``store_latest`` does: a new row inserted, a stored
    row updated, a forecast from an older profile than the stored one's skipped while that
    profile is active, stored once it is withdrawn; full mode keeps the stored own fit."""
    from app.db import json_codec
    from app.db.models import Profile, WheelForecast

    with app.state.sessionmaker() as s:
        wheels = repo.all_wheels(s)[:3]
        pids = {w.id: [p.id for p in repo.list_profiles(s, w.id)] for w in wheels}
        a, b, c = (w.id for w in wheels)

        def doc(wid, pid, km):
            return {"profile_id": pid, "km_to_alarm": km, "km_to_alarm_band": [km - 1, km + 1],
                    "calibration": {"source": "wheel"}, "dominant_order": 20}  # fmt: skip

        def entries(docs, own):
            return [(w, "T", d, json_codec.encode(d), own) for w, d in docs.items()]

        first = {a: doc(a, pids[a][-1], 100.0), b: doc(b, pids[b][-1], 200.0)}
        assert fsvc.store_latest_many(s, entries(first, {"m": 1}), mode="screening") == {a, b}
        s.commit()
        # a: an older profile than the stored one's (active): skipped; b: the same profile,
        # updated; c: no row yet, inserted
        later = {a: doc(a, pids[a][-2], 111.0), b: doc(b, pids[b][-1], 222.0),
                 c: doc(c, pids[c][-1], 333.0)}  # fmt: skip
        assert fsvc.store_latest_many(s, entries(later, {"m": 2}), mode="screening") == {b, c}
        s.commit()
        rows = {r.wheel_id: r for r in s.scalars(select(WheelForecast))}
        assert (rows[a].km_to_alarm, rows[a].own_fit, rows[a].result) == (100.0, {"m": 1}, first[a])
        assert (rows[b].km_to_alarm, rows[b].own_fit, rows[b].result) == (222.0, {"m": 2}, later[b])
        assert (rows[c].km_to_alarm_low, rows[c].km_to_alarm_high) == (332.0, 334.0)
        assert rows[c].result == later[c] and rows[c].trainset == "T"
        # the stored profile of a withdrawn: the older one's forecast is stored; full mode
        # keeps the stored own fit
        s.get(Profile, pids[a][-1]).withdrawn_at = datetime(2026, 12, 1, tzinfo=UTC)
        s.flush()
        assert fsvc.store_latest_many(s, entries({a: later[a]}, {"m": 3}), mode="full",
                                      job_id=None) == {a}  # fmt: skip
        s.commit()
        s.expire_all()
        row = s.scalar(select(WheelForecast).where(WheelForecast.wheel_id == a))
        assert (row.km_to_alarm, row.mode, row.own_fit) == (111.0, "full", {"m": 1})
        assert row.result == later[a]


def test_an_encoded_document_is_written_as_is_and_refused_by_a_plain_serializer():
    import json

    from app.db import json_codec

    d = {"a": [1.0, 0.1, 1e-7, 123456789.123], "b": None, "c": "é", "n": 2**70}
    enc = json_codec.encode(d)
    assert json.loads(json_codec.dumps(enc)) == d  # (2**70: the standard library's text)
    assert json_codec.dumps({"x": 1}) == json.dumps({"x": 1})
    with pytest.raises(TypeError):
        json.dumps(enc)


def test_task_sizes_grow_with_the_job_and_keep_bogies_whole():
    """Up to 16 × the smallest size a job keeps the smallest tasks (one bogie; 16 wheels of
    held-out records), then at least 16 tasks, at most 32 wheels each; packed groups keep
    fleet order and never split a group."""
    assert [tasks.task_size(n, 4) for n in (1, 8, 64, 65, 128, 255, 512, 1024, 64_000)] == [
        4, 4, 4, 4, 8, 15, 32, 32, 32]  # fmt: skip
    assert [tasks.task_size(n, 16) for n in (64, 300, 512, 64_000)] == [16, 18, 32, 32]
    groups = [[1, 2, 3, 4], [5, 6, 7, 8], [9, 10], [11, 12, 13, 14], [15, 16, 17, 18, 19]]
    assert tasks.pack_groups(groups, 8) == [
        [1, 2, 3, 4, 5, 6, 7, 8], [9, 10, 11, 12, 13, 14], [15, 16, 17, 18, 19]]  # fmt: skip
    assert tasks.pack_groups(groups, 4) == groups  # a group of 5 stays whole
    assert tasks.pack_groups([], 32) == []


def test_larger_tasks_give_the_same_documents_and_records(app, settings, fleet, monkeypatch):
    """The same fleet job (what-if: nothing stored between the two) with one bogie per
    forecast task and 16 wheels per records task, then with 32 wheels per task of either
    kind (``TASK_SPLIT`` 1): the same documents, value for value, from 4× fewer tasks."""
    body = BODY | {"adopt": False}
    counts = []
    for split in (tasks.TASK_SPLIT, 1):
        monkeypatch.setattr(tasks, "TASK_SPLIT", split)
        ex = _Records(2)
        n_forecast = []
        submit = ex.submit

        def counting(fn, *args, _submit=submit, _n=n_forecast):
            if fn is tasks.forecast_group:
                _n.append(len(args[0]))
            return _submit(fn, *args)

        ex.submit = counting

        jid = _run(app, settings, body, ex)
        counts.append((ex.n_records, sorted(n_forecast)))
        if split == 1:
            packed, packed_docs = _results(app, jid), ex.docs
        else:
            bogie, bogie_docs = _results(app, jid), ex.docs
    assert counts == [(4, [4] * 16), (2, [32, 32])]
    assert len(bogie) == len(packed) == 65
    assert packed == bogie  # every stored document and error, value for value
    assert packed_docs == bogie_docs and len(packed_docs) == 64


def test_a_fleet_jobs_documents_are_compressed_fast_and_read_back_the_same(app, settings, fleet):
    """On PostgreSQL (with lz4) the job's write transactions compress the documents with
    lz4: every stored result and latest forecast is lz4-compressed and reads back equal to
    the document its task returned; SQLite has nothing to set."""
    from app.db.models import WheelForecast

    ex = _Records(2)

    jid = _run(app, settings, BODY, ex)
    got = _results(app, jid)
    with app.state.sessionmaker() as s:
        latest = dict(s.execute(select(WheelForecast.wheel_id, WheelForecast.result)).all())
        fast = repo.fast_compression(s)
        s.rollback()
        if s.get_bind().dialect.name != "postgresql":
            assert fast is False
        else:
            from sqlalchemy import text

            methods = set(s.scalars(text(
                "SELECT DISTINCT pg_column_compression(result) FROM forecast_result "
                "WHERE job_id = :j AND error IS NULL"), {"j": jid}))  # fmt: skip
            lz4 = s.scalar(text("SELECT 'lz4' = ANY(enumvals) FROM pg_settings "
                                "WHERE name = 'default_toast_compression'"))  # fmt: skip
            assert fast == bool(lz4)
            assert methods == ({"lz4"} if lz4 else {"pglz"})
    assert len(ex.docs) == 64
    for wid, doc in ex.docs.items():
        assert got[wid][0] == doc and latest[wid] == doc


def _forecast_group_before(items, limits, options, pool=None, candidates=None, prior=None,
                           *_finish):  # fmt: skip
    """Reference, the task before (kept as it was): the forecast documents returned as dicts,
    the coordinator then appended each wheel's note and set the operating profile
    (``record`` before), then encoded them (``_write_batch``). Called without the job's
    profile, the task today returns its dicts and the coordinator finishes them so."""
    return tasks.forecast_group(items, limits, options, pool, candidates, prior)


def _finished_before(doc, note, profile):
    """Reference: what the coordinator did to a task's document before writing it."""
    if note:
        doc["notes"] = [*(doc.get("notes") or []), note]
    doc["operating_profile"] = profile
    return doc


class _Before(ThreadExecutor):
    """The forecast tasks run as before (dict documents, finished in the coordinator)."""

    def submit(self, fn, *args):
        return super().submit(_forecast_group_before if fn is tasks.forecast_group else fn,
                              *args)  # fmt: skip


def _stored_texts(app, jid) -> tuple[dict, dict]:
    """The job's result rows and the wheels' forecast rows: wheel id → (JSON text as stored,
    the other columns)."""
    from sqlalchemy import String, cast

    from app.db.models import WheelForecast

    def cols(table, skip):
        return [c for c in table.__table__.columns if c.name not in skip]

    with app.state.sessionmaker() as s:
        r_cols = cols(ForecastResult, {"id", "job_id", "result", "created_at"})
        res = {
            row[0]: (row[1], row[2:])
            for row in s.execute(
                select(ForecastResult.wheel_id, cast(ForecastResult.result, String), *r_cols)
                .where(ForecastResult.job_id == jid)
            )
        }  # fmt: skip
        f_cols = cols(WheelForecast, {"id", "job_id", "result", "updated_at"})
        fc = {
            row[0]: (row[1], row[2:])
            for row in s.execute(
                select(WheelForecast.wheel_id, cast(WheelForecast.result, String), *f_cols)
            )
        }
    return res, fc


def test_documents_encoded_by_the_tasks_are_those_the_coordinator_wrote(app, settings, fleet):
    """The forecast tasks finish (note, operating profile) and encode their documents: the
    same fleet job run as before (dict documents finished and encoded by the coordinator:
    the reference) and as now stores, in its result rows and the wheels' forecast rows, the
    same JSON text byte for byte and the same columns, and reads back the same documents,
    value for value; a task's encoded document is the text of the reference's dict."""
    from app.db import json_codec

    stored, read = [], []
    for ex in (_Before(2), _Records(2), _Before(2)):  # (the last: the rows stored before
        # the second job, the same fleet prior and stored fits: the first and last agree)
        jid = _run(app, settings, BODY, ex)
        stored.append(_stored_texts(app, jid))
        read.append(_results(app, jid))
    (res_old, fc_old), (res_new, fc_new), (res_again, fc_again) = stored
    assert res_old == res_again and fc_old == fc_again  # the reference is repeatable
    assert len(res_new) == 65 and len(fc_new) == 64
    assert res_new == res_old  # text byte for byte, km_to_alarm and error alike
    assert fc_new == fc_old  # the forecast rows: text and every summary column
    assert read[1] == read[0]  # the documents read back, value for value
    # one task called directly: its encoded text is the reference's, finished as before
    limits = fsvc.limits_of(settings)
    config = fsvc.GrowthConfig(speed_kmh=300.0)
    with app.state.sessionmaker() as s:
        wheels = [w for w in repo.all_wheels(s)][:6]
        inputs = fsvc.load_inputs_bulk(s, wheels, settings)
    items, notes = [], {}
    for w in wheels:
        if inputs[w.id].start_ref is None:
            continue
        g, note = fsvc.growth_rates(config, inputs[w.id].radius_m)
        fit = fsvc.own_fit(inputs[w.id], g, limits.band)
        items.append((inputs[w.id], g, fsvc.calibration_for(fit, None)))
        notes[w.id] = note or "a note"  # (the demo's source gives none: a note appended)
    options = dict(mode="screening", speed_kmh=300.0, km_per_day=1500.0, horizon_km=200_000.0,
                   n_points=fsvc.TRAJECTORY_POINTS, risk=settings.forecast_risk)  # fmt: skip
    profile = config.to_dict() | {"km_per_day": 1500.0}
    new = tasks.forecast_group(items, limits, options, None, None, None, profile, notes)
    old = _forecast_group_before(items, limits, options)
    assert len(new) == len(old) >= 4
    for (wid, enc, err), (wid0, doc, err0) in zip(new, old, strict=True):
        assert (wid, err) == (wid0, err0) and err is None
        want = _finished_before(doc, notes[wid], profile)
        assert enc.text == json_codec.encode(want).text
        assert json_codec.loads(enc.text) == want
        assert enc.fields == {"profile_id": want["profile_id"], **fsvc.summary(want)}
        assert want["notes"][-1] == notes[wid]


def test_an_encoded_result_is_cheap_to_size_and_pickle():
    """A task's encoded document: pickled as its text and fields, sized (``sys.getsizeof``,
    what ``dask.sizeof`` falls back to) by its text without walking anything."""
    import pickle
    import sys

    from app.db import json_codec

    doc = {"a": [0.5] * 3000, "km_to_alarm": 12.5, "profile_id": 3}
    enc = fsvc.encode_forecast(doc)
    back = pickle.loads(pickle.dumps(enc, protocol=5))
    assert type(back) is json_codec.Encoded
    assert (back.text, back.fields) == (enc.text, enc.fields)
    assert back.fields["km_to_alarm"] == 12.5 and back.fields["profile_id"] == 3
    assert sys.getsizeof(enc) >= len(enc.text) > 12_000
    assert json_codec.dumps(back) == enc.text
    dask_sizeof = pytest.importorskip("dask.sizeof").sizeof
    assert len(enc.text) <= dask_sizeof(enc) < len(enc.text) + 4_000


def test_late_tasks_forgets_the_tasks_already_collected():
    """``_late_tasks`` keeps the start times of the tasks still waiting only: a collected
    in-process future holds its result (a large job's results stayed in the coordinator)."""
    from concurrent.futures import Future

    class Running:
        @staticmethod
        def running(futures):
            return list(futures)

    done, waiting = Future(), {Future(), Future()}
    since = {done: 0.0}
    assert tasks._late_tasks(Running(), waiting, since, 1e9) == []
    assert set(since) == waiting
    late = tasks._late_tasks(Running(), waiting, {f: -1e12 for f in waiting}, 1.0)
    assert set(late) == waiting
