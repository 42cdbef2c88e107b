"""CLI command: wheelpoly analyze axlebox (see app.cli)."""

from __future__ import annotations
