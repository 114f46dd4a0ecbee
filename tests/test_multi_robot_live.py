"""`hilloc live --sim --sim-robots 3`: three robots, each its own bar and rigid body, tracked at
once through the real readers, detector and the latent correspondence across robots; the raw
log replays to the same sets; per-robot counts in the summary and entities in Rerun."""

import json
import warnings

import pytest

from hilloc.cli import main
from hilloc.config import ConfigError, load_hardware
from hilloc.live.recording import read_recording
from hilloc.live.service import replay

rerun_chunk = pytest.importorskip("rerun.chunk")


@pytest.fixture(scope="module")
def three_robots(tmp_path_factory):
    out = tmp_path_factory.mktemp("robots")
    code = main(["live", "--sim", "--sim-robots", "3", "--duration", "12", "--viewer", "none", "--recordings",
                 str(out), "--session", "three"])  # fmt: skip
    return code, out


def test_every_robot_is_in_its_set_at_every_checked_step(three_robots):
    code, out = three_robots
    assert code == 0
    steps = [m.payload for m in read_recording(out / "three.mcap") if m.topic == "/estimate/step"]
    assert len(steps) > 40 and set(steps[-1]["marker_sets"]) == {"robot", "robot2", "robot3"}


def test_the_log_replays_to_the_same_sets_with_per_robot_counts(three_robots, tmp_path):
    _, out = three_robots
    summary_json = tmp_path / "summary.json"
    summary, computed, recorded, report = replay(out / "three.mcap", tmp_path / "r.rrd", summary_json=summary_json)
    assert report.error is None and computed == recorded
    data = json.loads(summary_json.read_text())
    assert set(data["robots"]) == {"robot", "robot2", "robot3"}
    assert data["checked"] > 30 and data["contained"] == data["checked"]
    for counts in data["robots"].values():
        assert counts["checked"] >= data["checked"] and counts["contained"] == counts["checked"]


def test_rerun_shows_every_robot(three_robots):
    _, out = three_robots
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paths = {c.entity_path for c in rerun_chunk.RrdReader(out / "three.rrd").stream()}
    for name in ("robot", "robot2", "robot3"):
        assert {f"/world/robots/{name}/marker_set", f"/world/robots/{name}/truth",
                f"/plots/containment/{name}/marker"} <= paths  # fmt: skip


def test_robots_tables_are_checked(tmp_path, capsys):
    from pathlib import Path

    hardware = Path(__file__).resolve().parents[1] / "hardware" / "lab.toml"
    path = tmp_path / "lab.toml"
    path.write_text(hardware.read_text() + '\n[[robots]]\nname = "a"\nspeed = 1\n')
    with pytest.raises(ConfigError, match=r"robots\[0\]\.speed: unknown key; expected one of name"):
        load_hardware(path)
    path.write_text(hardware.read_text() + '\n[[robots]]\nname = "a"\nstart = [1, 0, 0, 1]\n')
    with pytest.raises(ConfigError, match=r"robots\[0\]\.start: expected a box"):
        load_hardware(path)
    path.write_text(hardware.read_text() + '\n[[robots]]\nname = "a"\n[[robots]]\nname = "b"\nmax_speed_mps = 0.2\n')
    robots = load_hardware(path).robots
    assert [(r.name, r.max_speed_mps, r.radius_m) for r in robots] == [("a", None, 0.12), ("b", 0.2, 0.12)]
    assert main(["live", "--sim-robots", "2", "--duration", "1", "--hardware", str(hardware)]) == 2
    assert "--sim-robots: only with --sim" in capsys.readouterr().err


def test_the_live_summary_json_has_each_robots_counts():
    from pathlib import Path

    from hilloc.live.multi_robot import MultiRobotSummary, RobotCounts

    robots = {"a": RobotCounts(checked=3, contained=3), "b": RobotCounts(checked=3)}
    summary = MultiRobotSummary(rrd_path=Path("x.rrd"), log_path=None, robots=robots)
    data = summary.live_json()
    assert set(data) == {"steps", "checked", "contained", "set_age_ms", "step_ms", "dropped", "robots"}
    assert data["robots"]["a"]["contained"] == 3 and data["robots"]["b"]["contained"] == 0
