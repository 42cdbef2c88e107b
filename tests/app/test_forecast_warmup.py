"""The forecast caches warmed at start-up (issue 17, "uploads at speed"; app.services.
forecast_warmup): a fresh worker's first upload built the growth table (≈ 1.4 s) and each new
radius its rates (≈ 3.5 ms); with the warm-up the start-up builds the table and a thread the
rates of the fleet's recent radii, the same numbers an upload would have computed."""

from __future__ import annotations

import numpy as np
import pytest

from app.services import forecast_warmup as fw
from app.services import forecasts
from tests.app.helpers import form, profile_csv


def test_radius_keys_are_the_0p1_mm_keys_and_the_wear_steps_below():
    # hand-computed: 0.43004 → 0.4300, 0.42999 → 0.4300 (same key), 0.45551 → 0.4555
    keys = fw.radius_keys([0.43004, 0.42999, 0.45551, None, 0.1, 0.9], wear_steps=2)
    assert keys == [0.4555, 0.4554, 0.4553, 0.43, 0.4299, 0.4298]
    assert fw.radius_keys([0.43], wear_steps=0) == [0.43]
    assert fw.radius_keys([]) == []


def _upload(client, auth, axle: int, radius_m: float) -> float:
    r = client.post(
        "/api/v1/profiles",
        files={"file": ("p.csv", profile_csv(20, 10.0, radius_m=radius_m, seed=axle))},
        data=form(axle=axle, mileage_km=12_000.0 + axle), headers=auth("uploader"),
    )  # fmt: skip
    assert r.status_code == 201, r.text
    return r.json()["radius_m"]


def test_the_warmer_computes_the_recent_radii_an_upload_would_compute(app, client, auth):
    radii = [_upload(client, auth, axle, r) for axle, r in ((1, 0.4321), (2, 0.4555))]
    s = app.state.settings
    config = forecasts.upload_config(s)
    forecasts._rates.cache_clear()  # a restarted process: the table stays, the rates go
    warmer = fw.warm_up(app.state.sessionmaker, s)
    assert warmer is not None
    warmer._thread.join(60)
    expected = fw.radius_keys(radii)
    assert len(expected) == 6 and warmer.keys == expected and warmer.done == 6
    before = forecasts._rates.cache_info()
    # those and the default radius, at which the start-up built the table
    assert before.currsize == len(set(expected) | {round(s.default_radius_m, 4)}) == 7
    for r in radii:  # an upload of these wheels: cache hits, no computation
        g, _ = forecasts.growth_rates(config, r)
        fresh = forecasts._rates.__wrapped__(config, round(r, 4))[0]
        np.testing.assert_array_equal(g, fresh)  # the numbers the upload computed before
    after = forecasts._rates.cache_info()
    assert after.misses == before.misses and after.hits == before.hits + 2


def test_the_warm_up_is_off_with_its_setting_or_without_a_refresh(app, settings):
    for update in ({"forecast_warm_up": False}, {"forecast_on_upload": False}):
        s = settings.model_copy(update=update)
        assert not fw.enabled(s)
        assert fw.warm_up(app.state.sessionmaker, s) is None
    assert fw.enabled(settings.model_copy(update={"forecast_on_upload": "deferred"}))


@pytest.mark.parametrize("on", [True, False])
def test_the_service_start_up_warms_only_when_asked(settings, on):
    from fastapi.testclient import TestClient

    from app.main import create_app

    application = create_app(settings.model_copy(update={"forecast_warm_up": on}))
    try:
        with TestClient(application):
            warmer = application.state.rate_warmer
            assert (warmer is not None) is on
            if on:  # the table is built before the first request
                assert forecasts._source.cache_info().currsize >= 1
    finally:
        application.state.engine.dispose()


def test_a_failing_warm_up_does_not_stop_the_start_up(app, settings, monkeypatch, caplog):
    """The warm-up only saves the first uploads work: when its query fails (e.g. the database
    refuses it), the process starts and the uploads compute what they need, as before."""

    def refuse(*a, **k):
        raise RuntimeError("database refused the radius query")

    monkeypatch.setattr(fw, "recent_radius_keys", refuse)
    with caplog.at_level("WARNING", logger="wheelpoly"):
        assert fw.warm_up(app.state.sessionmaker, settings) is None
    assert "forecast warm-up skipped: RuntimeError: database refused" in caplog.text
