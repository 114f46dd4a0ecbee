"""The valet comparison, short and seeded: the set method contains the true body and heading
at every step with latent correspondence; FastSLAM's rate is measured, whatever it is."""

import math

import pytest

from hilloc.cli import main
from hilloc.evaluation.fastslam import FastSLAM
from hilloc.evaluation.valet import run_valet, summarize
from hilloc.simulation.vehicle import car_geometry


@pytest.mark.parametrize("seed", [0, 3])
def test_set_method_always_contains_fastslam_is_measured(seed):
    steps = run_valet(steps=30, seed=seed, particles=100)
    assert len(steps) == 30
    for s in steps:
        assert s.set_method.body_contained and s.set_method.heading_contained, s.step
        assert 0 < s.set_method.m1 <= 1 and s.set_method.m2_rad >= 0
        assert 0 <= s.fastslam.m1 <= 1 and s.fastslam.m2_rad >= 0
    lines = summarize(steps)
    assert lines[1].startswith("set_method") and "100.0%" in lines[1]
    assert lines[2].startswith("fastslam")


def test_fastslam_particles_follow_the_bicycle_model():
    geometry = car_geometry()
    f = FastSLAM((0.0, 0.0, 0.0), 0.0, 0.0, [(10.0, 0.0, math.pi)], 0.0, 0.0, geometry, 2.1, 0.0, 0.0,
                 math.radians(1.0), 0.1, particles=5)  # fmt: skip
    f.predict(0.5, (2.0, 0.0))
    assert f.pose[:, 0] == pytest.approx(1.0) and f.pose[:, 2] == pytest.approx(0.0)
    assert f.markers().shape == (5, 4, 2)
    assert f.body().area == pytest.approx(4.0 * 1.8, rel=1e-6)


def test_cli_and_its_recording(capsys, tmp_path):
    import warnings

    from rerun.chunk import RrdReader

    rrd = tmp_path / "valet.rrd"
    assert main(["valet", "--steps", "10", "--seed", "1", "--rrd", str(rrd)]) == 0
    out = capsys.readouterr().out
    assert "set_method" in out and "fastslam" in out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        entities = {c.entity_path for c in RrdReader(rrd).stream()}
    assert {
        "/world/true_body",
        "/world/set_method/body",
        "/world/fastslam/hull",
        "/world/cameras/position_sets",
    } <= entities


SWEEP_EXTREMES = [
    {"bearing_bound_rad": math.radians(0.5)},
    {"bearing_bound_rad": math.radians(4.0)},
    {"range_bound_m": 0.05},
    {"range_bound_m": 0.4},
    {"marker_half_width_m": 0.25},
    {"marker_half_width_m": 1.5},
    {"speed_bound_mps": 0.05},
    {"speed_bound_mps": 0.4},
    {"steering_bound_rad": math.radians(0.25)},
    {"steering_bound_rad": math.radians(2.0)},
    {"sensor_half_width_m": 2.5, "sensor_heading_half_width_rad": math.radians(10.0)},  # Sec. 6.4
]


@pytest.mark.parametrize("overrides", SWEEP_EXTREMES, ids=lambda o: ",".join(f"{k}={v:.3g}" for k, v in o.items()))
def test_set_method_contains_at_every_sweep_extreme(overrides):
    for s in run_valet(steps=15, seed=5, particles=20, **overrides):
        assert s.set_method.body_contained and s.set_method.heading_contained, (overrides, s.step)


def test_fastslam_options_are_checked_and_the_accepted_baseline_contains_more():
    with pytest.raises(ValueError, match="temper"):
        FastSLAM((0.0, 0.0, 0.0), 0.0, 0.0, [(10.0, 0.0, math.pi)], 0.0, 0.0, car_geometry(), 2.1, 0.0, 0.0,
                 math.radians(1.0), 0.1, temper=0.5)  # fmt: skip
    first = run_valet(steps=30, seed=0, particles=1000, fastslam_options={"temper": 1.0, "roughening": 0.0})
    accepted = run_valet(steps=30, seed=0, particles=1000)
    rate = [sum(s.fastslam.body_contained for s in run) for run in (first, accepted)]
    assert rate[1] > rate[0]
