"""CLI commands: service (see app.cli)."""

from __future__ import annotations
