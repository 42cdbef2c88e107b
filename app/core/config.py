"""Service configuration: one pydantic-settings class, environment prefix ``WHEELPOLY_``.

Every field can be set as an environment variable, e.g. ``WHEELPOLY_DATABASE_URL``,
``WHEELPOLY_MAX_UPLOAD_BYTES``, ``WHEELPOLY_ORDER_LEVEL_ALARM_DB``.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """All settings of the wheelpoly service (documented per field)."""

    model_config = SettingsConfigDict(env_prefix="WHEELPOLY_", extra="ignore")

    data_dir: Path = Field(
        Path("wheelpoly-data"),
        description="Directory for the default SQLite file and other service data.",
    )
    database_url: str | None = Field(
        None,
        description="SQLAlchemy URL; default: a SQLite file `wheelpoly.db` in the data dir. "
        "PostgreSQL: `postgresql+psycopg://user@host:5432/db`.",
    )
    dask_scheduler: str | None = Field(
        None, description="Dask scheduler address (tcp://host:8786) for forecast jobs."
    )
    run_jobs: bool = Field(
        True,
        description="Whether this process runs forecast jobs (their coordinators; the tasks "
        "run in its threads or on `dask_scheduler`). `false`: a process that serves reads and "
        "uploads only — the jobs it accepts stay queued until a process that runs jobs takes "
        "them (`wheelpoly run-jobs`, or a service process with `true`), so a national "
        "fleet's job (≈ 770 MB of coordinator at 64 000 wheels) never shares a process, its "
        "memory and its GIL with the health snapshot and the request threads.",
    )
    dask_connect_timeout_s: float = Field(
        5.0,
        gt=0,
        le=300,
        description="Longest wait for the Dask scheduler on each (re)connection [s], and the "
        "least time between two attempts while it is unreachable (jobs wait queued; "
        "`/readyz` answers 503 naming the scheduler).",
    )
    max_upload_bytes: int = Field(
        32 * 1024 * 1024, gt=0, description="Largest request body accepted [bytes] (413 above)."
    )
    auth_mode: Literal["api_key", "disabled"] = Field(
        "api_key",
        description="`api_key` (default): every /api route needs a key. `disabled`: every "
        "request acts as admin — only for a single-user machine; refused unless "
        "`allow_insecure_auth` is also set.",
    )
    allow_insecure_auth: bool = Field(False, description="Confirms `auth_mode=disabled`.")
    health_cache_s: float = Field(
        0.5,
        ge=0,
        le=60,
        description="Longest age of the in-memory health snapshot [s] "
        "(writes by this process refresh it at once; other processes' after at most this).",
    )
    health_body_cache_mb: float = Field(
        128.0,
        ge=0,
        le=4096,
        description="Bound of the health snapshot's cached fleet bodies (pages, whole "
        "selections) [MiB]; one snapshot's cache is filled at a time.",
    )
    migrate_on_startup: bool = Field(True, description="Run `alembic upgrade head` at start-up.")

    # access: key cache, dashboard sessions, readiness
    key_cache_s: float = Field(
        1.0,
        ge=0,
        le=60,
        description="How long a worker trusts a resolved API key [s]: a key revoked in any "
        "process is refused by every worker at most this long after the revocation commits.",
    )
    session_secret: SecretStr | None = Field(
        None,
        min_length=32,
        description="Secret for the dashboard's session cookies and one-time sign-in links "
        "(HMAC-SHA256). Default: a random secret kept in `<data dir>/session-secret` (mode "
        "0600), shared by the workers of one data directory; set it when processes on "
        "several hosts serve one database.",
    )
    session_max_age_s: int = Field(
        8 * 3600, ge=60, le=30 * 86400, description="Life of a dashboard session cookie [s]."
    )
    signin_link_s: int = Field(
        900, ge=10, le=86400, description="Life of a one-time dashboard sign-in link [s]."
    )
    auth_fail_limit: int = Field(
        20,
        ge=1,
        le=100_000,
        description="Failed authentications (unknown API keys, refused sign-in keys or links) "
        "one client may make within `auth_fail_window_s` before its authenticated requests "
        "get 429 with Retry-After (other clients are not affected; counted per process).",
    )
    auth_fail_window_s: float = Field(
        60.0, gt=0, le=86400, description="Window of `auth_fail_limit` [s]."
    )
    trusted_proxies: str = Field(
        "",
        description="Comma-separated addresses or networks (`10.0.0.5,172.16.0.0/12`) of the "
        "reverse proxies in front of the service. Only a request arriving from one of them "
        "has its `X-Forwarded-For` (client address: throttling, logs), `X-Forwarded-Proto` "
        "(Secure cookie) and `X-Forwarded-Host` (same-site check) believed; default: none.",
    )
    connection_max_age_s: int = Field(
        1,
        ge=0,
        le=86400,
        description="`wheelpoly serve`: a client's keep-alive connection is closed after the "
        "first response once it is this old [s] (uvicorn's limit_connection_max_age, up to "
        "10 % less), so that clients holding connections spread over the worker processes "
        "(`--workers N`) or replicas again instead of staying where they first connected "
        "(docs/decisions/fleet.md, 'Connections that stay on one worker'); 0 = never.",
    )
    readiness_min_free_bytes: int = Field(
        64 * 2**20,
        ge=0,
        description="`/readyz` answers 503 when the SQLite file system has less free [bytes].",
    )
    readiness_quick_check_s: float = Field(
        60.0,
        ge=0,
        description="`/readyz` runs SQLite's `PRAGMA quick_check` at most this often [s] "
        "(a pass over every page; 0 = never).",
    )

    # operator limits (health status)
    order_band_low: int = Field(10, ge=1, description="Lowest polygon order watched.")
    order_band_high: int = Field(30, ge=1, description="Highest polygon order watched.")
    order_level_watch_db: float = Field(24.0, description="Order level for 'watch' [dB re 1 µm].")
    order_level_alarm_db: float = Field(30.0, description="Order level for 'alarm' [dB re 1 µm].")
    axlebox_rms_watch_g: float = Field(
        20.0, gt=0, description="Axle-box peak RMS (99.85 % of the 2 s moving RMS) 'watch' [g]."
    )
    axlebox_rms_alarm_g: float = Field(50.0, gt=0, description="Axle-box peak RMS 'alarm' [g].")
    forecast_watch_km: float = Field(
        20_000.0, gt=0, description="'watch' when a forecast reaches the alarm within [km]."
    )
    # EN 15313 verdict inputs (service conditions of the fleet)
    en15313_speed_kmh: float = Field(250.0, gt=0, description="Operating speed for EN 15313.")
    en15313_axle_load_t: float = Field(17.0, gt=0, description="Axle load for EN 15313 [t].")
    en15313_watch_fraction: float = Field(
        0.8,
        gt=0,
        le=1,
        description="'watch' when an EN 15313 value reaches this share of its limit.",
    )
    default_radius_m: float = Field(
        0.46, gt=0, description="Wheel radius used when neither upload nor wheel gives one [m]."
    )
    # forecasts (app.services.forecasts, app.jobs; docs/decisions/forecast_jobs.md)
    forecast_on_upload: bool | Literal["deferred"] = Field(
        True,
        description="Refresh the wheel's screening forecast on every profile upload: true "
        "(in the upload's transaction, before its health), 'deferred' (queued durably with "
        "the upload and refreshed right after its commit by a background thread: the upload "
        "answers sooner, the health's forecast reason follows, at most "
        "forecast_refresh_max_lag_s later) or false.",
    )
    forecast_refresh_max_lag_s: float = Field(
        5.0,
        gt=0,
        le=3600,
        description="Deferred refresh: when the oldest queued refresh is older than this [s], "
        "uploads refresh in their own transaction until the queue catches up (the bound "
        "of a health's staleness).",
    )
    forecast_refresh_drain: bool = Field(
        True,
        description="Deferred refresh: whether this process drains the queue (a background "
        "thread after each upload's commit). False: the queue is left to `wheelpoly run-jobs` "
        "(which always drains it) or to another service process; this process still applies "
        "the back-pressure, from a look at the queue at most every "
        "forecast_refresh_look_s (docs/decisions/fleet.md, 'The drain in a process of its "
        "own').",
    )
    forecast_refresh_look_s: float = Field(
        1.0,
        gt=0,
        le=60,
        description="Deferred refresh without a drainer here (forecast_refresh_drain false): "
        "seconds between two looks at the queue's oldest request [s] (the back-pressure "
        "starts at most this much later than forecast_refresh_max_lag_s).",
    )
    forecast_warm_up: bool = Field(
        True,
        description="With forecast_on_upload on, build the forecast's growth table at "
        "start-up (about 1.4 s, before requests are taken) and warm the growth rates of the "
        "fleet's recent radii on a background thread, so the first uploads after a start do "
        "not pay for them (docs/decisions/fleet.md, 'Cold workers').",
    )
    gc_freeze: bool = Field(
        True,
        description="At the end of the start-up, move every object the process holds into "
        "the garbage collector's permanent generation (gc.freeze): full collections then "
        "skip the ~400 000 objects of the imports and caches (each took 200-300 ms of a "
        "worker's GIL). The test suite turns it off (its processes start many apps).",
    )
    forecast_speed_kmh: float = Field(
        300.0, ge=1, le=500, description="Operating speed of the upload-time forecast [km/h]."
    )
    forecast_km_per_day: float = Field(
        1_500.0, gt=0, description="Kilometres per day of the upload-time forecast (dates)."
    )
    forecast_horizon_km: float = Field(
        200_000.0, gt=0, description="Horizon of forecasts [km] (crossings beyond it: null)."
    )
    forecast_risk: float = Field(
        0.10,
        gt=0,
        lt=0.5,
        description="Risk level r of a forecast's recommendation: every band is the (r, 1 − r) "
        "quantile band and the recommended re-profiling its early end (the mileage at which "
        "the alarm is reached earlier with probability r); docs/decisions/prognosis_shapes.md.",
    )
    forecast_shapes: str = Field(
        "auto",
        description="Growth shapes a forecast may weigh (uploads, jobs, backtests): `auto` "
        "(default) the fleet's latest stored choice (`POST /api/v1/fleet/shape-choice`; every "
        "shape while none is stored), `all`, or comma-separated names (physics, rate, "
        "quadratic, rm_law, linear_um, recent), e.g. the set that won on the fleet's own "
        "`wheelpoly backtest --histories ... --compare-shapes`.",
    )
    shape_choice_interval_s: float = Field(
        86_400.0,
        ge=0,
        description="How often the service re-makes the fleet's shape choice by itself [s] "
        "(0 = only on `POST /api/v1/fleet/shape-choice`): when `forecast_shapes` is `auto` and "
        "the latest choice is older than this, the comparison runs in the background (first "
        "run at most 15 min after start) and is stored when enough wheels are scored.",
    )
    shape_choice_min_scored: int = Field(
        10,
        ge=1,
        le=1000,
        description="Fewest wheels crossing the alarm a shape set must be scored on to be "
        "chosen (the background choice, and the POST's default).",
    )
    forecast_workers: int = Field(
        2, ge=1, le=32, description="Threads of the in-process forecast runner."
    )
    forecast_lease_s: float = Field(
        30.0, gt=0, description="A running job whose heartbeat is older is taken over [s]."
    )
    forecast_task_timeout_s: float = Field(
        600.0,
        gt=0,
        description="Longest a forecast task may run (from its start on a worker) before "
        "its wheels fail [s].",
    )
    max_job_cost_s: float = Field(
        7200.0,
        gt=0,
        description="Largest estimated worker time of one forecast job [s]: a POST above it "
        "is a 422 with the estimate (full mode: cars × iterations × (revolutions + 1) × "
        "0.025 s × 300 km/h / speed; screening: wheels × 0.02 s).",
    )
    small_job_cost_s: float = Field(
        60.0,
        ge=0,
        description="Jobs whose estimated worker time is at most this [s] run in the small-job "
        "lane: their own coordinator threads and task thread (Dask: a higher task priority), "
        "so a one-wheel job does not wait behind another caller's large job; 0 turns the lane "
        "off.",
    )
    small_job_workers: int = Field(
        1, ge=1, le=8, description="Task threads of the in-process runner's small-job lane."
    )
    max_active_jobs_per_key: int = Field(
        4,
        ge=1,
        description="Queued or running forecast jobs one API key may have at once (429 with "
        "Retry-After above it).",
    )

    # samples as files (app.db.sample_files; docs/decisions/fleet.md, "Where the samples live")
    samples_storage: Literal["files", "database"] = Field(
        "files",
        description="Where new uploads' raw samples are kept: `files` (one content-addressed "
        "file per record under `samples_url`, the row names it) or `database` (in the row, "
        "as before). Rows of either kind are read whatever the setting.",
    )
    samples_url: str | None = Field(
        None,
        description="Root of the sample files: a local directory or any fsspec URL "
        "(`s3://bucket/samples`, `memory://…` for tests); default `<data dir>/samples`. "
        "Every service process of one database must use the same root.",
    )
    samples_gc_grace_s: float = Field(
        3600.0,
        ge=60,
        description="The orphan collector removes a sample file no row names only when it "
        "is older than this [s] (longer than any upload takes from its file to its commit).",
    )
    samples_gc_interval_s: float = Field(
        6 * 3600.0,
        ge=0,
        description="How often the service runs the orphan collector [s] (0 = never; "
        "`wheelpoly samples collect` runs it once).",
    )

    # ingest: expansion limits and plausibility (issue 11; docs/decisions/service.md)
    max_profile_samples: int = Field(
        200_000,
        gt=0,
        description="Most samples (points × tracks) a profile file may hold; checked from "
        "the row count before the values are decoded (413 above).",
    )
    max_recording_samples: int = Field(
        4_000_000,
        gt=0,
        description="Most rows an axle-box recording may hold (Parquet: from the file's "
        "metadata before decoding; CSV: from the line count) (413 above).",
    )
    max_parquet_expansion: float = Field(
        8.0,
        gt=1,
        description="Largest ratio of a Parquet file's decoded size (rows × columns × 8 "
        "bytes, from its footer) to its size (413 above): a compressed file may not expand "
        "beyond what its body size allows.",
    )
    max_recording_s: float = Field(
        900.0, gt=0, description="Longest axle-box recording [s] (422 above)."
    )
    wheel_radius_min_m: float = Field(
        0.25, gt=0, description="Smallest plausible wheel radius [m] (given or implied)."
    )
    wheel_radius_max_m: float = Field(
        0.65,
        gt=0,
        description="Largest plausible wheel radius [m]; a profile longer "
        "than 2π times this (plus 5 %) is refused.",
    )
    mileage_tolerance_km: float = Field(
        50.0,
        ge=0,
        description="A wheel's mileage may decrease by at most this between measurements "
        "of one re-profiling interval (odometer rounding) [km].",
    )
    mileage_max_jump_km: float = Field(
        100_000.0,
        gt=0,
        description="Largest mileage increase from the previous measurement of the same "
        "re-profiling interval [km].",
    )
    clock_skew_s: float = Field(
        300.0,
        ge=0,
        description="How far in the future measured_at / done_at may lie (clock skew) [s].",
    )

    @field_validator("forecast_shapes")
    @classmethod
    def _known_shapes(cls, v: str) -> str:
        from wheelpoly_core.errors import InvalidInput
        from wheelpoly_core.prognosis.model_choice import shape_set

        if v.strip().lower() == "auto":  # the stored choice (app.services.shape_choice)
            return "auto"
        try:
            shape_set(v)
        except InvalidInput as exc:
            raise ValueError(exc.problem) from None
        return v

    @field_validator("trusted_proxies")
    @classmethod
    def _proxies(cls, v: str) -> str:
        import ipaddress

        for item in filter(None, (p.strip() for p in v.split(","))):
            try:
                ipaddress.ip_network(item, strict=False)
            except ValueError:
                msg = f"trusted_proxies: {item!r} is not an address or network"
                raise ValueError(msg) from None
        return v

    @property
    def trusted_proxy_networks(self) -> tuple:
        """``trusted_proxies`` parsed (ipaddress networks)."""
        import ipaddress

        items = filter(None, (p.strip() for p in self.trusted_proxies.split(",")))
        return tuple(ipaddress.ip_network(p, strict=False) for p in items)

    @model_validator(mode="after")
    def _check(self) -> Settings:
        if self.order_band_low > self.order_band_high:
            raise ValueError("order_band_low must not exceed order_band_high")
        if self.order_level_watch_db > self.order_level_alarm_db:
            raise ValueError("order_level_watch_db must not exceed order_level_alarm_db")
        if self.axlebox_rms_watch_g > self.axlebox_rms_alarm_g:
            raise ValueError("axlebox_rms_watch_g must not exceed axlebox_rms_alarm_g")
        if self.wheel_radius_min_m >= self.wheel_radius_max_m:
            raise ValueError("wheel_radius_min_m must be below wheel_radius_max_m")
        if self.auth_mode == "disabled" and not self.allow_insecure_auth:
            raise ValueError(
                "auth_mode=disabled lets anyone act as admin; set "
                "WHEELPOLY_ALLOW_INSECURE_AUTH=1 to confirm"
            )
        return self

    @property
    def effective_samples_url(self) -> str:
        """The root of the sample files in use (default: ``<data dir>/samples``)."""
        if self.samples_url:
            return self.samples_url
        return str((self.data_dir / "samples").resolve())

    @property
    def effective_database_url(self) -> str:
        """The database URL in use (the default SQLite file when none is configured)."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'wheelpoly.db').resolve()}"


@lru_cache
def get_settings() -> Settings:
    """Settings from the environment (cached; tests pass their own to ``create_app``)."""
    return Settings()
