"""A 64-wheel fleet for the forecast-job tests, written straight into the database.

Two wheels' histories go through the real ingestion (3 profiles each: one growing order 20,
one quiet); their rows are copied to the other 62 positions of trainset ``CR400-0101``
(8 cars × 4 axles × 2 sides) with fresh content hashes, so loading takes well under a second.
"""

from __future__ import annotations

import hashlib
from datetime import UTC, datetime

from sqlalchemy import select

from app.db.models import Profile, Wheel

TRAINSET = "CR400-0101"
GROWING = ((0.0, 8.0), (10_000.0, 10.0), (20_000.0, 12.5))
QUIET = ((0.0, 4.0), (10_000.0, 4.1), (20_000.0, 4.2))


def load_fleet(factory, settings) -> list[str]:
    """Create the 64 wheels; returns their keys (car, axle, side order)."""
    from app.services.ingest import UploadMeta, ingest_profile
    from tests.app.helpers import profile_csv

    s = settings.model_copy(update={"forecast_on_upload": False})
    templates = {}
    for side, hist in (("L", GROWING), ("R", QUIET)):
        for i, (d, a) in enumerate(hist):
            with factory() as session:
                meta = UploadMeta(
                    TRAINSET, 1, 1, side, datetime(2026, 11, 1 + i, 8, tzinfo=UTC), 100_000.0 + d
                )
                ingest_profile(session, s, data=profile_csv(20, a, seed=10 * i + 1), meta=meta)
        templates[side] = f"{TRAINSET}/1/1/{side}"
    keys = []
    with factory() as session:
        src = {
            side: list(
                session.scalars(
                    select(Profile).join(Wheel).where(Wheel.key == key).order_by(Profile.mileage_km)
                )
            )
            for side, key in templates.items()
        }
        for side in src:
            for p in src[side]:
                _ = p.samples, p.order_amplitudes_um  # load the deferred columns before copying
        for car in range(1, 9):
            for axle in range(1, 5):
                for side in ("L", "R"):
                    key = f"{TRAINSET}/{car}/{axle}/{side}"
                    keys.append(key)
                    if key in templates.values():
                        continue
                    w = Wheel(key=key, trainset=TRAINSET, car=car, axle=axle, side=side)
                    session.add(w)
                    session.flush()
                    for p in src[side]:
                        h = hashlib.sha256(f"{key}/{p.id}".encode()).hexdigest()
                        session.add(
                            Profile(
                                wheel_id=w.id, measured_at=p.measured_at, mileage_km=p.mileage_km,
                                source_format=p.source_format, spacing_mm=p.spacing_mm,
                                n_samples=p.n_samples, radius_m=p.radius_m, content_hash=h,
                                samples=p.samples, samples_uri=p.samples_uri,
                                analysis=p.analysis, verdicts=p.verdicts,
                                order_amplitudes_um=p.order_amplitudes_um,
                                band_max_level_db=p.band_max_level_db,
                                band_max_order=p.band_max_order, oor_mm=p.oor_mm,
                            )
                        )  # fmt: skip
        session.commit()
    return keys
