"""Property-based fuzzing of the OpenAPI schema (schemathesis): no request the schema
allows, nor the negative cases it derives, may cause a 5xx. Bounded: a few examples per
operation, with an admin key so that every route is exercised past authentication.

The schema is loaded at import from an app that is never started (the schema does not
depend on the database); each case is sent to the test's own app (``case.call(app=...)``)
on the migrated test database.
"""

from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, settings

from app.core.config import Settings
from app.main import create_app

_schema_app = create_app(
    Settings(database_url="sqlite:////nonexistent/schema-only.db", migrate_on_startup=False)
)
schema = schemathesis.openapi.from_dict(_schema_app.openapi())
_schema_app.state.engine.dispose()


@schema.parametrize()
@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck),
          derandomize=True)  # fmt: skip
def test_no_server_errors(case, app, keys):
    response = case.call(app=app, headers={"X-API-Key": keys["admin"]})
    assert response.status_code < 500, (case.method, case.path, response.text[:500])
    if response.status_code >= 400 and response.status_code != 405:
        ctype = response.headers.get("content-type") or [""]
        ctype = ctype[0] if isinstance(ctype, list) else ctype
        assert ctype.startswith("application/problem+json"), (case.path, response.status_code)
