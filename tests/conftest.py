"""Shared test settings. Hypothesis runs derandomized (fixed seeds) so CI is repeatable.

Profiles: ``ci`` (the default) and ``thorough`` for by-hand runs, where every property runs
at least 5000 examples with fresh seeds::

    HYPOTHESIS_PROFILE=thorough python -m pytest -q tests/test_soundness.py tests/test_polygon.py
"""

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
settings.register_profile(
    "thorough",
    max_examples=5000,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
