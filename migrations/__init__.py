"""Alembic migrations of the table store, a package so that they ship with an install."""
