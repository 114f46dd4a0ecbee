"""Shared test settings. Hypothesis runs derandomized (fixed seeds) so CI is repeatable.

Profiles: ``ci`` (the default) and ``thorough`` for by-hand runs, where every property runs
at least 5000 examples with fresh seeds::

    HYPOTHESIS_PROFILE=thorough python -m pytest -q tests/test_soundness.py tests/test_polygon.py
"""

import os
from dataclasses import replace

import pytest
from hypothesis import HealthCheck, settings

from hilloc.config import load_calibration, load_hardware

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


@pytest.fixture(scope="module")
def lab_files():
    """The lab's hardware and calibration files, every lidar with the tests' noise bounds
    (``test_pipeline.BEARING_BOUND``, ``RANGE_BOUND``)."""
    from test_pipeline import BEARING_BOUND, RANGE_BOUND

    hardware = load_hardware("hardware/lab.toml")
    calibration = load_calibration("calibration/lab.toml", hardware)
    bounds = tuple(replace(c, bearing_bound_rad=BEARING_BOUND, range_bound_m=RANGE_BOUND) for c in calibration.lidars)
    return hardware, replace(calibration, lidars=bounds)
