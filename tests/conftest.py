"""Test configuration: deterministic property tests (no example database, fixed seed).

Run ``pytest --hypothesis-profile=explore`` for fresh random examples.
"""

from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")
