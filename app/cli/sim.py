"""CLI commands: sim (see app.cli)."""

from __future__ import annotations
