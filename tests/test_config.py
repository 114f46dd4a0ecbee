"""Config files: the shipped lab files load; every bad field is one line naming file and field."""

import shutil
from pathlib import Path

import pytest

from hilloc.cli import main
from hilloc.config import ConfigError, load_calibration, load_hardware
from hilloc.simulation import lab

ROOT = Path(__file__).resolve().parents[1]
HARDWARE = ROOT / "hardware" / "lab.toml"
CALIBRATION = ROOT / "calibration" / "lab.toml"


def test_shipped_lab_files_are_the_papers_lab():
    hardware = load_hardware(HARDWARE)
    calibration = load_calibration(CALIBRATION, hardware)
    assert [h.lidar_id for h in hardware.lidars] == ["lidar1", "lidar2", "lidar3"]
    assert hardware.robot_radius_m == lab.ROBOT_RADIUS_M and hardware.natnet.up_axis == "y"
    assert calibration.max_speed_mps == lab.MAX_SPEED_MPS
    for c, pose in zip(calibration.lidars, lab.LIDAR_POSES, strict=True):
        assert (c.x_m, c.y_m) == (pose.x, pose.y)
        assert c.heading_rad == pytest.approx(pose.heading, abs=1e-5)
        assert c.bearing_bound_rad == pytest.approx(lab.BEARING_BOUND_RAD) and c.range_bound_m == lab.RANGE_BOUND_M
    assert "Li et al." in calibration.provenance["source"]


def edited(tmp_path, source: Path, old: str, new: str) -> Path:
    text = source.read_text()
    assert old in text, old
    out = tmp_path / source.parent.name / source.name
    out.parent.mkdir(exist_ok=True)
    out.write_text(text.replace(old, new, 1))
    return out


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('port = "/dev/rplidar-1"', 'port = ""', "lidars[0].port: expected a device path"),
        ('id = "lidar2"', 'id = "lidar1"', "lidars[1].id: expected an id not used by another lidar, got 'lidar1'"),
        ('scan_mode = "standard"', 'scan_mode = "boost"', "lidars[0].scan_mode: expected one of 'standard', 'express'"),
        ('up_axis = "y"', 'up_axis = "x"', "natnet.up_axis: expected one of 'y', 'z', got 'x'"),
        ('robot_body = "robot"', "", "natnet.robot_body: missing; expected the name of the robot's rigid body"),
        ("radius_m = 0.12", "radius_m = -0.1", "robot.radius_m: expected a radius in metres >= 0, got -0.1"),
        (
            "field = [[-2.84, -3.76], [3.16, -3.76], ",
            "field = [",
            "lab.field: expected a polygon of at least 3 [x_m, y_m]",
        ),
        (
            "command_port = 1510",
            "command_port = 70000",
            "natnet.command_port: expected a UDP port (1-65535), got 70000",
        ),
        (
            "command_port = 1510",
            "command_port = 1510\ndata_port = 0",
            "natnet.data_port: expected a UDP port (1-65535), got 0",
        ),
        ("command_port = 1510", "command_port = 1510\ndata_prt = 1600", "natnet.data_prt: unknown key"),
    ],
)
def test_bad_hardware_fields_are_named(tmp_path, old, new, message):
    path = edited(tmp_path, HARDWARE, old, new)
    with pytest.raises(ConfigError) as e:
        load_hardware(path)
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "bearing_bound_deg = 8.05",
            "bearing_bound_deg = -3",
            "lidars[0].bearing_bound_deg: expected a positive angle in degrees below 90, got -3",
        ),
        (
            "range_bound_m = 0.073",
            'range_bound_m = "7 cm"',
            "lidars[0].range_bound_m: expected a distance in metres > 0, got '7 cm'",
        ),
        ("max_speed_mps = 0.10", "max_speed_mps = 0", "robot.max_speed_mps: expected a speed in m/s > 0, got 0"),
        ("heading_deg = 30.711", "", "lidars[0].heading_deg: missing; expected an angle in degrees"),
    ],
)
def test_bad_calibration_fields_are_named(tmp_path, old, new, message):
    path = edited(tmp_path, CALIBRATION, old, new)
    with pytest.raises(ConfigError) as e:
        load_calibration(path)
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value)


def test_a_lidar_without_calibration_is_named(tmp_path):
    path = tmp_path / "lab.toml"
    text = CALIBRATION.read_text()
    path.write_text(text[: text.index('[[lidars]]\nid = "lidar3"')])
    with pytest.raises(ConfigError, match=r"lidars: no calibration for 'lidar3' \(listed in .*hardware/lab.toml\)"):
        load_calibration(path, load_hardware(HARDWARE))


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match=r"nowhere.toml: no such file"):
        load_hardware(tmp_path / "nowhere.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[lab\nname = 1\n")
    with pytest.raises(ConfigError, match=r"broken.toml: not valid TOML: .*line 1"):
        load_hardware(broken)


def test_cli_check_exit_codes(tmp_path, capsys, monkeypatch):
    assert main(["config", "check", "--hardware", str(HARDWARE), "--calibration", str(CALIBRATION)]) == 0
    out = capsys.readouterr().out
    assert "3 lidars" in out and "e_a 8.05 deg" in out
    bad = edited(tmp_path, CALIBRATION, "range_bound_m = 0.073", "range_bound_m = -1")
    assert main(["config", "check", "--hardware", str(HARDWARE), "--calibration", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lidars[0].range_bound_m" in err[0] and "Traceback" not in err[0]
    lab_dir = tmp_path / "lab"  # the defaults are relative to the working directory
    shutil.copytree(ROOT / "hardware", lab_dir / "hardware")
    shutil.copytree(ROOT / "calibration", lab_dir / "calibration")
    monkeypatch.chdir(lab_dir)
    assert main(["config", "check"]) == 0


@pytest.mark.parametrize(
    ("source", "old", "new", "message"),
    [
        (HARDWARE, 'scan_mode = "standard"', 'serail = "0A"\nscan_mode = "standard"',
         "lidars[0].serail: unknown key; did you mean 'serial'?"),
        (HARDWARE, 'server = "127.0.0.1"', 'multicast_grup = "239.255.42.99"\nserver = "127.0.0.1"',
         "natnet.multicast_grup: unknown key; did you mean 'multicast_group'?"),
        (HARDWARE, "[robot]", "[extra]\nanswer = 42\n\n[robot]", "extra: unknown key; known keys: lab, lidars"),
        (CALIBRATION, "range_bound_m = 0.073", "range_bound_m = 0.073\nrange_bonud_m = 0.05",
         "lidars[0].range_bonud_m: unknown key; did you mean 'range_bound_m'?"),
        (CALIBRATION, "max_speed_mps = 0.10", "max_speed_mps = 0.10\nmax_sped = 1", "robot.max_sped: unknown key"),
    ],
)  # fmt: skip
def test_unknown_keys_are_refused_with_a_suggestion(tmp_path, source, old, new, message):
    path = edited(tmp_path, source, old, new)
    with pytest.raises(ConfigError) as e:
        load_hardware(path) if source == HARDWARE else load_calibration(path)
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value) and "\n" not in str(e.value)


def test_hardware_readme_names_the_schemas_keys():
    readme = (ROOT / "hardware" / "README.md").read_text() + (ROOT / "hardware" / "99-hilloc-rplidar.rules").read_text()
    assert "expected_serial" not in readme and "`serial`" in readme
    assert "multicast_group" in readme and "up_axis" in readme


def test_config_check_works_from_any_folder_and_warns_of_missing_ports(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no hardware/ or calibration/ here: the project's files are used
    assert main(["config", "check"]) == 0
    captured = capsys.readouterr()
    assert str(HARDWARE) in captured.out and str(CALIBRATION) in captured.out
    warnings = captured.err.strip().splitlines()
    assert len(warnings) == 3 and warnings[0].startswith("warning: ")
    assert "lidar1: port /dev/rplidar-1 does not exist right now" in warnings[0]
