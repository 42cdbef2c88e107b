"""CLI commands: analyze (see app.cli)."""

from __future__ import annotations
