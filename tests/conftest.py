"""Fixtures shared by the whole suite."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# A test process starts hundreds of apps: freezing the heap at each start-up would keep every
# earlier test's app (its reference cycles) for good. tests/app/test_gc_freeze.py checks the
# service's own default in a process of its own.
os.environ.setdefault("WHEELPOLY_GC_FREEZE", "false")


def shared_dir() -> Path:
    """The project's shared design/reference folder (``../shared`` beside the repository)."""
    return Path(os.environ.get("WHEELPOLY_SHARED_DIR", REPO.parent / "shared"))


@pytest.fixture(scope="session")
def shared_reference() -> Path:
    """``shared/reference``; tests that need it are skipped where it is absent."""
    ref = shared_dir() / "reference"
    if not ref.is_dir():
        pytest.skip("shared/reference is not present beside the repository")
    return ref
