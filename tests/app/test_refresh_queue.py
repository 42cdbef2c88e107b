"""The deferred upload-time refresh (``forecast_on_upload=deferred``): queued durably with the
upload, drained after its commit; a queue left by a stop is drained later; past
``forecast_refresh_max_lag_s`` uploads refresh in their own transaction (the staleness
bound)."""

from __future__ import annotations

from datetime import timedelta

import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import sessionmaker

from app.db.base import utcnow
from app.db.models import ForecastRefresh, WheelForecast
from app.services import forecasts as fsvc
from tests.app.test_forecast_service import HISTORY, WHEEL, _reason, _upload

pytestmark = pytest.mark.db


def _count(app, model) -> int:
    with app.state.sessionmaker() as s:
        return s.scalar(select(func.count()).select_from(model))


@pytest.fixture
def deferred(app, monkeypatch):
    app.state.settings.forecast_on_upload = "deferred"
    monkeypatch.setattr(fsvc, "_oldest_pending", [None])
    return app


def test_a_queue_left_by_a_stop_is_drained_later(deferred, client, auth, monkeypatch):
    app = deferred
    monkeypatch.setattr(fsvc, "drain_later", lambda bind, s: None)  # "killed" before draining
    for i, (d, a) in enumerate(HISTORY):
        _upload(client, auth, d, a, seed=i, day=i + 1)
    assert _count(app, ForecastRefresh) == 1  # one row per wheel, moved by each upload
    assert _count(app, WheelForecast) == 0  # stale: not refreshed yet
    bind = app.state.sessionmaker.kw["bind"]  # the test's connection
    assert fsvc._drain(bind, app.state.settings) == 1
    assert _count(app, ForecastRefresh) == 0 and _count(app, WheelForecast) == 1
    h = client.get(f"/api/v1/wheels/{WHEEL}/health", headers=auth("reader")).json()
    assert _reason(h, "forecast")["data"]["km_to_alarm"] is not None


def _queue(app) -> list[tuple[int, object]]:
    with app.state.sessionmaker() as s:
        return [tuple(r) for r in s.execute(
            select(ForecastRefresh.wheel_id, ForecastRefresh.requested_at).order_by(
                ForecastRefresh.requested_at, ForecastRefresh.wheel_id
            )
        )]  # fmt: skip


def _lag_queue(app, seconds: float) -> None:
    """Date every queued request *seconds* back (a drainer that fell behind)."""
    from sqlalchemy import update

    with app.state.sessionmaker() as s:
        s.execute(
            update(ForecastRefresh).values(requested_at=utcnow() - timedelta(seconds=seconds))
        )
        s.commit()


def test_a_lagging_queue_makes_uploads_refresh_themselves(deferred, client, auth, monkeypatch):
    app = deferred
    monkeypatch.setattr(fsvc, "drain_later", lambda bind, s: None)
    # a drain submitted before (the app's start-up drain, an earlier test's) would set the
    # drainer's last look to "empty" on top of the lag set below: let it finish first (the
    # CI flake: one upload deferred, its queue row left)
    fsvc.wait_deferred()
    _upload(client, auth, *HISTORY[0], seed=0, day=1)  # queued, not drained
    _lag_queue(app, 60.0)
    monkeypatch.setattr(fsvc, "_oldest_pending", [_queue(app)[0][1]])
    assert fsvc.refresh_lag_s() > app.state.settings.forecast_refresh_max_lag_s
    _upload(client, auth, *HISTORY[1], seed=1, day=2)
    # refreshed in the upload's transaction, which answered the queued request too
    assert _count(app, ForecastRefresh) == 0
    assert _count(app, WheelForecast) == 1
    _upload(client, auth, *HISTORY[2], seed=2, day=3)  # the queue lags no more: deferred
    assert _count(app, ForecastRefresh) == 1


def test_an_old_last_look_at_an_empty_queue_does_not_stop_deferring(deferred, client, auth,
                                                                    monkeypatch):  # fmt: skip
    """The drainer's last look says "60 s behind" but the queue is empty (another process's
    drainer emptied it): the upload reads the queue again and defers."""
    app = deferred
    monkeypatch.setattr(fsvc, "drain_later", lambda bind, s: None)
    fsvc.wait_deferred()
    monkeypatch.setattr(fsvc, "_oldest_pending", [utcnow() - timedelta(seconds=60)])
    _upload(client, auth, *HISTORY[0], seed=0, day=1)
    assert _count(app, ForecastRefresh) == 1 and _count(app, WheelForecast) == 0
    assert fsvc.refresh_lag_s() < 5.0  # the upload's look, not the old one


def test_a_queued_wheel_keeps_its_first_request_time(deferred, client, auth, monkeypatch):
    """A wheel asked for again while queued keeps its first request time (so the oldest
    row's age is the staleness of the oldest upload not refreshed); once the drainer removed
    the row (under the wheel's lock) a later request queues the wheel again."""
    app = deferred
    from app.db import repositories as repo

    monkeypatch.setattr(fsvc, "drain_later", lambda bind, s: None)
    _upload(client, auth, *HISTORY[0], seed=0, day=1)
    ((wid, first),) = _queue(app)
    _upload(client, auth, *HISTORY[1], seed=1, day=2)
    assert _queue(app) == [(wid, first)]
    with app.state.sessionmaker() as s:
        ((wheel, seen),) = repo.claim_refreshes(s, 8)
        assert (wheel.id, seen) == (wid, first)
        repo.delete_refreshes(s, [wid])
        s.commit()
        repo.enqueue_refresh(s, wid)
        s.commit()
    ((again, later),) = _queue(app)
    assert again == wid and later >= first


def _no_ids(reasons):
    """Health reasons without the forecast row's id (a PostgreSQL sequence is not rolled
    back with a reference run's savepoint)."""
    return [
        r | {"data": {k: v for k, v in (r.get("data") or {}).items() if k != "forecast_id"}}
        for r in reasons or []
    ]


def _stored(app) -> tuple[dict, dict]:
    """Every forecast row's and health row's stored values (not their times, versions or
    the forecast row's id)."""
    from app.db.models import WheelHealth

    skip = {"id", "updated_at", "version", "created_at"}
    out = []
    for model in (WheelForecast, WheelHealth):
        with app.state.sessionmaker() as s:
            cols = [c.key for c in model.__table__.columns if c.key not in skip]
            out.append({
                r.wheel_id: {c: _no_ids(getattr(r, c)) if c == "reasons" else getattr(r, c)
                             for c in cols}
                for r in s.scalars(select(model)).all()
            })  # fmt: skip
    return out[0], out[1]


def test_the_batched_drain_stores_what_one_transaction_per_wheel_stores(
    deferred, client, auth, monkeypatch
):
    """Four queued wheels of one trainset drained in one transaction (DRAIN_BATCH 4) store
    the forecasts and health, value for value, that the drainer before stored with one
    transaction per wheel in the queue's order (each a plain refresh_forecast then
    refresh_health: a later wheel reads the earlier ones' new own fits)."""
    from app.db import repositories as repo
    from app.db.session import writing
    from app.services.health import refresh_health
    from tests.app.helpers import upload_order20

    app = deferred
    s = app.state.settings
    monkeypatch.setattr(fsvc, "drain_later", lambda bind, s: None)
    bind = app.state.sessionmaker.kw["bind"]  # the test's connection
    amps = {1: (8.0, 10.0, 12.5, 15.0), 2: (6.0, 7.0, 8.5, 10.5), 3: (9.0, 9.5, 11.0, 12.0),
            4: (7.0, 9.0, 10.0, 13.0)}  # fmt: skip
    day = 0
    for k in range(3):  # three profiles of each wheel, drained: stored own fits, a prior
        for axle, a in amps.items():
            day += 1
            upload_order20(client, auth, "CR400-0101", axle, 100_000.0 + 10_000.0 * k, a[k],
                           seed=10 * axle + k, day=day)  # fmt: skip
    assert fsvc._drain(bind, s, 1) == 4
    for axle in (3, 1, 4, 2):  # a fourth profile each: queued in this order
        day += 1
        upload_order20(client, auth, "CR400-0101", axle, 130_000.0, amps[axle][3],
                       seed=10 * axle + 3, day=day)  # fmt: skip
    queued = [wid for wid, _ in _queue(app)]
    assert len(queued) == 4
    before = _stored(app)

    outer = bind.begin_nested()  # the reference, rolled back after
    factory = sessionmaker(bind=bind)
    token = fsvc._in_deferred.set(True)
    try:
        for wid in queued:
            with factory() as session, writing(session):
                wheel = repo.wheel_for_write(session, wid)
                fsvc.refresh_forecast(session, wheel, s)
                refresh_health(session, wheel, s)
                repo.delete_refreshes(session, [wid])
                session.commit()
    finally:
        fsvc._in_deferred.reset(token)
    reference = _stored(app)
    outer.rollback()
    assert _stored(app) == before and len(_queue(app)) == 4

    assert fsvc._drain(bind, s, 4) == 4
    assert _count(app, ForecastRefresh) == 0
    fc, health = _stored(app)
    assert fc.keys() == reference[0].keys() == set(queued)
    for wid in queued:
        assert fc[wid] == reference[0][wid]
        assert fc[wid]["result"] != before[0][wid]["result"]  # refreshed: the fourth profile
        assert health[wid] == reference[1][wid]


def test_the_drainer_starts_from_the_uploads_own_analysis(deferred, client, auth, monkeypatch):
    """A deferred upload leaves the forecast start of its fresh analysis to this process's
    drainer, which then neither reads nor re-analyses the samples; the stored forecast is
    the one a drain that re-analyses them stores, value for value."""
    from collections import OrderedDict

    import wheelpoly_core.analysis as an

    app = deferred
    s = app.state.settings
    monkeypatch.setattr(fsvc, "drain_later", lambda bind, s: None)
    monkeypatch.setattr(fsvc, "_START_CACHE", OrderedDict())
    for i, (d, a) in enumerate(HISTORY):
        _upload(client, auth, d, a, seed=i, day=i + 1)
    assert len(fsvc._START_CACHE) == 3  # one per upload
    bind = app.state.sessionmaker.kw["bind"]
    real, calls = an.analyze_profile, []
    monkeypatch.setattr(an, "analyze_profile", lambda *a, **k: calls.append(k) or real(*a, **k))

    outer = bind.begin_nested()  # the reference: the cache emptied, rolled back after
    kept = fsvc._START_CACHE
    monkeypatch.setattr(fsvc, "_START_CACHE", OrderedDict())
    assert fsvc._drain(bind, s) == 1
    reference = _stored(app)
    outer.rollback()
    assert len(calls) == 1  # re-analysed, lean
    monkeypatch.setattr(fsvc, "_START_CACHE", kept)
    assert fsvc._drain(bind, s) == 1
    assert len(calls) == 1  # not again
    got = _stored(app)
    assert got == reference
    assert _count(app, WheelForecast) == 1


class _OneRound:
    """A stop event for :func:`fsvc.drain_until` run on the test's thread: its first wait
    (the queue found empty, or a failed drain) stops the loop and records the timeout."""

    def __init__(self):
        self.waits: list[float] = []

    def is_set(self) -> bool:
        return bool(self.waits)

    def wait(self, timeout=None) -> bool:
        self.waits.append(timeout)
        return True


def test_a_process_that_does_not_drain_leaves_the_queue_to_another(deferred, client, auth,
                                                                  monkeypatch):  # fmt: skip
    """``forecast_refresh_drain`` false: the upload queues its wheel and submits no drain;
    another process's :func:`drain_until` (``wheelpoly run-jobs``, whose own
    ``forecast_on_upload`` is the default true) refreshes it as deferred, then waits a poll."""
    app = deferred
    app.state.settings.forecast_refresh_drain = False
    drains: list = []
    monkeypatch.setattr(fsvc, "drain_later", lambda bind, s: drains.append(s))
    for i, (d, a) in enumerate(HISTORY):
        _upload(client, auth, d, a, seed=i, day=i + 1)
    assert drains == [] and _count(app, ForecastRefresh) == 1
    assert _count(app, WheelForecast) == 0
    other = app.state.settings.model_copy(
        update={"forecast_on_upload": True, "forecast_refresh_drain": True}
    )
    stop = _OneRound()
    bind = app.state.sessionmaker.kw["bind"]
    assert fsvc.drain_until(bind, other, stop, poll_s=0.125) == 1
    assert stop.waits == [0.125]  # the queue found empty: one poll's wait
    assert _count(app, ForecastRefresh) == 0 and _count(app, WheelForecast) == 1
    h = client.get(f"/api/v1/wheels/{WHEEL}/health", headers=auth("reader")).json()
    assert _reason(h, "forecast")["data"]["km_to_alarm"] is not None


def test_without_a_drainer_the_back_pressure_looks_at_the_queue(deferred, client, auth,
                                                                monkeypatch):  # fmt: skip
    """No drainer in this process: its look at the queue is at most
    ``forecast_refresh_look_s`` old. A lag that arises after the look is seen at the next
    look (the stated bound: the back-pressure starts at most that much later); then the
    upload refreshes in its own transaction and submits a drain of its own (the process
    meant to drain is behind, or was never started)."""
    app = deferred
    app.state.settings.forecast_refresh_drain = False
    drains: list = []
    monkeypatch.setattr(fsvc, "drain_later", lambda bind, s: drains.append(s))
    monkeypatch.setattr(fsvc, "_looked_at", [float("-inf")])
    _upload(client, auth, *HISTORY[0], seed=0, day=1)  # looked: empty; queued
    assert fsvc._looked_at[0] > float("-inf") and fsvc._oldest_pending[0] is None
    _lag_queue(app, 60.0)  # the other process's drainer falls behind
    _upload(client, auth, *HISTORY[1], seed=1, day=2)  # the look is fresh: still deferred
    assert _count(app, ForecastRefresh) == 1 and _count(app, WheelForecast) == 0
    fsvc._looked_at[0] -= app.state.settings.forecast_refresh_look_s  # a look-interval later
    assert drains == []  # (queued: the other process drains)
    _upload(client, auth, *HISTORY[2], seed=2, day=3)
    assert fsvc.refresh_lag_s() > 60.0  # the look that started the back-pressure
    assert _count(app, ForecastRefresh) == 0 and _count(app, WheelForecast) == 1
    # the drainer meant for the queue is behind or gone: this process drains too, after
    # the commit, so wheels queued before the lag do not stay stale
    assert len(drains) == 1
    with app.state.sessionmaker() as s:  # the next upload's look: the queue is empty again
        assert not fsvc._lagging(s, app.state.settings)
    assert fsvc.refresh_lag_s() == 0.0


def test_a_failed_drain_waits_before_it_tries_again(tmp_path, settings, monkeypatch, caplog):
    """A drain that cannot reach its database is logged, and :func:`drain_until` waits
    :data:`fsvc.DRAIN_RETRY_S` (not a poll) before the next try: no busy loop of errors."""
    from sqlalchemy import create_engine

    bad = create_engine(f"sqlite:///{tmp_path}/missing/dir/x.db")
    stop = _OneRound()
    before = fsvc._drain_failures[0]
    with caplog.at_level("ERROR", logger=fsvc.log.name):
        assert fsvc.drain_until(bad, settings, stop, poll_s=0.125) == 0
    assert stop.waits == [fsvc.DRAIN_RETRY_S] and fsvc._drain_failures[0] == before + 1
    assert "deferred forecast refresh failed" in caplog.text
    bad.dispose()
