"""`hilloc probe`: against the emulated lab, the exact JSON contract and exit codes."""

import json
import socket
import threading
from dataclasses import replace
from pathlib import Path

from hilloc.cli import main
from hilloc.config import load_hardware
from hilloc.devices.natnet import protocol as n
from hilloc.devices.natnet.emulator import EmulatedBody, NatNetEmulator
from hilloc.probe import probe
from hilloc.simulation.scene import Scene

from waiting import wait_until

LIDAR_KEYS = {"port", "model", "firmware", "serial", "health", "scan_mode", "revolutions_per_s", "samples_per_s",
              "dropped_bytes", "background_learned", "bar_candidates_per_scan"}  # fmt: skip


def test_probe_of_the_emulated_lab(tmp_path, capsys):
    out = tmp_path / "probe.json"
    assert main(["probe", "--sim", "--seconds", "4", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "lidars" in printed and "OptiTrack (NatNet)" in printed and "rigid bodies" in printed
    figures = json.loads(out.read_text())
    assert set(figures) == {"lidars", "natnet"} and set(figures["lidars"]) == {"lidar1", "lidar2", "lidar3"}
    for k, lidar in enumerate(figures["lidars"].values()):
        assert set(lidar) == LIDAR_KEYS
        assert lidar["model"].startswith("A1M8") and lidar["firmware"] == "1.29" and lidar["health"] == "Good"
        assert lidar["serial"] == f"{k + 1:02X}" * 16 and lidar["scan_mode"] == "standard"
        assert 5.0 < lidar["revolutions_per_s"] < 6.0 and 1800 < lidar["samples_per_s"] < 2200
        assert lidar["dropped_bytes"] == 0 and lidar["background_learned"] is True
        assert 0 <= lidar["bar_candidates_per_scan"] <= 3  # the bar (when not hidden), now and then a leg
    assert max(lidar["bar_candidates_per_scan"] for lidar in figures["lidars"].values()) >= 0.5
    natnet = figures["natnet"]
    assert set(natnet) == {"server_version", "bodies", "rejected"}
    assert natnet["server_version"] == "3.0" and natnet["rejected"] == 0
    robot = natnet["bodies"]["robot"]
    assert set(robot) == {"frames", "rate_hz", "last"} and robot["frames"] > 200
    assert 110 < robot["rate_hz"] < 130 and len(robot["last"]) == 3


def test_every_rigid_body_and_the_rejected_datagrams_are_shown(tmp_path):
    emulator = NatNetEmulator(Scene(), bodies=(EmulatedBody("robot", 1), EmulatedBody("wand", 7)))
    address, port = emulator.start()
    hardware = load_hardware("hardware/lab.toml")
    hardware = replace(hardware, natnet=replace(hardware.natnet, server=address, command_port=port))
    intruder_done = threading.Event()

    def intrude():
        wait_until(lambda: emulator._clients)  # once the probe's reader is a client of the server
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for client in list(emulator._clients):
                for _ in range(5):
                    s.sendto(n.packet(n.MessageId.FRAME_OF_DATA, n.FrameOfData(1).encode((3, 0))), client)
        intruder_done.set()

    threading.Thread(target=intrude, daemon=True).start()
    try:
        result = probe(hardware, 3.0, {"natnet"})  # time for a loaded machine to connect and take them in
    finally:
        emulator.close()
    assert intruder_done.is_set()
    figures = result.as_json()
    assert figures["lidars"] == {} and set(figures["natnet"]["bodies"]) == {"robot", "wand"}
    assert figures["natnet"]["rejected"] == 5 and not result.failures()


def test_a_device_that_does_not_deliver_is_named_and_exits_1(tmp_path, capsys):
    # hardware/lab.toml names /dev/rplidar-1, which this machine does not have.
    assert not Path("/dev/rplidar-1").exists()
    out = tmp_path / "probe.json"
    assert main(["probe", "--seconds", "1", "--only", "lidar1", "--json", str(out)]) == 1
    err = capsys.readouterr().err
    assert "hilloc probe: lidar1 (/dev/rplidar-1): no scans" in err and "cannot open port" in err
    figures = json.loads(out.read_text())
    assert figures["natnet"] is None and figures["lidars"]["lidar1"]["revolutions_per_s"] is None


def test_bad_config_exits_2(tmp_path, capsys):
    assert main(["probe", "--only", "lidar7"]) == 2
    assert "--only: unknown device 'lidar7'; configured: lidar1, lidar2, lidar3, natnet" in capsys.readouterr().err
    assert main(["probe", "--hardware", str(tmp_path / "none.toml")]) == 2
