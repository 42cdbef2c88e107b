"""The heap frozen at the end of a service start-up (app.core.preload.freeze_heap; setting
``gc_freeze``): full collections of a worker walked the ≈ 400 000 objects of its imports and
caches, 200–300 ms of its GIL each in the middle of an upload campaign."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO

SCRIPT = r"""
import gc, json, sys
from fastapi.testclient import TestClient
from app.core.config import Settings
from app.main import create_app

s = Settings(database_url=sys.argv[1], data_dir=sys.argv[2], shape_choice_interval_s=0,
             migrate_on_startup=True)
before = gc.get_freeze_count()
app = create_app(s)
with TestClient(app) as c:
    frozen = gc.get_freeze_count()
    c.get("/healthz")
    # a full collection now walks only what was made after the start-up
    tracked = len(gc.get_objects(generation=2))
print(json.dumps({"before": before, "frozen": frozen, "gen2_after": tracked}))
"""


@pytest.mark.parametrize("freeze", ["true", "false"])
def test_the_start_up_freezes_the_heap_unless_told_not_to(tmp_path, freeze):
    url = f"sqlite:///{tmp_path / 'f.db'}"
    env = os.environ | {"WHEELPOLY_GC_FREEZE": freeze, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", SCRIPT, url, str(tmp_path / "data")], env=env,
                         capture_output=True, text=True, timeout=300, cwd=REPO)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["before"] == 0
    if freeze == "true":
        # the imports alone are well over 100 000 objects; the old generation is then
        # (nearly) empty: a full collection has almost nothing to walk
        assert got["frozen"] > 100_000
        assert got["gen2_after"] < got["frozen"] / 10
    else:
        assert got["frozen"] == 0
        assert got["gen2_after"] > 100_000
