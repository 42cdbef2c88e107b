"""Standards: EN 15313 in-service limits (:mod:`.en15313`), ISO 3095 reference curve
(:mod:`.iso3095`).  Tables are data with provenance (``wheelpoly_core/data``); a deployment
can load the values of its own maintenance plan with :func:`en15313.load_table`."""

from __future__ import annotations

from wheelpoly_core.standards import en15313, iso3095

__all__ = ["en15313", "iso3095"]
