"""Alembic migrations of the wheelpoly database (packaged so installed copies can migrate)."""
