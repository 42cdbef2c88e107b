"""Persistence: declarative base, models, engine/session factories, repositories, migrations."""
