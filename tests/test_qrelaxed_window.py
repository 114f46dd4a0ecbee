"""The q-relaxed update over the last lidar updates (calibration ``[qrelaxed_update]``): one lidar
fooled (the bar occluded while a chair leg is seen) neither empties the set nor loses the truth."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hilloc.config import ConfigError, QRelaxedUpdate, load_calibration
from hilloc.estimators.qrelaxed import ConstraintWindow, WindowEntry
from hilloc.geometry import ConvexPolygon
from hilloc.live.pipeline import LabPipeline
from hilloc.simulation.fooled import fooled_lidar_scans
from hilloc.simulation.scene import Scene

from exact_oracle import contains

BEARING_BOUND, RANGE_BOUND = math.radians(4.0), 0.05  # as tests/test_pipeline.py: noise plus the bar's radius


#: Where lidar 3's chair leg stands from the bar: far (the plain update empties the set) and near
#: (the plain update keeps a set without the truth).
LEG_OFFSETS = {"far": (0.3, -0.25), "near": (0.1, -0.05)}


def sectors(scan, count=8):
    """A revolution cut into ``count`` sectors, as the live reader hands them to ``stream``."""
    bounds = np.linspace(0, len(scan.angles_rad), count + 1).astype(int)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        times = scan.sample_times_s[a:b]
        yield replace(scan, angles_rad=scan.angles_rad[a:b], ranges_m=scan.ranges_m[a:b], quality=scan.quality[a:b],
                      sample_times_s=times, t_start_s=float(times[0]), t_end_s=float(times[-1]),
                      ends_revolution=b == len(scan.angles_rad))  # fmt: skip


def run(hardware, calibration, leg_offset, seed=0, revolutions=40, streamed=False):
    scene = Scene()
    pipeline = LabPipeline(hardware, calibration)
    steps = []
    for scan, fooled in fooled_lidar_scans(revolutions, np.random.default_rng(seed), scene, leg_offset):
        for part in sectors(scan) if streamed else [scan]:
            result = pipeline.stream(part) if streamed else pipeline.process(part)
            if result is not None:
                steps.append((result, fooled, contains(result.state.markers[0], scene.bar_centre(result.time_s))))
    return pipeline, steps


def test_one_fooled_lidar_empties_or_misleads_the_plain_update(lab_files):
    """The scenario bites: the plain update empties the set (leg far) or loses the truth (leg near)."""
    hardware, calibration = lab_files
    pipeline, steps = run(hardware, calibration, LEG_OFFSETS["far"])
    assert pipeline.reinitializations >= 10
    pipeline, steps = run(hardware, calibration, LEG_OFFSETS["near"])
    assert sum(not inside for *_, inside in steps) >= 10


@pytest.mark.parametrize("window", [3, None], ids=["last 3 updates", "each lidar's latest"])
@pytest.mark.parametrize("streamed", [False, True], ids=["scan-wise", "sector-wise"])
@pytest.mark.parametrize("leg", sorted(LEG_OFFSETS))
def test_the_q_relaxed_window_keeps_the_truth_at_every_step(lab_files, leg, streamed, window):
    hardware, calibration = lab_files
    relaxed = replace(calibration, qrelaxed_update=QRelaxedUpdate(window_updates=window, outliers=1))
    pipeline, steps = run(hardware, relaxed, LEG_OFFSETS[leg], streamed=streamed)
    assert sum(fooled for _, fooled, _ in steps) >= 10
    assert pipeline.reinitializations == 0 and not pipeline.empty_events
    assert all(inside for *_, inside in steps)
    # and it still localizes: a set far smaller than the field once the window is full
    areas = [r.state.markers[0].area for r, _, _ in steps[6:]]
    assert np.median(areas) < 0.02 * pipeline.field.area


def test_a_window_with_q_or_fewer_updates_keeps_the_prior():
    window = ConstraintWindow(1, updates=3)
    prior = ConvexPolygon.box(0, 0, 1, 1)
    far = ConvexPolygon.box(5, 5, 6, 6)
    window.add(0, WindowEntry(0.0, 0.0, far))
    assert window.relaxed(prior, [far]).area == prior.area
    window.add(0, WindowEntry(0.1, 0.0, far))
    assert window.relaxed(prior, [far, far]).is_empty
    for _ in range(3):
        window.add(1, WindowEntry(0.2, 0.0, prior))
    assert len(window.entries) == 3 and all(e.constraint is prior for e in window.entries)
    with pytest.raises(ValueError, match="0 < outliers < updates"):
        ConstraintWindow(2, updates=2)


def test_a_window_of_each_sensors_latest_update_replaces_per_sensor():
    window = ConstraintWindow(1)
    boxes = [ConvexPolygon.box(k, 0, k + 1, 1) for k in range(4)]
    for sensor, box in ((0, boxes[0]), (1, boxes[1]), (0, boxes[2]), (2, boxes[3]), (2, boxes[3])):
        window.add(sensor, WindowEntry(0.0, 0.0, box))
    assert [e.constraint for e in window.entries] == [boxes[2], boxes[1], boxes[3]]
    window.clear()
    assert window.entries == ()


CALIBRATION_HEAD = """
[robot]
max_speed_mps = 0.1
[[lidars]]
id = "lidar1"
x_m = 0
y_m = 0
heading_deg = 0
position_uncertainty_m = 0.01
heading_uncertainty_deg = 0.5
bearing_bound_deg = 4
range_bound_m = 0.05
[[lidars]]
id = "lidar2"
x_m = 1
y_m = 0
heading_deg = 180
position_uncertainty_m = 0.01
heading_uncertainty_deg = 0.5
bearing_bound_deg = 4
range_bound_m = 0.05
"""


def test_the_calibration_key_is_read_and_checked():
    assert load_calibration("c.toml", text=CALIBRATION_HEAD).qrelaxed_update is None
    text = CALIBRATION_HEAD + "[qrelaxed_update]\nwindow_updates = 3\noutliers = 1\n"
    assert load_calibration("c.toml", text=text).qrelaxed_update == QRelaxedUpdate(3, 1)
    text = CALIBRATION_HEAD + '[qrelaxed_update]\nwindow = "each_lidar"\noutliers = 1\n'
    assert load_calibration("c.toml", text=text).qrelaxed_update == QRelaxedUpdate(None, 1)
    bad = {
        "window_updates = 3\noutliers = 1\nwindows = 4\n": "c.toml: qrelaxed_update.windows: unknown key",
        "window_updates = 3\noutliers = 3\n": "c.toml: qrelaxed_update.outliers: expected an integer from 1 to",
        "window_updates = 1.5\noutliers = 1\n": "c.toml: qrelaxed_update.window_updates: expected an integer >= 2",
        "outliers = 1\n": "c.toml: qrelaxed_update.window_updates: missing",
        'window = "last"\noutliers = 1\n': "c.toml: qrelaxed_update.window: expected one of 'last_updates', 'each",
        'window = "each_lidar"\noutliers = 2\n': "qrelaxed_update.outliers: expected an integer from 1 to the number",
        'window = "each_lidar"\nwindow_updates = 3\noutliers = 1\n': "qrelaxed_update.window_updates: expected no",
    }
    for body, message in bad.items():
        with pytest.raises(ConfigError, match=message):
            load_calibration("c.toml", text=CALIBRATION_HEAD + "[qrelaxed_update]\n" + body)


def test_config_check_names_the_update(tmp_path, capsys):
    from hilloc.cli import main

    calibration = tmp_path / "lab.toml"
    calibration.write_text(Path("calibration/lab.toml").read_text() + "\n[qrelaxed_update]\nwindow_updates = 3\n"
                           "outliers = 1\n")  # fmt: skip
    assert main(["config", "check", "--hardware", "hardware/lab.toml", "--calibration", str(calibration)]) == 0
    assert "tracker update q-relaxed: all but 1 of the last 3 lidar updates" in capsys.readouterr().out
    calibration.write_text(Path("calibration/lab.toml").read_text() + '\n[qrelaxed_update]\nwindow = "each_lidar"\n'
                           "outliers = 1\n")  # fmt: skip
    assert main(["config", "check", "--hardware", "hardware/lab.toml", "--calibration", str(calibration)]) == 0
    assert "tracker update q-relaxed: all but 1 of each lidar's latest update" in capsys.readouterr().out
    assert main(["config", "check", "--hardware", "hardware/lab.toml", "--calibration", "calibration/lab.toml"]) == 0
    assert "tracker update plain" in capsys.readouterr().out
