"""Small scenarios for the time-domain tests (short rails keep the suite fast)."""

from __future__ import annotations

import pytest

from wheelpoly_core.sim import Scenario


@pytest.fixture(scope="session")
def short_scenario() -> Scenario:
    """Default EMU on a 36 m slab track (enough for ~2 revolutions with 4 m end margins)."""
    return Scenario().with_overrides({"track.rail_length": 36.0})
