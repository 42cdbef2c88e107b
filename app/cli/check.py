"""CLI commands: check (see app.cli)."""

from __future__ import annotations
