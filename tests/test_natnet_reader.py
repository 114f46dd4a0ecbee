"""The NatNet reader against the Motive emulator: poses, versions, axes, faults, shutdown."""

import dataclasses
import math
import os
import queue
import socket
import struct
import threading
import time

import pytest

from hilloc.devices.natnet import protocol as n
from hilloc.devices.natnet.emulator import EmulatedBody, NatNetEmulator
from hilloc.devices.natnet.protocol import SUPPORTED
from hilloc.devices.natnet.reader import FrameSequence, NatNetReader, floor_pose, route_to
from hilloc.simulation.scene import Scene

from waiting import wait_until


def drain(reader):
    out = []
    while not reader.frames.empty():
        out.append(reader.frames.get_nowait())
    return out


def run(emulator_kwargs=None, reader_kwargs=None, seconds=0.8, during=None):
    """The reader against the emulator for ``seconds`` from its first frame (a loaded machine
    connects late), then ``during``; the frames it took in."""
    emulator = NatNetEmulator(Scene(), **(emulator_kwargs or {}))
    address = emulator.start()
    reader = NatNetReader(address, ("robot",), **(reader_kwargs or {})).start()
    try:
        wait_until(lambda: reader.health().frames)
        time.sleep(seconds)
        if during:
            during(emulator, reader)
    finally:
        reader.stop()
        emulator.close()
    return emulator, reader, drain(reader)


def assert_matches_truth(emulator, frames):
    truth = {row[0]: row for row in emulator.truth_log}
    assert frames
    for f in frames:
        _, _, x, y, heading = truth[f.frame_number]
        body = f.body("robot")
        assert body.tracking_valid
        # float32 on the wire: ~1e-7 relative
        assert abs(body.x_m - x) < 1e-6 and abs(body.y_m - y) < 1e-6
        assert abs(math.remainder(body.heading_rad - heading, 2 * math.pi)) < 1e-6


@pytest.mark.parametrize("version", SUPPORTED)
def test_poses_match_for_every_supported_version(version):
    emulator, reader, frames = run({"version": version})
    assert_matches_truth(emulator, frames)
    assert len(frames) > 0.6 * 120 * 0.8  # ~120 Hz
    h = reader.health()
    assert h.server_version == f"{version[0]}.{version[1]}" and h.malformed == 0 and h.frames_missing == 0
    assert not reader.running and not h.connected


def test_z_up_axes():
    emulator, _, frames = run({"up_axis": "z"}, {"up_axis": "z"})
    assert_matches_truth(emulator, frames)


def test_y_up_maps_the_floor_as_the_captured_motive_frame_shows():
    # The Motive 2.1 capture: rigid body at (0.174, 1.447, -0.734), Y up: 1.447 m high.
    x, y, _, height = floor_pose((0.1744466, 1.4471314, -0.7343040), (0.0, 0.0, 0.0, 1.0), "y")
    assert (x, y, height) == pytest.approx((0.1744466, 0.7343040, 1.4471314))


def test_loss_and_malformed_packets_are_counted_and_survived():
    def faults(emulator, _):
        emulator.loss_probability = 0.2
        emulator.malformed_probability = 0.1
        time.sleep(0.8)

    emulator, reader, frames = run(during=faults)
    h = reader.health()
    assert h.frames_missing > 5 and h.malformed > 3
    assert_matches_truth(emulator, frames)


def test_reconnects_after_the_server_falls_silent():
    def outage(emulator, reader):  # 3 s: silent for longer than the timeout even if the host pauses this process
        emulator.go_silent(3.0)
        time.sleep(3.1)
        drain(reader)
        wait_until(lambda: reader.frames.qsize() > 60)  # back: frames again

    emulator, reader, frames = run(reader_kwargs={"timeout_s": 0.5}, during=outage)
    h = reader.health()
    assert h.timeouts >= 1 and h.connects >= 2
    assert len(frames) > 60
    assert_matches_truth(emulator, frames)


def test_missing_rigid_body_is_named():
    emulator = NatNetEmulator(Scene(), bodies=(EmulatedBody("robot", 1), EmulatedBody("wand", 2)))
    address = emulator.start()
    reader = NatNetReader(address, ("robto",)).start()
    wait_until(lambda: reader.health().last_error)
    reader.stop()
    emulator.close()
    assert "natnet.rigid_bodies: 'robto' not streamed by Motive; it has 'robot', 'wand'" in reader.health().last_error
    assert reader.frames.empty()


def test_unreachable_server_is_named():
    reader = NatNetReader(("127.0.0.1", 9), ("robot",), timeout_s=0.3).start()
    wait_until(lambda: reader.health().last_error)
    reader.stop()
    assert "NatNet server 127.0.0.1:9" in reader.health().last_error
    assert not reader.running


def test_bad_config_is_named():
    with pytest.raises(ValueError, match="natnet.up_axis"):
        NatNetReader(("127.0.0.1", 1510), ("robot",), up_axis="x")
    with pytest.raises(ValueError, match="natnet.rigid_bodies is empty"):
        NatNetReader(("127.0.0.1", 1510), ())


def test_binds_to_the_interface_that_routes_to_the_server_and_zero_on_request():
    assert route_to("127.0.0.1", 1510) == "127.0.0.1"
    _, reader, frames = run(seconds=0.4)
    assert frames and reader.health().local_address == "127.0.0.1"
    _, reader, frames = run(reader_kwargs={"local_address": "0.0.0.0"}, seconds=0.4)
    assert frames and reader.health().local_address == "0.0.0.0"


def test_frames_from_anyone_but_the_server_are_rejected():
    forged = n.FrameOfData(
        frame_number=10**6, rigid_bodies=(n.RigidBody(1, (9.0, 0.25, -9.0), (0.0, 0.0, 0.0, 1.0), 0.0, 1),)
    )
    datagram = n.packet(n.MessageId.FRAME_OF_DATA, forged.encode((3, 0)))

    def third_socket(emulator, _):
        (client,) = emulator._clients
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
            for _ in range(20):
                intruder.sendto(datagram, client)
                time.sleep(0.01)
        time.sleep(0.2)

    emulator, reader, frames = run(seconds=0.4, during=third_socket)
    h = reader.health()
    assert h.rejected == 20 and h.last_rejected.startswith("127.0.0.1:")
    assert all(f.body("robot").x_m != 9.0 for f in frames)
    assert h.frames_missing == 0 and h.frames_out_of_sequence == 0
    assert_matches_truth(emulator, frames)


def _loopback_multicast(group: str, port: int) -> str | None:
    """None if a datagram sent to ``group`` on the loopback interface comes back, else why not."""
    try:
        with (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
        ):
            rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            rx.bind(("", port))
            membership = struct.pack("4s4s", socket.inet_aton(group), socket.inet_aton("127.0.0.1"))
            rx.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
            rx.settimeout(1.0)
            tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
            tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            tx.sendto(b"probe", (group, port))
            rx.recvfrom(16)
    except OSError as e:
        return f"no loopback multicast here ({group}:{port} via 127.0.0.1: {e})"
    return None


def test_multicast_frames_are_taken_from_the_server_only():
    """Motive multicasts frames to the group; a third socket on another address multicasts a
    forged frame to the same group and port: it is counted and dropped, the server's come through."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("", 0))
        port = probe.getsockname()[1]
    group = f"239.255.{os.getpid() % 250}.{port % 250 + 1}"  # this process's own group: no cross-talk
    reason = _loopback_multicast(group, port)
    if reason:
        pytest.skip(reason)
    forged = n.FrameOfData(
        frame_number=10**6, rigid_bodies=(n.RigidBody(1, (9.0, 0.25, -9.0), (0.0, 0.0, 0.0, 1.0), 0.0, 1),)
    )
    datagram = n.packet(n.MessageId.FRAME_OF_DATA, forged.encode((3, 0)))

    def intruder(emulator, reader):  # the reader took in a frame before this
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.2", 0))
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            for _ in range(20):
                sock.sendto(datagram, (group, port))
                time.sleep(0.01)
        time.sleep(0.2)

    emulator, reader, frames = run(
        {"multicast_group": group, "data_port": port},
        {"multicast_group": group, "data_port": port},
        seconds=0.5,
        during=intruder,
    )
    h = reader.health()
    assert emulator.server_info().multicast and h.local_address == "127.0.0.1"
    assert h.rejected == 20 and h.last_rejected.startswith("127.0.0.2:")
    assert all(f.body("robot").x_m != 9.0 for f in frames)
    # Half or more of what the server multicast while the reader listened came through.
    assert len(frames) >= 0.5 * (frames[-1].frame_number - frames[0].frame_number + 1)
    assert h.frames_out_of_sequence == 0
    assert_matches_truth(emulator, frames)


def test_replies_are_taken_from_the_server_only():
    """A forged SERVER_INFO and MODEL_DEF from a third socket arrive first; the reader waits
    for the server's own."""
    real = NatNetEmulator(Scene()).model_definitions().encode((3, 0))
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as server,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder,
    ):
        server.bind(("127.0.0.1", 0))
        server.settimeout(20.0)
        reader = NatNetReader(server.getsockname(), ("robot",), timeout_s=1.0).start()
        try:
            _, client = server.recvfrom(65536)  # CONNECT
            fake = n.ServerInfo(n.Sender.make("Intruder", (9, 9, 0, 0), (3, 0, 0, 0)), 1, 1, False, "0.0.0.0")
            intruder.sendto(n.packet(n.MessageId.SERVER_INFO, fake.encode()), client)
            time.sleep(0.05)
            info = n.ServerInfo(n.Sender.make("Motive", (2, 1, 0, 0), (3, 0, 0, 0)), 1, 1511, False, "0.0.0.0")
            server.sendto(n.packet(n.MessageId.SERVER_INFO, info.encode()), client)
            server.recvfrom(65536)  # REQUEST_MODEL_DEF
            intruder.sendto(n.packet(n.MessageId.MODEL_DEF, b"garbage"), client)
            time.sleep(0.05)
            server.sendto(n.packet(n.MessageId.MODEL_DEF, real), client)
            wait_until(lambda: reader.health().connected)
            h = reader.health()
        finally:
            reader.stop()
    assert h.connected and h.server_name == "Motive" and h.rejected == 2 and h.malformed == 0


class _FaultyPoses(NatNetEmulator):
    """Every third frame's pose is NaN, every fifth has a zero quaternion."""

    def frame(self, number, t, scene_time=None):
        frame = super().frame(number, t, scene_time)
        (body,) = frame.rigid_bodies
        if number % 3 == 0:
            body = dataclasses.replace(body, position=(math.nan, body.position[1], math.inf))
        elif number % 5 == 0:
            body = dataclasses.replace(body, orientation=(0.0, 0.0, 0.0, 0.0))
        return dataclasses.replace(frame, rigid_bodies=(body,))


def test_non_finite_and_non_rotation_poses_are_dropped_and_counted():
    emulator = _FaultyPoses(Scene())
    address = emulator.start()
    reader = NatNetReader(address, ("robot",)).start()
    wait_until(lambda: reader.health().frames >= 60)  # half a second of frames, a third of them faulty
    reader.stop()
    emulator.close()
    frames = drain(reader)
    h = reader.health()
    bodies = [f.body("robot") for f in frames if f.body("robot")]
    assert bodies and all(math.isfinite(b.x_m) and math.isfinite(b.y_m) for b in bodies)
    assert all(f.frame_number % 3 and f.frame_number % 5 for f in frames if f.body("robot"))
    dropped = [f for f in frames if f.body("robot") is None]
    assert dropped and h.poses_dropped == len(dropped)
    assert all(f.frame_number % 3 == 0 or f.frame_number % 5 == 0 for f in dropped)


def test_frames_missing_counts_forward_gaps_of_accepted_frames_only():
    seq = FrameSequence()
    t = 0.0
    for number in (100, 101, 103, 104):  # one lost
        t += 1 / 120
        seq.accept(number, t)
    assert (seq.missing, seq.out_of_sequence) == (1, 0)
    # A corrupted number far ahead, then the stream goes on: nothing counted.
    for number in (2**31 - 1, 105, 106):
        t += 1 / 120
        seq.accept(number, t)
    assert (seq.missing, seq.out_of_sequence) == (1, 2)
    # Backward jumps (a repeat, a restart) add nothing; counting resumes from there.
    for number in (106, 50, 51, 53):
        t += 1 / 120
        seq.accept(number, t)
    assert (seq.missing, seq.out_of_sequence) == (2, 4)
    # After a real outage of 1 s, a jump of 120 frames is plausible and counted.
    seq.accept(53 + 121, t + 1.0)
    assert seq.missing == 2 + 120


def test_a_stalled_reader_thread_is_not_a_silent_server_and_stamps_nothing_late():
    """The host does not run the reader's thread for 1.5 s (here: handing on a frame stalls it).
    That is not the server falling silent: no timeout, no reconnection (which lost a second or
    more of ground truth). The frames that waited in the socket meanwhile are left out and
    counted: stamped as read, they would put the body where it was up to 1.5 s before."""

    class Stalling(queue.Queue):
        stall = threading.Event()

        def put_nowait(self, item):
            if self.stall.is_set():
                self.stall.clear()
                time.sleep(1.5)
            super().put_nowait(item)

    emulator = NatNetEmulator(Scene())
    address = emulator.start()
    reader = NatNetReader(address, ("robot",))
    reader.frames = Stalling()  # unbounded: every frame handed on is kept
    reader.start()
    try:
        wait_until(lambda: reader.health().frames >= 10)
        Stalling.stall.set()
        wait_until(lambda: reader.health().frames >= 250)  # the stall and about 2 s on
    finally:
        reader.stop()
        emulator.close()
    h = reader.health()
    assert h.timeouts == 0 and h.connects == 1 and h.frames_stale > 100, h  # 1.5 s at 120 Hz
    delays = [f.t_received_s - f.server_time_s for f in drain(reader)]
    assert len(delays) >= 250 and max(delays) - min(delays) < 0.5  # every frame stamped as it came
