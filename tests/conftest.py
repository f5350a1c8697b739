"""Test-wide settings: property tests draw the same examples on every run (seeded)."""

from hypothesis import settings

settings.register_profile("trfc", derandomize=True, deadline=None)
settings.load_profile("trfc")
