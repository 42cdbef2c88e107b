"""Use cases: ingestion, health, keys, statistics (routes call these; they call repositories)."""
