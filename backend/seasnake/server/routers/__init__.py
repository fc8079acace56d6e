"""Thin REST routers under /api; services come from the app's lifespan through ``deps``."""
