"""Forecasts in the service: a wheel's inputs from the database, the calibration against its
fleet, the forecast itself (pure, runs anywhere), and the latest forecast per wheel.

Flow (docs/decisions/forecast_jobs.md):

- :func:`load_inputs` reads what a forecast of a wheel needs (its profiles since the latest
  re-profiling: mileages and band-order amplitudes from the profiles' stored order
  amplitudes (``order_amplitudes_um``; the analysis JSON, cached per profile, only where
  that column is NULL), and the latest profile's analysis for the starting spectrum — the
  upload's fresh one, else re-analysed from its stored samples) into a picklable
  :class:`WheelInputs` — no session or ORM object leaves this module's callers;
- :func:`own_fit` fits the wheel's growth multiplier (``prognosis.calibration.fit_wheel``, ≥ 3
  profiles), :func:`fleet_prior_for` pools the stored own fits of the wheel's trainset
  (``prognosis.calibration.fleet_prior``, DerSimonian–Laird) and :func:`calibration_for` pools them
  (empirical Bayes, ``prognosis.calibration.calibrate``);
- :func:`compute` runs ``prognosis.forecast.forecast_profile`` on plain data (a Dask worker can);
- :func:`store_latest` keeps one ``wheel_forecast`` row per wheel (the health reads it);
- :func:`refresh_forecast` does all of it for one wheel inside an upload's transaction.

The growth source is the screening model at the forecast speed (one H(f) table per speed
configuration, built once per process and cached; rates cached per wheel radius). When the
FASTSIM wear linearisation fails in this build, the screening tests' given wear derivatives are
used and every forecast says so in its ``notes``.
"""

from __future__ import annotations

import contextvars
import dataclasses
import functools
import logging
import math
import threading
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from itertools import chain
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, load_only

from app.core.config import Settings
from app.db import order_amplitudes
from app.db import repositories as repo
from app.db.base import utcnow
from app.db.models import Profile, Wheel, WheelForecast
from app.db.sample_files import store_for

__all__ = [
    "FLEET_SAMPLE_WHEELS",
    "GrowthConfig",
    "WheelInputs",
    "calibration_for",
    "compute",
    "fleet_pool",
    "fleet_prior_for",
    "fleet_records",
    "fleet_sample",
    "growth_rates",
    "limits_of",
    "load_inputs",
    "own_fit",
    "own_fit_doc",
    "own_records",
    "records_of",
    "records_without",
    "refresh_forecast",
    "shape_plan_for",
    "store_latest",
    "store_latest_many",
    "stored_fleet",
    "summary",
]

log = logging.getLogger("wheelpoly.forecasts")
N_ORDERS = 40
#: Trajectory points of the service's forecasts (5 000 km steps over the default horizon;
#: crossings are refined to 1 m either way). The predicted profiles on this grid dominate a
#: forecast's cost: 41 points instead of the core default 101 make it about 3x cheaper.
TRAJECTORY_POINTS = 41


@dataclass(frozen=True)
class GrowthConfig:
    """Operating profile of a forecast: one speed [km/h] or ``((speed_kmh, share), ...)``."""

    speed_kmh: float | None = None
    speed_distribution: tuple[tuple[float, float], ...] | None = None

    @property
    def max_speed_kmh(self) -> float:
        if self.speed_distribution:
            return max(v for v, _ in self.speed_distribution)
        return float(self.speed_kmh)

    def to_dict(self) -> dict[str, Any]:
        return {
            "speed_kmh": self.speed_kmh,
            "speed_distribution": None
            if self.speed_distribution is None
            else [{"speed_kmh": v, "share": w} for v, w in self.speed_distribution],
        }


_lock = threading.Lock()
#: "not read by the caller" (the default of the arguments a caller may pass already read)
_UNREAD = object()


@functools.lru_cache(maxsize=8)
def _source(config: GrowthConfig):
    """(growth source, note) of *config*: the screening model, its table built now."""
    from wheelpoly_core import prognosis as fc
    from wheelpoly_core.wear import screening as scr

    kw = (
        {"speed_kmh": config.speed_kmh}
        if config.speed_distribution is None
        else {"speed_distribution": [tuple(b) for b in config.speed_distribution]}
    )
    probe = np.arange(1, N_ORDERS + 1)
    try:
        src = fc.screening_growth(**kw)
        src(probe, 0.43)
        return src, None
    except Exception as exc:  # the FASTSIM linearisation of this build failed
        note = (
            "growth source: screening model with given wear derivatives (the FASTSIM "
            f"linearisation failed in this build: {type(exc).__name__})"
        )
        wear = scr.WearLinearisation(
            wear_m=1e-12, d_wear_d_load=1e-16, d_wear_d_creepage_x=0.0,
            d_wear_d_creepage_y=0.0, semi_axis_a_m=6e-3, load_n=6e4,
        )  # fmt: skip
        src = fc.screening_growth(**kw, wear=wear)
        src(probe, 0.43)
        return src, note


@functools.lru_cache(maxsize=4096)
def _rates(config: GrowthConfig, radius_key: float) -> tuple[np.ndarray, str | None]:
    src, note = _source(config)
    g = np.asarray(src(np.arange(1, N_ORDERS + 1), radius_key), dtype=float)
    g.setflags(write=False)
    return g, note


def growth_rates(config: GrowthConfig, radius_m: float) -> tuple[np.ndarray, str | None]:
    """Growth rates [dB per 1 000 km] at multiplier 1 of orders 1 … 40 for a wheel of
    *radius_m* (rounded to 0.1 mm for the cache), and the source's note (or None)."""
    with _lock:  # the table build is not re-entrant; a cached call is microseconds
        return _rates(config, round(float(radius_m), 4))


def limits_of(s: Settings):
    """:class:`wheelpoly_core.prognosis.forecast.Limits` from the service settings."""
    from wheelpoly_core.prognosis.limits import Limits

    return Limits(
        band=(s.order_band_low, s.order_band_high),
        order_level_watch_db=s.order_level_watch_db,
        order_level_alarm_db=s.order_level_alarm_db,
        axlebox_rms_watch_g=s.axlebox_rms_watch_g,
        axlebox_rms_alarm_g=s.axlebox_rms_alarm_g,
        en15313_speed_kmh=s.en15313_speed_kmh,
    )


@dataclass(frozen=True)
class WheelInputs:
    """What a forecast of one wheel needs, as plain data (picklable).

    ``mileage_km`` since the re-profiling (increasing), ``band_amplitude_um`` (K, J) of the
    band orders, ``measured`` the band maximum of each profile (for figures), ``start`` the
    latest profile's :class:`~wheelpoly_core.prognosis.forecast.StartProfile` (None with
    ``error`` when it cannot start a forecast).
    """

    wheel_id: int
    key: str
    trainset: str
    car: int
    axle: int
    side: str
    radius_m: float
    profile_id: int | None
    mileage_km: tuple[float, ...]
    band_amplitude_um: np.ndarray
    measured: tuple[dict[str, Any], ...]
    start: Any = None
    start_date: str | None = None
    error: str | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
    analysis: Any = None  # the latest ProfileAnalysis (full mode: starts the wear loop)
    #: bulk loads: where the latest profile's samples are (the worker analyses them)
    start_ref: Any = None


def _band_amplitudes(analysis: dict, band: tuple[int, int]) -> np.ndarray | None:
    amp = {int(o["order"]): o.get("amplitude_um") for o in analysis.get("orders") or []}
    row = [amp.get(n) for n in range(band[0], band[1] + 1)]
    if any(a is None or not math.isfinite(a) for a in row):
        return None
    return np.asarray(row, dtype=float)


#: The profile columns a forecast reads (the verdicts and device metadata JSON are not
#: parsed; the samples are loaded only when the latest profile must be re-analysed; the
#: band amplitudes come from ``order_amplitudes_um``, the analysis JSON only where it is NULL).
_PROFILE_COLUMNS = (
    load_only(
        Profile.id, Profile.wheel_id, Profile.measured_at, Profile.mileage_km, Profile.radius_m,
        Profile.spacing_mm, Profile.content_hash, Profile.samples_uri, Profile.band_max_level_db,
        Profile.band_max_order, Profile.oor_mm, Profile.order_amplitudes_um,
    ),
)  # fmt: skip

#: Band-order amplitudes of stored profiles whose ``order_amplitudes_um`` is NULL (written by
#: an older release) by (profile id, content hash, band): a profile's analysis is written once
#: with its samples and never updated, so this process-level cache spares parsing such a
#: profile's analysis JSON on each refresh of its wheel.
_BAND_CACHE: OrderedDict[tuple, np.ndarray | None] = OrderedDict()
_BAND_CACHE_SIZE = 65_536
_band_lock = threading.Lock()
_UNLOADED = object()


def _cached_band_amplitudes(
    session: Session, profiles: list[Profile], band: tuple[int, int]
) -> dict[int, np.ndarray | None]:
    """Profile id → band amplitudes [µm] (None when an order is missing): from the profile's
    ``order_amplitudes_um`` column (loaded with the profile, else one query of that column for
    the profiles that did not load it); where the column is NULL, from the cache, an analysis
    already loaded in the session, or one query of the missing analyses (parsed)."""
    out: dict[int, np.ndarray | None] = {}
    use_column = 1 <= band[0] <= band[1]  # (settings ensure it; else only the JSON can say)
    blobs = {p.id: p.__dict__.get("order_amplitudes_um", _UNLOADED) for p in profiles}
    if use_column:
        if unloaded := [pid for pid, b in blobs.items() if b is _UNLOADED]:
            blobs |= repo.order_amplitudes_of_profiles(session, unloaded)
    rest: list[Profile] = []
    for p in profiles:
        b = blobs.get(p.id)
        if use_column and b is not None and b is not _UNLOADED:
            out[p.id] = order_amplitudes.band(b, band)
        else:
            rest.append(p)
    out |= _json_band_amplitudes(session, rest, band, lambda p: p.__dict__.get("analysis"))
    return out


def _row_band_amplitudes(session: Session, rows, band: tuple[int, int]) -> dict:
    """:func:`_cached_band_amplitudes` of plain profile rows
    (``repo.input_rows_of_wheels``: their ``order_amplitudes_um`` read with them)."""
    out: dict[int, np.ndarray | None] = {}
    rest = []
    if 1 <= band[0] <= band[1]:
        for r in rows:
            if (b := r.order_amplitudes_um) is not None:
                out[r.id] = order_amplitudes.band(b, band)
            else:
                rest.append(r)
    else:
        rest = list(rows)
    out |= _json_band_amplitudes(session, rest, band, lambda r: None)
    return out


def _json_band_amplitudes(session: Session, rest, band: tuple[int, int], loaded) -> dict:
    """Profile id → band amplitudes of the profiles *rest* (``id``, ``content_hash``) read
    from their analysis JSON: from the cache, the analysis *loaded(p)* already holds (None:
    none), or one query of the missing analyses per ``_ANALYSES_CHUNK`` (parsed)."""
    out: dict[int, np.ndarray | None] = {}
    missing: dict[int, tuple] = {}
    with _band_lock:
        for p in rest:
            key = (p.id, p.content_hash, band)
            if key in _BAND_CACHE:
                _BAND_CACHE.move_to_end(key)
                out[p.id] = _BAND_CACHE[key]
            elif (a := loaded(p)) is not None:  # loaded (e.g. the upload's)
                out[p.id] = _band_amplitudes(a, band)
                _remember(key, out[p.id])
            else:
                missing[p.id] = key
    ids = sorted(missing)
    for i in range(0, len(ids), _ANALYSES_CHUNK):  # each chunk's parsed JSON dropped at once
        rows = repo.analyses_of_profiles(session, ids[i : i + _ANALYSES_CHUNK])
        with _band_lock:
            for pid, a in rows:
                out[pid] = _band_amplitudes(a or {}, band)
                _remember(missing[pid], out[pid])
        del rows
    return out


#: Stored analyses parsed at a time for their band amplitudes (≈ 20 kB of objects each: a
#: fleet job at 64 000 wheels parsed 448 000 at once and its coordinator passed 13 GB).
_ANALYSES_CHUNK = 500


def _remember(key: tuple, amp: np.ndarray | None) -> None:
    if amp is not None:
        amp.setflags(write=False)
    _BAND_CACHE[key] = amp
    if len(_BAND_CACHE) > _BAND_CACHE_SIZE:
        _BAND_CACHE.popitem(last=False)


#: The forecast start (``trajectory.StartProfile``) of a just-uploaded profile, from the
#: upload's own analysis, by (profile id, content hash, radius, spacing): a deferred upload
#: leaves it here so that this process's drainer does not read and re-analyse the samples
#: the upload has just analysed (the in-transaction refresh starts from that same analysis).
#: Small (≈ 70 kB per entry): it only has to outlive the queue's lag.
_START_CACHE: OrderedDict[tuple, Any] = OrderedDict()
_START_CACHE_SIZE = 256


def _start_key(p: Profile) -> tuple:
    return (p.id, p.content_hash, float(p.radius_m), float(p.spacing_mm))


def _remember_start(latest: Profile, analysis: Any) -> None:
    """Keep the forecast start of the upload's fresh *analysis* of *latest* (no-op when it
    cannot start a forecast: the drainer's re-analysis then says why)."""
    from wheelpoly_core.prognosis.trajectory import start_profile

    try:
        start = start_profile(analysis)
    except Exception:
        return
    for a in (start.order, start.amplitude_um, start.level_db, start.track_spectra):
        a.setflags(write=False)  # shared by a later refresh: read-only
    with _band_lock:
        _START_CACHE[_start_key(latest)] = start
        _START_CACHE.move_to_end(_start_key(latest))
        while len(_START_CACHE) > _START_CACHE_SIZE:
            _START_CACHE.popitem(last=False)


def _cached_start(p: Profile) -> Any:
    with _band_lock:
        return _START_CACHE.get(_start_key(p))


def _forecast_row(session: Session, wheel_id: int) -> WheelForecast | None:
    """The wheel's stored forecast row without parsing its result document (not read here:
    it is replaced or deleted)."""
    return repo.forecast_row(session, wheel_id)


def _history(
    wheel: Wheel, profiles: list[Profile], since: float | None, amps: dict, s: Settings
) -> tuple[WheelInputs, Profile | None]:
    """The wheel's :class:`WheelInputs` without its start (and the profile that starts it)
    from its active profiles since the re-profiling at *since* (by mileage, then time) and
    their band amplitudes."""
    band = (s.order_band_low, s.order_band_high)
    by_mileage: dict[float, tuple[Profile, np.ndarray]] = {}
    for p in profiles:  # ordered by mileage, then time: the later of equal mileages wins
        amp = amps.get(p.id)
        if amp is None:
            continue
        d = p.mileage_km - since if since is not None else p.mileage_km
        by_mileage[round(float(d), 6)] = (p, amp)
    items = sorted(by_mileage.items())
    base = dict(
        wheel_id=wheel.id, key=wheel.key, trainset=wheel.trainset, car=wheel.car,
        axle=wheel.axle, side=wheel.side,
    )  # fmt: skip
    if not items:
        return WheelInputs(
            **base, radius_m=wheel.nominal_radius_m or s.default_radius_m, profile_id=None,
            mileage_km=(), band_amplitude_um=np.zeros((0, band[1] - band[0] + 1)),
            measured=(), error="no profile since the latest re-profiling",
        ), None  # fmt: skip
    measured = tuple(
        {
            "mileage_km": d,
            "band_max_db": p.band_max_level_db,
            "band_max_order": p.band_max_order,
            "oor_mm": p.oor_mm,
            "measured_at": p.measured_at.isoformat(),
            "profile_id": p.id,
        }
        for d, (p, _) in items
    )
    last = items[-1][1][0]
    inputs = WheelInputs(
        **base,
        radius_m=float(last.radius_m),
        profile_id=last.id,
        mileage_km=tuple(d for d, _ in items),
        band_amplitude_um=np.array([a for _, (_, a) in items]),
        measured=measured,
        start_date=last.measured_at.isoformat(),
    )
    return inputs, last


def load_inputs(
    session: Session,
    wheel: Wheel,
    s: Settings,
    *,
    latest: Profile | None = None,
    latest_analysis: Any = None,
    keep_analysis: bool = False,
    since_km: Any = _UNREAD,
) -> WheelInputs:
    """The :class:`WheelInputs` of *wheel* (its profiles since the latest re-profiling).

    *latest_analysis* is the ``ProfileAnalysis`` the upload of *latest* has just computed
    from the same samples: when *latest* starts the forecast it is used instead of
    re-analysing the stored samples (the upload-time refresh's largest fixed cost).
    *since_km*: the mileage of the wheel's latest re-profiling (None: never re-profiled)
    when the caller has read it in the same transaction (the upload's mileage check has).
    """
    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.prognosis.trajectory import start_profile

    band = (s.order_band_low, s.order_band_high)
    if since_km is _UNREAD:
        rp = repo.last_reprofiling(session, wheel.id)
        since = None if rp is None else rp.mileage_km
    else:
        since = since_km
    # plain rows of the columns read (as the bulk load reads them), not ORM objects
    rows = repo.input_rows_of_wheel(session, wheel.id, since_mileage_km=since)
    amps = _row_band_amplitudes(session, rows, band)
    inputs, last = _history(wheel, rows, since, amps, s)
    if last is None:
        return inputs
    fresh = None
    if latest is not None and latest.id == last.id:
        last, fresh = latest, latest_analysis
    radius = float(last.radius_m)
    start, error = None, None
    try:
        analysis = fresh
        drained = fresh is None and not keep_analysis and _in_deferred.get()
        start = _cached_start(last) if drained else None  # the upload's, left for its drain
        if start is None and analysis is None:  # the start reads neither the flats nor the
            lean = {} if keep_analysis else {"third_octave": False, "flats": False}  # bands
            stored = (
                last if isinstance(last, Profile) else repo.profile_for_samples(session, last.id)
            )
            samples = repo.profile_samples(stored, store_for(s))
            analysis = analyze_profile(samples, radius_m=radius, **lean)
        if start is None:
            start = start_profile(analysis)
    except Exception as exc:  # e.g. a partial revolution cannot start a forecast
        error = f"the latest profile cannot start a forecast: {exc}"
    return dataclasses.replace(
        inputs,
        start=start,
        error=error,
        analysis=analysis if (keep_analysis and start is not None) else None,
    )


def load_inputs_bulk(session: Session, wheels: list[Wheel], s: Settings) -> dict[int, WheelInputs]:
    """The :class:`WheelInputs` of many wheels with a fixed number of queries per 2 000
    wheels (re-profilings, profiles, the band amplitudes not cached, the in-row samples of
    old latest profiles), **without** re-analysing anything: each starts from a
    :class:`StartRef` to its latest profile's samples, analysed where the forecast runs
    (:func:`resolve_start`, on the worker). Read :data:`BULK_WHEELS` wheels at a time, so
    that only one chunk's profile rows and analyses are in memory at once (the result is
    the same dict)."""
    out: dict[int, WheelInputs] = {}
    for i in range(0, len(wheels), BULK_WHEELS):
        out |= _load_inputs_chunk(session, wheels[i : i + BULK_WHEELS], s)
    return out


#: Wheels whose profile rows :func:`load_inputs_bulk` holds at a time.
BULK_WHEELS = 2_000


def _load_inputs_chunk(
    session: Session, wheels: list[Wheel], s: Settings
) -> dict[int, WheelInputs]:
    band = (s.order_band_low, s.order_band_high)
    ids = [w.id for w in wheels]
    since = repo.last_reprofiling_mileages(session, ids)
    # plain rows of the columns read (``repo.INPUT_COLUMNS``), not ORM objects: building ≈ 7
    # Profile objects per wheel was most of this read's CPU (the job reads it twice)
    by_wheel: dict[int, list] = {}
    for p in repo.input_rows_of_wheels(session, ids):
        rp = since.get(p.wheel_id)
        if rp is None or p.mileage_km >= rp:
            by_wheel.setdefault(p.wheel_id, []).append(p)
    amps = _row_band_amplitudes(session, [p for ps in by_wheel.values() for p in ps], band)
    out: dict[int, WheelInputs] = {}
    latest: dict[int, Any] = {}
    for w in wheels:
        inputs, last = _history(w, by_wheel.get(w.id, []), since.get(w.id), amps, s)
        out[w.id] = inputs
        if last is not None:
            latest[w.id] = last
    in_row = [p.id for p in latest.values() if not p.samples_uri]
    blobs = repo.profile_blobs(session, in_row) if in_row else {}
    url = s.effective_samples_url
    for wid, p in latest.items():
        ref = StartRef(
            profile_id=p.id, samples_uri=p.samples_uri, samples_url=url if p.samples_uri else None,
            blob=blobs.get(p.id), spacing_mm=float(p.spacing_mm), radius_m=float(p.radius_m),
        )  # fmt: skip
        out[wid] = dataclasses.replace(out[wid], start_ref=ref)
    return out


@dataclass(frozen=True)
class StartRef:
    """Where the samples of a wheel's latest profile are: a sample file (key under the root
    *samples_url*) or the in-row blob; the worker reads and analyses them."""

    profile_id: int
    samples_uri: str | None
    samples_url: str | None
    blob: bytes | None
    spacing_mm: float
    radius_m: float


def resolve_start(inputs: WheelInputs) -> WheelInputs:
    """*inputs* with its ``start`` from its :class:`StartRef` (the samples read and analysed
    here: on the worker), or with the reason it cannot start as ``error``. Unchanged when it
    has a start already or nothing to start from."""
    ref = inputs.start_ref
    if inputs.start is not None or ref is None:
        return inputs
    from app.db import samples as codec
    from app.db.sample_files import cached_store
    from wheelpoly_core.analysis import analyze_start
    from wheelpoly_core.profiles import RoughnessProfile
    from wheelpoly_core.prognosis.trajectory import start_profile

    try:
        blob = ref.blob
        if blob is None:
            if not (ref.samples_url and ref.samples_uri):
                raise ValueError(f"profile {ref.profile_id}: no samples stored")
            blob = cached_store(ref.samples_url).get(ref.samples_uri)
        arrays = codec.decode(blob)
        kwargs = dict(
            position_mm=arrays["position_mm"],
            radius_deviation_um=arrays["radius_deviation_um"],
            spacing_mm=ref.spacing_mm,
        )
        if "track_mm" in arrays:
            kwargs["track_mm"] = arrays["track_mm"]
        # the forecast starts from the orders and the tracks' profiles: only they are
        # computed (no third-octave bands, flats, peak-to-peak; the closure's δ without the
        # robust fit's residual when it provably holds no dip), bit for bit as
        # start_profile(analyze_profile(..., third_octave=False, flats=False))
        analysis = analyze_start(RoughnessProfile(**kwargs), radius_m=ref.radius_m)
        start = start_profile(analysis)
    except Exception as exc:  # e.g. a partial revolution cannot start a forecast
        return dataclasses.replace(
            inputs, start_ref=None, error=f"the latest profile cannot start a forecast: {exc}"
        )
    return dataclasses.replace(inputs, start=start, start_ref=None)


def own_fit(inputs: WheelInputs, growth: np.ndarray, band: tuple[int, int]):
    """The wheel's own :class:`~wheelpoly_core.prognosis.calibration.WheelFit` (None with fewer than
    3 profiles or when the fit is impossible)."""
    from wheelpoly_core.errors import WheelpolyError
    from wheelpoly_core.prognosis import calibration as cb

    if len(inputs.mileage_km) < cb.MIN_PROFILES:
        return None
    g = np.asarray(growth, dtype=float)[band[0] - 1 : band[1]]
    try:
        return cb.fit_wheel(inputs.mileage_km, inputs.band_amplitude_um, g)
    except (WheelpolyError, ValueError, FloatingPointError):
        return None


def _fit_from_dict(d: dict | None):
    from wheelpoly_core.prognosis.calibration import WheelFit

    if not d:
        return None
    fields = WheelFit.__dataclass_fields__
    try:  # a fit stored before the per-order model error: its fields' defaults (τ_o = 0)
        kw = {k: d[k] for k, f in fields.items() if k in d or f.default is dataclasses.MISSING}
        for k in ("order_slope", "order_var"):
            if kw.get(k) is not None:
                kw[k] = tuple(float(x) for x in kw[k])
        return WheelFit(**kw)
    except (KeyError, TypeError, ValueError):
        return None


#: The stored own fits parsed (``WheelFit`` or None, the held-out ``SkillRecords`` or None)
#: by a digest of their JSON text: each upload-time refresh pools its trainset's rows, of which
#: one has changed since the previous refresh in the trainset; the others are not parsed again.
_OWN_CACHE: OrderedDict[bytes, tuple] = OrderedDict()
_OWN_CACHE_SIZE = 8_192  # ≈ 2.5 kB an entry (40 records × 6 shapes): ≤ 20 MB, 128 trainsets
_own_lock = threading.Lock()


def _parsed_own_fit(d: dict | None) -> tuple:
    """(WheelFit or None, SkillRecords or None) of a stored own-fit document, as
    :func:`fleet_prior_for` and :func:`shape_plan_for` read it from the parsed JSON."""
    from wheelpoly_core.prognosis.model_choice import SkillRecords

    rec = SkillRecords.from_dict((d or {}).get("skill"))
    if rec is not None:  # shared by later refreshes: read-only
        rec.horizon_km.setflags(write=False)
        rec.error_db.setflags(write=False)
    return _fit_from_dict(d), rec


def stored_fleet(session: Session, trainsets, *, rows=None) -> list[tuple[int, Any, Any]]:
    """(wheel id, stored own fit, stored held-out records) of every forecast row of
    *trainsets*, in the order of ``repo.stored_own_fits``: the same values as parsing its
    rows, from the stored JSON texts, each text parsed once per process (cache by digest).
    (*rows*: ``(wheel id, own-fit text, …)`` of the trainsets, when the caller has read them:
    ``repo.trainset_forecast_rows``.)"""
    import hashlib

    from app.db import json_codec

    if rows is None:
        rows = repo.stored_own_fit_texts(session, trainsets)
    out: list[tuple[int, Any, Any]] = []
    todo: list[tuple[int, bytes, str]] = []
    with _own_lock:
        for i, (wid, text, *_) in enumerate(rows):
            if text is None:
                out.append((wid, None, None))
                continue
            key = hashlib.blake2b(text.encode(), digest_size=20).digest()
            hit = _OWN_CACHE.get(key)
            if hit is None:
                out.append((wid, None, None))
                todo.append((i, key, text))
            else:
                _OWN_CACHE.move_to_end(key)
                out.append((wid, *hit))
    parsed = [(i, key, _parsed_own_fit(json_codec.loads(text))) for i, key, text in todo]
    with _own_lock:
        for i, key, value in parsed:
            out[i] = (out[i][0], *value)
            _OWN_CACHE[key] = value
            if len(_OWN_CACHE) > _OWN_CACHE_SIZE:
                _OWN_CACHE.popitem(last=False)
    return out


def fleet_prior_for(
    session: Session, trainsets, overrides: dict[int, Any] | None = None, *, rows=None,
    fits=None,
):  # fmt: skip
    """The fleet prior of *trainsets* from the stored own fits of their wheels, with the
    fits in *overrides* (wheel id → WheelFit or None) replacing the stored ones; None with
    fewer than 2 fits. (*rows*: ``repo.stored_own_fits`` of the trainsets, when read; or
    *fits*: ``(wheel id, WheelFit or None)`` of :func:`stored_fleet`.)"""
    from wheelpoly_core.errors import WheelpolyError
    from wheelpoly_core.prognosis import calibration as cb

    if fits is not None:
        fits = dict(fits)
    else:
        fits = {}
        for wid, d in repo.stored_own_fits(session, trainsets) if rows is None else rows:
            fits[wid] = _fit_from_dict(d)
    fits.update(overrides or {})
    usable = [f for f in fits.values() if f is not None]
    if len(usable) < 2:
        return None
    try:
        return cb.fleet_prior(usable)
    except WheelpolyError:
        return None


def shape_plan_for(
    inputs: WheelInputs, growth: np.ndarray, band, calibration, rows, *, own=None, fleet=None,
    candidates=None,
):  # fmt: skip
    """The wheel's :class:`~wheelpoly_core.prognosis.model_choice.ShapePlan`: its held-out
    errors from its stored profiles (*own*, computed unless given), pooled with the records
    stored with its trainset's other forecasts (*rows*: ``repo.stored_own_fits``, the ``skill``
    of each own fit; or *fleet*, the pooled records, when given); *candidates* the shapes it
    may weigh (``shape_choice.candidate_shapes``; default all)."""
    from wheelpoly_core.prognosis.model_choice import SkillRecords, plan_shapes, shape_set

    g = np.asarray(growth, dtype=float)[band[0] - 1 : band[1]]
    if fleet is None:
        others = [d for wid, d in rows if wid != inputs.wheel_id]
        fleet = SkillRecords.concat(
            [SkillRecords.from_dict((d or {}).get("skill")) for d in others]
        )
    return plan_shapes(
        inputs.mileage_km, inputs.band_amplitude_um, g, calibration.multiplier,
        prior=calibration.prior, own=own, fleet=fleet, candidates=shape_set(candidates),
        physics_rate=calibration.order_rates(g)[0],
    )  # fmt: skip


def own_records(inputs: WheelInputs, growth: np.ndarray, band, prior):
    """The wheel's held-out records (``model_choice.skill_records``) with the multiplier's
    fleet prior *prior*."""
    return records_of(inputs.mileage_km, inputs.band_amplitude_um, growth, band, prior)


def records_of(mileage_km, band_amplitude_um, growth: np.ndarray, band, prior):
    """:func:`own_records` from the plain history (what a worker is sent)."""
    from wheelpoly_core.prognosis.model_choice import skill_records

    g = np.asarray(growth, dtype=float)[band[0] - 1 : band[1]]
    return skill_records(mileage_km, band_amplitude_um, g, prior=prior)


def fleet_records(own: dict[int, Any], rows):
    """wheel id → the pooled records of every other wheel: the records in *own* (wheel id →
    SkillRecords, computed now) and those stored with the forecasts in *rows*
    (``repo.stored_own_fits``) of wheels not in *own*."""
    from wheelpoly_core.prognosis.model_choice import SkillRecords

    stored = [SkillRecords.from_dict((d or {}).get("skill")) for wid, d in rows if wid not in own]
    base = SkillRecords.concat(stored)
    return lambda wid: SkillRecords.concat([base, *(r for k, r in own.items() if k != wid)])


def fleet_pool(own: dict[int, Any], rows):
    """The records :func:`fleet_records` pools, in one array: ``(pool, spans)``, *pool* the
    stored records of the wheels in *rows* not in *own*, then those in *own* in its order,
    and *spans* wheel id → (start, stop) of its own rows in *pool*. The fleet records of a
    wheel are *pool* without its span (:func:`records_without`): the same rows in the same
    order as ``fleet_records(own, rows)(wheel_id)``, so a worker builds them from one shared
    pool instead of being sent a copy per wheel (the copies grow with the fleet squared)."""
    from wheelpoly_core.prognosis.model_choice import SkillRecords

    stored = [SkillRecords.from_dict((d or {}).get("skill")) for wid, d in rows if wid not in own]
    n = sum(r.n for r in stored if r is not None)
    spans = {}
    for wid, r in own.items():
        k = r.n if r is not None else 0
        spans[wid] = (n, n + k)
        n += k
    return SkillRecords.concat([*stored, *own.values()]), spans


#: Most wheels whose held-out records a job pools (:func:`fleet_sample`): a forecast reads
#: at most ``MAX_FLEET_RECORDS`` (2 000) fleet records, so a pool of more wheels than that
#: gives it at most one record from most of them anyway (docs/decisions/fleet.md, "The
#: records round of a large job").
FLEET_SAMPLE_WHEELS = 2_000


def fleet_sample(job_wheels, rows, limit: int | None = None) -> set[int]:
    """The wheels whose held-out records a job pools: of the pool's wheels in its order (the
    stored rows *rows* of wheels not among *job_wheels*, in their order, then *job_wheels* in
    theirs — :func:`fleet_pool`'s order), at most *limit* (``FLEET_SAMPLE_WHEELS``) spread
    evenly (``thin_positions``: every one of them when there are no more). A job of more
    wheels then computes the records of only these before its forecasts, and those of the
    others in their forecast tasks; with no more wheels than the limit the pool, and so every
    forecast, is the one of all wheels."""
    from wheelpoly_core.prognosis.model_choice import thin_positions

    job = list(job_wheels)
    inside = set(job)
    order = [wid for wid, *_ in rows if wid not in inside] + job
    keep = thin_positions(len(order), FLEET_SAMPLE_WHEELS if limit is None else limit)
    return {order[i] for i in keep}


def records_without(pool, span: tuple[int, int]):
    """*pool* (:func:`fleet_pool`) without the rows *span*: one wheel's fleet records, as the
    forecast reads them (``SkillRecords.thinned``: at most ``MAX_FLEET_RECORDS`` of them,
    picked here without copying the rest, so a wheel's cost does not grow with the fleet)."""
    from wheelpoly_core.prognosis.model_choice import SkillRecords, thin_positions

    a, b = span
    pos = thin_positions(pool.n - (b - a))
    idx = np.where(pos < a, pos, pos + (b - a))  # positions in the pool without the span
    return SkillRecords(pool.horizon_km[idx], pool.error_db[idx])


def own_fit_doc(fit, skill) -> dict | None:
    """The stored own-fit JSON: the fit and, under ``skill``, the wheel's held-out records."""
    own = {} if fit is None else fit.to_dict()
    if skill is not None and skill.n:
        own["skill"] = skill.to_dict()
    return _clean(own) if own else None


def calibration_for(fit, prior):
    """Pooled :class:`~wheelpoly_core.prognosis.calibration.Calibration` (own fit and fleet
    prior)."""
    from wheelpoly_core.prognosis import calibration as cb

    return cb.calibrate(fit, prior)


_FLOAT = {float}
_LIST = {list}


def _clean(x):
    """JSON-ready: numpy scalars to Python, non-finite floats to None (exact type checks:
    this walks every number of a trajectory on each upload)."""
    t = type(x)
    if t is float:
        return x if math.isfinite(x) else None
    if t is list or t is tuple:
        # fast path: a trajectory column of finite floats (one C pass each; an overflowing
        # sum of finite floats only sends it down the exact path below)
        if x and set(map(type, x)) == _FLOAT and math.isfinite(sum(x)):
            return list(x)
        # a matrix of such columns (the trajectory's levels): the same check in one pass
        if x and set(map(type, x)) == _LIST:
            flat = chain.from_iterable(x)
            if set(map(type, flat)) <= _FLOAT and math.isfinite(sum(chain.from_iterable(x))):
                return [list(r) for r in x]
        return [_clean(v) for v in x]
    if t is dict:
        return {str(k): _clean(v) for k, v in x.items()}
    if t is int or t is str or t is bool or x is None:
        return x
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return _clean(float(x))
    return x


def compute(
    inputs: WheelInputs,
    growth: np.ndarray,
    calibration,
    limits,
    *,
    mode: str = "screening",
    speed_kmh: float,
    km_per_day: float | None,
    horizon_km: float,
    notes: tuple[str, ...] = (),
    n_points: int = 101,
    risk: float | None = None,
    shapes=None,
) -> dict[str, Any]:
    """The forecast of one wheel as the API's JSON (pure: no database; runs on a worker).

    Raises whatever ``forecast_profile`` raises; the caller records it as the wheel's error.
    """
    from wheelpoly_core.prognosis import forecast_profile
    from wheelpoly_core.prognosis.recommendation import DEFAULT_RISK

    if inputs.start is None:
        raise ValueError(inputs.error or "no profile to start from")
    fc = forecast_profile(
        inputs.start,
        np.asarray(growth, dtype=float)[: len(inputs.start.order)],
        calibration=calibration,
        limits=limits,
        speed_kmh=speed_kmh,
        radius_m=inputs.radius_m,
        start_mileage_km=float(inputs.mileage_km[-1]),
        start_date=inputs.start_date,
        km_per_day=km_per_day,
        horizon_km=horizon_km,
        mode=mode,
        n_points=n_points,
        risk=DEFAULT_RISK if risk is None else risk,
        shapes=shapes,
    )
    doc = fc.to_dict()
    # the first alarm of each scenario: the same pair as the recommendation's band
    # (prognosis.recommendation), the central estimate as km_to_alarm
    doc.update(
        wheel=inputs.key,
        profile_id=inputs.profile_id,
        measured=list(inputs.measured),
        notes=list(doc.get("notes") or []) + list(notes),
        km_to_alarm=fc.recommended_reprofiling_central_distance_km,
        km_to_alarm_band=list(fc.recommended_reprofiling_band_distance_km),
    )
    return _clean(doc)


def summary(doc: dict[str, Any]) -> dict[str, Any]:
    """The indexed columns of a ``wheel_forecast`` row from a forecast document."""
    band = doc.get("km_to_alarm_band") or [None, None]
    rb = doc.get("recommended_reprofiling_band_km") or [None, None]
    return {
        "km_to_alarm": doc.get("km_to_alarm"),
        "km_to_alarm_low": band[0],
        "km_to_alarm_high": band[1],
        "recommended_mileage_km": doc.get("recommended_reprofiling_km"),
        "recommended_date": doc.get("recommended_reprofiling_date"),
        "limiting_threshold": doc.get("limiting_threshold"),
        "calibration_source": (doc.get("calibration") or {}).get("source"),
        # what a plan row shows (migration 0004)
        "recommended_distance_km": doc.get("recommended_reprofiling_distance_km"),
        "band_low_km": rb[0] if len(rb) > 0 else None,
        "band_high_km": rb[1] if len(rb) > 1 else None,
        "dominant_order": doc.get("dominant_order"),
        "start_mileage_km": doc.get("start_mileage_km"),
        "no_alarm_within_km": _short_reach(doc),
    }


def row_fields(doc) -> dict[str, Any]:
    """What a job writes beside a forecast document: its profile id and :func:`summary`'s
    columns — of a document, or of one encoded by :func:`encode_forecast` (its fields)."""
    fields = getattr(doc, "fields", None)
    if fields is not None:
        return fields
    return {"profile_id": doc.get("profile_id"), **summary(doc)}


def encode_forecast(doc: dict[str, Any]):
    """*doc* encoded once (``json_codec.encode``: the text the result row and the wheel's
    forecast row are written with) with its :func:`row_fields` kept beside it: a fleet job's
    task returns this, so the coordinator neither walks nor encodes the document."""
    from app.db import json_codec

    return json_codec.encode(doc, row_fields(doc))


def _short_reach(doc: dict[str, Any]) -> float | None:
    """``no_alarm_within_km`` when it falls short of the forecast's horizon (a band verified
    less far: the plan and the health reason say so), else None (the column's meaning)."""
    reach, h = doc.get("no_alarm_within_km"), doc.get("horizon_km")
    if reach is None or h is None or reach >= float(h) - 0.5:
        return None
    return float(reach)


def store_latest(
    session: Session,
    wheel_id: int,
    trainset: str,
    doc: dict[str, Any],
    *,
    mode: str,
    own: dict | None,
    job_id: int | None = None,
    _row: Any = _UNREAD,
) -> WheelForecast | None:
    """Insert or update the wheel's latest forecast (no commit). A forecast made from an
    older profile than the stored one is not stored (returns None), unless the stored one's
    profile has been withdrawn or moved to another wheel since (its forecast must go).
    (``_row``: the stored row or None when the caller has just read it.)"""
    row = _forecast_row(session, wheel_id) if _row is _UNREAD else _row
    pid = doc.get("profile_id")
    if row is not None and row.profile_id and pid and pid < row.profile_id:
        stored = session.get(Profile, row.profile_id)
        if stored is not None and stored.withdrawn_at is None and stored.wheel_id == wheel_id:
            return None
    from sqlalchemy.orm.attributes import set_committed_value

    from app.db.json_codec import encode

    values = dict(
        trainset=trainset, mode=mode, job_id=job_id, profile_id=pid, own_fit=own,
        result=encode(doc), updated_at=utcnow(), **summary(doc),
    )  # fmt: skip
    # (the document JSON-encoded by orjson, written as is: the same values read back, as the
    # fleet job writes them; the row object holds the document itself again after the flush)
    if mode != "screening" and row is not None:
        values.pop("own_fit")  # the fleet prior pools screening fits: keep the stored one
    if row is None:  # (a concurrent writer's insert is updated instead)
        row = repo.insert_forecast(session, wheel_id, values)
    else:
        for k, v in values.items():
            setattr(row, k, v)
    session.flush()
    set_committed_value(row, "result", doc)
    return row


def store_latest_many(
    session: Session,
    entries: list[tuple],
    *,
    mode: str,
    job_id: int | None = None,
    stored: dict[int, int | None] | None = None,
) -> set[int]:
    """:func:`store_latest` of many wheels (no commit): *entries* ``(wheel_id, trainset, doc,
    encoded, own)`` with the document also as encoded JSON (``app.db.json_codec.encode``,
    written as is; *doc* may be that encoded document itself when it keeps its
    :func:`row_fields`: :func:`encode_forecast`); the stored rows' profile ids read in one
    query, the stored rows updated in one executemany statement and the missing ones
    inserted in one (no row object enters the session). The same rule: a forecast from an
    older profile than the stored one's is not stored unless that profile was withdrawn or
    moved. Returns the wheel ids stored. (*stored*: wheel id → the profile id of its stored
    row, of the entries' wheels that have one, when the caller has read them in the same
    transaction.)"""
    return set(_store_many(session, entries, mode=mode, job_id=job_id, stored=stored))


def _store_many(session, entries, *, mode, job_id, stored) -> dict[int, dict]:
    """:func:`store_latest_many`; returns wheel id → the values written of each wheel stored
    (its ``result`` the encoded text)."""
    if stored is None:
        stored = repo.forecast_profile_ids(session, [e[0] for e in entries])
    updates, inserts, done = [], [], {}
    for wheel_id, trainset, doc, encoded, own in entries:
        cols = dict(row_fields(doc))  # (a document, or one encoded on the worker)
        pid = cols.pop("profile_id")
        exists = wheel_id in stored
        spid = stored.get(wheel_id)
        if exists and spid and pid and pid < spid:
            p = session.get(Profile, spid)
            if p is not None and p.withdrawn_at is None and p.wheel_id == wheel_id:
                continue
        values = dict(
            wheel_id=wheel_id, trainset=trainset, mode=mode, job_id=job_id, profile_id=pid,
            own_fit=own, result=encoded, updated_at=utcnow(), **cols,
        )  # fmt: skip
        if not exists:
            inserts.append(values)
        else:
            if mode != "screening":
                values.pop("own_fit")  # the fleet prior pools screening fits: keep the stored one
            updates.append(values)
        done[wheel_id] = values
    repo.update_forecasts(session, updates)
    docs = {e[0]: e[2] for e in entries}

    def one(values):  # a concurrent writer inserted some: as store_latest does, one by one
        values = dict(values, result=docs[values["wheel_id"]])
        repo.insert_forecast(session, values.pop("wheel_id"), values)

    repo.insert_forecasts(session, inserts, one)
    session.flush()
    return done


def upload_config(s: Settings) -> GrowthConfig:
    return GrowthConfig(speed_kmh=float(s.forecast_speed_kmh))


def refresh_forecast(
    session: Session,
    wheel: Wheel,
    s: Settings,
    *,
    latest: Profile | None = None,
    latest_analysis: Any = None,
    reprofilings: Any = None,
) -> WheelForecast | None:
    """Recompute and store *wheel*'s screening forecast from its stored profiles (inside the
    caller's transaction, no commit): called by the upload and re-profiling paths before
    the health refresh, so the health's ``forecast`` reason is current. A wheel with nothing
    to forecast from loses its stored forecast. Never raises for a forecast that cannot be
    made (the row is removed and the reason logged): an upload must not fail because of it.
    *latest_analysis*: the upload's fresh analysis of *latest* (see :func:`load_inputs`);
    *reprofilings*: the wheel's ``repo.ReprofilingMarks`` read in this transaction under
    the wheel's lock (the upload's mileage check), so they are not read again.

    Returns the stored values as a :class:`WheelForecast` that is **not** in the session
    (the row is written by one statement, as the fleet job writes its rows; its ``result``
    is the document), or None when nothing was stored. Its reads: the wheel's profiles, then
    in one statement the trainset's forecast rows (their own fits for the fleet prior and the
    held-out records, whether this wheel has a row and from which profile) and the latest
    shape choice's shapes.
    """
    if not s.forecast_on_upload:
        return None
    if s.forecast_on_upload == "deferred" and not _in_deferred.get():
        if not _lagging(session, s):
            _defer(session, wheel.id, s)
            if latest is not None and latest_analysis is not None:
                _remember_start(latest, latest_analysis)
            return None
        # back-pressure: refreshed here, under the wheel's lock, so its queued request is
        # answered too (the drainer would refresh it again from the same rows)
        repo.delete_refreshes(session, [wheel.id])
        if not s.forecast_refresh_drain:
            # the process meant to drain is behind, or not running: this one drains too
            # (after its commit; claims skip what another drainer holds), so the wheels
            # queued before the lag do not stay stale
            _drain_after_commit(session, s)
    since_km = _UNREAD
    if reprofilings is not None:
        since_km = max((r.mileage_km for r in reprofilings.rows), default=None)
    inputs = load_inputs(
        session, wheel, s, latest=latest, latest_analysis=latest_analysis, since_km=since_km
    )
    rows, latest_shapes = repo.trainset_forecast_rows(session, wheel.trainset)
    own_row = {wid: pid for wid, _, pid in rows if wid == wheel.id}
    if inputs.start is None:
        if own_row:
            repo.delete_forecast(session, wheel.id)
        return None
    config = upload_config(s)
    limits = limits_of(s)
    try:
        g, note = growth_rates(config, inputs.radius_m)
        fit = own_fit(inputs, g, limits.band)
        stored = stored_fleet(session, [wheel.trainset], rows=rows)
        prior = fleet_prior_for(
            session, [wheel.trainset], {wheel.id: fit}, fits=[(w, f) for w, f, _ in stored]
        )
        cal = calibration_for(fit, prior)
        from app.services.shape_choice import candidate_shapes
        from wheelpoly_core.prognosis.model_choice import SkillRecords

        fleet = SkillRecords.concat([r for w, _, r in stored if w != wheel.id])
        plan = shape_plan_for(
            inputs, g, limits.band, cal, (), fleet=fleet,
            candidates=candidate_shapes(session, s, latest=latest_shapes),
        )  # fmt: skip
        doc = compute(
            inputs, g, cal, limits,
            speed_kmh=config.max_speed_kmh, km_per_day=s.forecast_km_per_day,
            horizon_km=s.forecast_horizon_km, notes=(note,) if note else (),
            n_points=TRAJECTORY_POINTS, risk=s.forecast_risk, shapes=plan,
        )  # fmt: skip
    except Exception:
        log.exception("forecast of %s failed", wheel.key)
        if own_row:
            repo.delete_forecast(session, wheel.id)
        return None
    doc["operating_profile"] = config.to_dict() | {"km_per_day": s.forecast_km_per_day}
    from app.db.json_codec import encode

    # the own fit row also keeps the wheel's held-out errors: its fleet's shape weights and
    # conformal band pool them (shape_plan_for)
    entry = (wheel.id, wheel.trainset, doc, encode(doc), own_fit_doc(fit, plan.own))
    done = _store_many(session, [entry], mode="screening", job_id=None, stored=own_row)
    for held in [o for o in session.identity_map.values() if type(o) is WheelForecast]:
        if held.__dict__.get("wheel_id", wheel.id) == wheel.id:  # (expired: wheel unknown)
            session.expire(held)  # a row object read earlier in this session: not stale
    if wheel.id not in done:
        return None
    return WheelForecast(**(done[wheel.id] | {"result": doc}))


# deferred refresh (``forecast_on_upload=deferred``): a durable queue row per wheel, written
# in the upload's transaction (``forecast_refresh``; a wheel already queued keeps its first
# request time); drained after the commit by one background thread per process, oldest
# first, DRAIN_BATCH wheels per transaction; a crash leaves the rows for the next start-up's
# drain. Several processes (``serve --workers N``) share the queue: each drainer claims the
# oldest wheels nobody else is writing (``repo.claim_refreshes``: SKIP LOCKED on
# PostgreSQL), so no wheel is refreshed twice for one request. When the oldest queued row is
# older than ``forecast_refresh_max_lag_s``, uploads refresh in their own transaction
# (back-pressure), so no health stays stale beyond that bound plus the drain of what is
# queued while uploads arrive.

#: Wheels refreshed per drainer transaction: one transaction, one claim and one delete for
#: the batch, each wheel refreshed as alone (:func:`refresh_forecast` then the health, in
#: order: a later wheel reads the earlier ones' new own fits, as it would one transaction
#: later). Their row locks are held for the batch, so an upload of one of them waits up to
#: a batch's refreshes (≈ 4 × 25 ms).
DRAIN_BATCH = 4

_in_deferred: contextvars.ContextVar[bool] = contextvars.ContextVar("in_deferred", default=False)
_pool: ThreadPoolExecutor | None = None
#: requested_at of the oldest queued refresh at this process's last look (None: empty)
_oldest_pending: list = [None]
#: time.monotonic() of that look (a process that does not drain looks every
#: ``forecast_refresh_look_s``)
_looked_at: list = [-math.inf]
#: seconds between two looks at an empty queue of :func:`drain_until` (a process that drains
#: what the service processes queue)
DRAIN_POLL_S = 0.25
#: seconds :func:`drain_until` waits after a failed drain (e.g. the database unreachable)
DRAIN_RETRY_S = 5.0
#: failed drains of this process (the drain logs each one)
_drain_failures: list = [0]
#: drains submitted and not started yet (a drain runs until the queue is empty, so one
#: waiting is enough: uploads that commit meanwhile add no task)
_waiting: list = [0]


def _deferred_pool() -> ThreadPoolExecutor:
    global _pool
    with _lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="wheelpoly-refresh")
        return _pool


def refresh_lag_s() -> float:
    """Age of the oldest queued refresh at this process's last look [s] (0: none)."""
    oldest = _oldest_pending[0]
    return 0.0 if oldest is None else max(0.0, (utcnow() - oldest).total_seconds())


def _look(session: Session) -> None:
    """Read the queue's oldest request (this process's look at the lag)."""
    _oldest_pending[0] = repo.oldest_refresh(session)
    _looked_at[0] = time.monotonic()


def _lagging(session: Session, s: Settings) -> bool:
    """Whether the queue lags more than the bound: this process's last look (its drainer's,
    or, in a process that does not drain, a look at most ``forecast_refresh_look_s`` old),
    and when that says so, the queue itself read again (the last look may be old: another
    process's drainer may have emptied the queue since)."""
    if (not s.forecast_refresh_drain
            and time.monotonic() - _looked_at[0] >= s.forecast_refresh_look_s):  # fmt: skip
        _look(session)
    if refresh_lag_s() <= s.forecast_refresh_max_lag_s:
        return False
    _look(session)
    return refresh_lag_s() > s.forecast_refresh_max_lag_s


def _defer(session: Session, wheel_id: int, s: Settings) -> None:
    """Queue *wheel_id*'s refresh in the session's transaction; drain after its commit (in
    this process unless ``forecast_refresh_drain`` is false: then another process drains,
    e.g. ``wheelpoly run-jobs``, :func:`drain_until`; this one drains too only while the
    queue lags past the bound, :func:`refresh_forecast`)."""
    repo.enqueue_refresh(session, wheel_id)
    if s.forecast_refresh_drain:
        _drain_after_commit(session, s)


def _drain_after_commit(session: Session, s: Settings) -> None:
    """Submit a drain of the queue once *session*'s transaction commits."""
    from sqlalchemy import event

    bind = session.get_bind()

    def after_commit(_session) -> None:
        drain_later(bind, s)

    event.listen(session, "after_commit", after_commit, once=True)


def drain_later(bind, s: Settings) -> None:
    """Drain the refresh queue on the background thread (start-up, after an upload); no new
    task when one is waiting to start already."""
    with _lock:
        if _waiting[0]:
            return
        _waiting[0] += 1
    _deferred_pool().submit(_drain, bind, s, started=True)


def _drain(bind, s: Settings, batch: int | None = None, *, started: bool = False,
           stop: threading.Event | None = None) -> int:  # fmt: skip
    """Refresh every queued wheel (forecast, then health), oldest first, *batch* wheels
    (default :data:`DRAIN_BATCH`) per transaction, until no queued wheel is left that this
    process may claim (or *stop* is set: after the batch that runs); returns how many were
    refreshed."""
    from sqlalchemy.orm import sessionmaker as _sm

    from app.db.session import writing
    from app.services.health import refresh_health

    if started:
        with _lock:
            _waiting[0] -= 1
    batch = batch or DRAIN_BATCH
    token = _in_deferred.set(True)
    factory = _sm(bind=bind)
    n = 0
    try:
        while stop is None or not stop.is_set():
            with factory() as session:  # a read first: no write transaction for nothing
                _look(session)
            if _oldest_pending[0] is None:
                return n
            with factory() as session, writing(session):
                # the wheels' row locks first, as every writer of a wheel takes it (an
                # upload, a correction, a job's results): the queue rows are removed under
                # them, so an upload of a claimed wheel waits and queues it again after
                claimed = repo.claim_refreshes(session, batch)
                if not claimed:  # empty, or every queued wheel is another writer's now
                    session.rollback()
                    return n
                for wheel, _ in claimed:
                    refresh_forecast(session, wheel, s)
                    refresh_health(session, wheel, s)
                repo.delete_refreshes(session, [w.id for w, _ in claimed])
                session.commit()
            n += len(claimed)
        return n
    except Exception:
        log.exception("deferred forecast refresh failed (the queue keeps the wheels)")
        _drain_failures[0] += 1
        return n
    finally:
        _in_deferred.reset(token)


def drain_until(bind, s: Settings, stop: threading.Event, poll_s: float = DRAIN_POLL_S) -> int:
    """Drain the refresh queue until *stop* is set: what the service processes queue
    (``forecast_refresh_drain`` false there) is refreshed here, oldest first, in
    :data:`DRAIN_BATCH` wheels per transaction, and the queue is looked at again every
    *poll_s* when it is empty (``wheelpoly run-jobs``). A batch that runs when *stop* is set
    is finished (committed) before this returns; returns how many wheels were refreshed.
    The refresh follows *s* but always as deferred (the service processes asked for it)."""
    if s.forecast_on_upload != "deferred":
        s = s.model_copy(update={"forecast_on_upload": "deferred"})
    n = 0
    while not stop.is_set():
        failures = _drain_failures[0]
        done = _drain(bind, s, stop=stop)
        n += done
        if _drain_failures[0] != failures:  # logged by _drain; the queue keeps the wheels
            stop.wait(DRAIN_RETRY_S)
        elif not done:
            stop.wait(poll_s)
    return n


def wait_deferred(timeout_s: float = 30.0) -> None:
    """Wait until the deferred refreshes submitted so far are done (tests, benchmarks)."""
    pool = _deferred_pool()
    pool.submit(lambda: None).result(timeout_s)


def latest_forecast(session: Session, wheel_id: int) -> WheelForecast | None:
    return repo.latest_forecast(session, wheel_id)
