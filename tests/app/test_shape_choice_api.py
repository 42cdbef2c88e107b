"""``POST/GET /api/v1/fleet/shape-choice``: the fleet's choice of growth shapes on its own
backtest — the comparison equals the trainset backtest's figures, the choice follows the rule,
is stored only when adopted and applies (``WHEELPOLY_FORECAST_SHAPES=auto``) to the next
upload's forecast; roles and problem+json errors."""

from __future__ import annotations

import numpy as np
import pytest

from tests.app.helpers import upload_order20

TS = "CR400-0101"
MILES = (0.0, 10_000.0, 20_000.0, 30_000.0, 40_000.0)
# three wheels of order 20 growing through the 30 dB alarm (≈ 44.7 µm) between the 4th and
# 5th profile: the first three are below it, so every wheel is scored with keep_first=3
AMPS = {1: (8.0, 12.0, 18.0, 27.0, 46.0), 2: (9.0, 12.5, 17.0, 24.0, 50.0),
        3: (7.0, 11.0, 17.5, 28.0, 60.0)}  # fmt: skip
BASE_KM = 300_000.0


def _upload(client, auth, axle, mileage_km, amp, seed, day):
    upload_order20(client, auth, TS, axle, BASE_KM + mileage_km, amp, seed, day)


@pytest.fixture
def fleet(app, client, auth, monkeypatch):
    from app.services import forecasts

    app.state.settings.forecast_on_upload = False
    monkeypatch.setattr(forecasts, "growth_rates", lambda config, r: (np.full(40, 0.1), None))
    for axle, amps in AMPS.items():
        for i, (d, a) in enumerate(zip(MILES, amps, strict=True)):
            _upload(client, auth, axle, d, a, seed=10 * axle + i, day=5 * axle + i)


def _post(client, auth, role="planner", **params):
    return client.post("/api/v1/fleet/shape-choice", params=params, headers=auth(role))


def _get(client, auth, role="reader"):
    return client.get("/api/v1/fleet/shape-choice", headers=auth(role))


def test_comparison_matches_the_backtest_and_the_choice_is_adopted(app, client, auth, fleet):
    from wheelpoly_core.prognosis.model_choice import SHAPES
    from wheelpoly_core.prognosis.shape_choice import choose_shape_set

    assert app.state.settings.forecast_shapes == "auto"  # the default
    before = _get(client, auth).json()
    assert before["latest"] is None and before["effective_shapes"] == list(SHAPES)
    assert before["source"] == "default (no choice stored)"
    # the trainset backtest with the same split: every wheel crosses, so its histories are
    # the choice's (cut after the crossing profile, which the truth does not look past)
    bt = client.get("/api/v1/fleet/backtest", params={"trainset": TS, "keep_first": 3},
                    headers=auth("planner")).json()  # fmt: skip
    r = _post(client, auth, min_scored=3)
    assert r.status_code == 201, r.text
    doc = r.json()
    assert doc["n_histories"] == 3 and doc["split"] == {"keep_first": 3}
    rows = doc["choice"]["comparison"]
    assert [r["shapes"] for r in rows] == [list(SHAPES), *([s] for s in SHAPES)]
    assert all(r["n_scored"] == 3 for r in rows)
    product = bt["forecasters"]["wheelpoly"]
    assert rows[0]["median_abs_error_km"] == pytest.approx(product["median_abs_error_km"])
    assert rows[0]["coverage"] == product["coverage"]
    # the rule applied to the same rows (its own tests are in tests/core)
    want = choose_shape_set(rows, min_scored=3, min_coverage=0.7)  # 10–90 % band: 80 − 10
    assert doc["choice"]["rule"] == {"min_scored": 3, "min_coverage": 0.7, "max_late": 0.1}
    assert doc["choice"]["shapes"] == list(want.shapes) and doc["adopted"] and doc["applies"]
    after = _get(client, auth).json()
    assert after["latest"]["shapes"] == list(want.shapes) == after["effective_shapes"]
    assert after["source"] == "stored choice"
    assert after["latest"]["evidence"]["comparison"] == rows
    # the next upload's refresh weighs the chosen shapes only
    app.state.settings.forecast_on_upload = True
    _upload(client, auth, 4, 0.0, 8.0, seed=90, day=40)
    _upload(client, auth, 4, 10_000.0, 12.0, seed=91, day=41)
    _upload(client, auth, 4, 20_000.0, 17.0, seed=92, day=42)
    fc = client.get(f"/api/v1/wheels/{TS}.1.4.L/forecast", headers=auth("reader")).json()
    assert set(fc["shapes"]["weights"]) <= set(want.shapes)
    # and so does the trainset backtest (it forecasts as the product does)
    bt2 = client.get("/api/v1/fleet/backtest", params={"trainset": TS, "keep_first": 3},
                     headers=auth("planner")).json()  # fmt: skip
    assert bt2["shapes"] == list(want.shapes)


def test_compare_only_and_too_little_evidence_store_nothing(app, client, auth, fleet):
    r = _post(client, auth, min_scored=3, adopt="false")
    assert r.status_code == 200 and r.json()["adopted"] is False
    assert _get(client, auth).json()["latest"] is None
    r = _post(client, auth)  # the default bar: 10 wheels; this fleet has 3
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["adopted"] is False and doc["choice"]["chosen"] is False
    assert "no shape set was scored on 10 or more wheels" in doc["choice"]["reason"]
    assert _get(client, auth).json()["latest"] is None


def test_a_fixed_setting_is_not_overridden(app, client, auth, fleet):
    app.state.settings.forecast_shapes = "physics,recent"
    r = _post(client, auth, min_scored=3)
    assert r.status_code == 201 and r.json()["adopted"] and not r.json()["applies"]
    now = _get(client, auth).json()
    assert now["source"] == "setting" and now["effective_shapes"] == ["physics", "recent"]


def test_roles_and_problems(app, client, auth, fleet):
    assert _post(client, auth, role="uploader").status_code == 403
    assert _post(client, auth, role="reader").status_code == 403
    assert _get(client, auth, role="reader").status_code == 200
    r = _post(client, auth, keep_first=3, hide_last=1)
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem")
    assert "at most one" in r.json()["detail"]
    for bad in ({"max_histories": 0}, {"min_scored": 0}, {"horizon_km": "nan"},
                {"keep_first": 1}):  # fmt: skip
        assert _post(client, auth, **bad).status_code == 422, bad
    r = _post(client, auth, keep_first=6)  # nothing hidden: the histories have 5 profiles
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "histories"


def test_no_history_reaching_the_alarm_is_a_422(app, client, auth, monkeypatch):
    from app.services import forecasts

    app.state.settings.forecast_on_upload = False
    monkeypatch.setattr(forecasts, "growth_rates", lambda config, r: (np.full(40, 0.1), None))
    for i, (d, a) in enumerate(zip(MILES[:3], (8.0, 9.0, 10.0), strict=True)):
        _upload(client, auth, 1, d, a, seed=i, day=i)
    r = _post(client, auth)
    assert r.status_code == 422
    body = r.json()
    assert "reaches the 30 dB alarm" in body["detail"] and body["errors"][0]["field"] == "histories"


def test_a_stored_choice_with_an_unknown_shape_falls_back_to_all(app, client, auth):
    """A row written by another version (a shape this one does not know) must not break
    the forecasts: every shape is weighed, the row stays for the audit trail."""
    from app.db import repositories as repo
    from app.services.shape_choice import candidate_shapes
    from wheelpoly_core.prognosis.model_choice import SHAPES

    with app.state.sessionmaker() as s:
        repo.add_shape_choice(s, shapes="recent,sawtooth", chosen=True, meets_targets=True,
                              reason="by hand", n_histories=1, n_scored=1, evidence={})  # fmt: skip
        s.commit()
        assert candidate_shapes(s, app.state.settings) == "all"
    assert _get(client, auth).json()["effective_shapes"] == list(SHAPES)


def test_the_background_chooser_runs_when_due_and_stores_like_the_post(app, client, auth, fleet):
    """``ShapeChooser.run_once``: with ``auto`` and no choice younger than the interval it
    makes the POST's choice (the same rows, no key) and stores it; right after, it is not due;
    a fixed setting is never re-chosen; a choice older than the interval is due again."""
    from datetime import timedelta

    from app.db import repositories as repo
    from app.services.shape_choice import ShapeChooser

    s = app.state.settings
    s.shape_choice_interval_s, s.shape_choice_min_scored = 3600.0, 3
    chooser = ShapeChooser(app.state.sessionmaker, s)
    doc = chooser.run_once()
    assert doc is not None and doc["adopted"] and doc["automatic"] is True
    manual = _post(client, auth, adopt="false").json()  # the same comparison, min_scored 3
    assert doc["choice"] == manual["choice"]
    with app.state.sessionmaker() as session:
        rows = repo.list_shape_choices(session)
        assert len(rows) == 1 and rows[0].created_by_key_id is None
        assert not chooser.due(session)
        rows[0].created_at -= timedelta(seconds=3601)  # an hour and a second old
        session.commit()
        assert chooser.due(session)
        s.forecast_shapes = "all"
        assert not chooser.due(session) and chooser.run_once() is None


def test_the_background_chooser_with_nothing_to_choose_on_stores_nothing(app):
    from app.db import repositories as repo
    from app.services.shape_choice import ShapeChooser

    chooser = ShapeChooser(app.state.sessionmaker, app.state.settings)
    assert chooser.run_once() is None  # no wheel at all: the 422 is logged, not raised
    with app.state.sessionmaker() as session:
        assert repo.latest_shape_choice(session) is None


def test_periodic_task_runs_on_its_interval_and_survives_a_failure(caplog):
    """``PeriodicTask._run`` with a fake wait: the first wait is ``first_s``, then the
    interval; a failing run is logged and the next one still runs; an interval ≤ 0 never
    starts a thread."""
    import logging

    from app.core.periodic import PeriodicTask

    calls, waits = [], []

    class Task(PeriodicTask):
        failure = "task failed"

        def interval_s(self):
            return 60.0

        def first_s(self):
            return 5.0

        def run_once(self):
            calls.append(len(waits))
            if len(calls) == 1:
                raise RuntimeError("boom")

    def wait(delay):
        waits.append(delay)
        return len(waits) > 3  # stop at the fourth wait

    with caplog.at_level(logging.ERROR):
        Task(logging.getLogger("t"))._run(wait)
    assert waits == [5.0, 60.0, 60.0, 60.0] and calls == [1, 2, 3]
    assert "task failed" in caplog.text

    class Off(Task):
        def interval_s(self):
            return 0.0

    off = Off()
    off.start()
    assert off._thread is None
