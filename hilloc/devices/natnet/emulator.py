"""A Motive (NatNet server) emulator on UDP: command port, model definitions, 120 Hz frames.

It answers CONNECT with SERVER_INFO, REQUEST_MODEL_DEF with MODEL_DEF, ECHO_REQUEST
with ECHO_RESPONSE and KEEP_ALIVE silently, and streams FRAME_OF_DATA in unicast to
every client that connected (to the address the client's CONNECT came from, as
Motive does for unicast clients) until it has not heard from the client for
``client_timeout_s``; with ``multicast_group`` it streams them instead to that group
and ``data_port`` from a data socket of its own, on the loopback interface
(IP_MULTICAST_IF 127.0.0.1, IP_MULTICAST_LOOP), and says so in SERVER_INFO. Rigid
bodies come from a ``Scene`` at each frame's time, placed in Motive's axes (Y up by
default: the floor is the X-Z plane, lab y = -Z).
Faults: packet loss, malformed (truncated) datagrams, a stopped server.
"""

from __future__ import annotations

import contextlib
import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from hilloc.devices.natnet import protocol as n
from hilloc.simulation.scene import Scene

CLOCK_FREQUENCY_HZ = 3312787  # Motive 2.1's high-resolution clock, from the captured server info


@dataclass(frozen=True)
class EmulatedBody:
    """A rigid body Motive tracks: name, id, height of its pivot above the floor, and which
    part of the scene it follows (the robot)."""

    name: str
    body_id: int
    height_m: float = 0.25
    robot: int = 0  # which of the scene's robots it is on (``Scene.robot_pose``)


def motive_pose(x: float, y: float, heading: float, height: float, up_axis: str) -> tuple[tuple, tuple]:
    """Lab floor pose -> Motive position and quaternion (qx, qy, qz, qw)."""
    half = heading / 2
    if up_axis == "y":
        return (x, height, -y), (0.0, math.sin(half), 0.0, math.cos(half))
    if up_axis == "z":
        return (x, y, height), (0.0, 0.0, math.sin(half), math.cos(half))
    raise ValueError(f"up_axis must be 'y' or 'z', got {up_axis!r}")


class NatNetEmulator:
    """One emulated Motive server on 127.0.0.1. ``start()`` returns (address, command port)."""

    def __init__(
        self,
        scene: Scene,
        bodies: tuple[EmulatedBody, ...] = (EmulatedBody("robot", 1),),
        version: n.Version = (3, 0),
        rate_hz: float = 120.0,
        up_axis: str = "y",
        client_timeout_s: float = 5.0,
        seed: int = 0,
        clock=time.monotonic,
        truth_log_length: int | None = None,
        multicast_group: str | None = None,
        data_port: int = 1511,
    ) -> None:
        if version not in n.SUPPORTED:
            raise ValueError(f"NatNet version {version} is not one of {n.SUPPORTED}")
        self.scene = scene
        self.bodies = bodies
        self.version = version
        self.rate_hz = rate_hz
        self.up_axis = up_axis
        self.client_timeout_s = client_timeout_s
        self.clock = clock
        self.loss_probability = 0.0
        self.malformed_probability = 0.0
        self._silent_until = 0.0
        self._rng = np.random.default_rng(seed)
        self._clients: dict[tuple[str, int], float] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._socket: socket.socket | None = None
        self.multicast_group = multicast_group
        self.data_port = data_port
        self._data_socket: socket.socket | None = None  # multicast frames leave from here
        self._threads: list[threading.Thread] = []
        self._t0 = clock()
        self.frames_sent = 0
        #: (frame number, shared-clock time, lab x, y, heading) of the robot, for tests; the
        #: newest ``truth_log_length`` (None: all).
        self.truth_log: deque[tuple[int, float, float, float, float]] = deque(maxlen=truth_log_length)

    # ----- life cycle -----------------------------------------------------------------------
    def start(self) -> tuple[str, int]:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.05)
        self._socket = sock
        if self.multicast_group:
            data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            data.bind(("127.0.0.1", 0))
            data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
            data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
            self._data_socket = data
        self._threads = [
            threading.Thread(target=self._serve_commands, name="natnet-emulator-commands", daemon=True),
            threading.Thread(target=self._stream, name="natnet-emulator-stream", daemon=True),
        ]
        for t in self._threads:
            t.start()
        return self.address

    @property
    def address(self) -> tuple[str, int]:
        assert self._socket is not None, "start() the emulator first"
        return self._socket.getsockname()

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5)
        for sock in (self._socket, self._data_socket):
            if sock:
                sock.close()

    def __enter__(self) -> NatNetEmulator:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def go_silent(self, duration_s: float) -> None:
        """Answer nothing and stream nothing for ``duration_s`` (Motive closed or the network down)."""
        self._silent_until = self.clock() + duration_s

    # ----- packets --------------------------------------------------------------------------
    def server_info(self) -> n.ServerInfo:
        sender = n.Sender.make("Motive", (2, 1, 0, 0), (*self.version, 0, 0))
        if self.multicast_group:
            return n.ServerInfo(sender, CLOCK_FREQUENCY_HZ, self.data_port, True, self.multicast_group)
        return n.ServerInfo(sender, CLOCK_FREQUENCY_HZ, self.address[1], False, "239.255.42.99")

    def model_definitions(self) -> n.ModelDefinitions:
        return n.ModelDefinitions(
            tuple(
                n.RigidBodyDescription(b.name, b.body_id, -1, (0.0, 0.0, 0.0), ((0.05, 0.0, 0.0),), (0,))
                for b in self.bodies
            )
        )

    def frame(self, number: int, t: float, scene_time: float | None = None) -> n.FrameOfData:
        """The frame at server time t (seconds since start); the scene is sampled at
        ``scene_time`` (the emulators' shared clock; default t)."""
        at = t if scene_time is None else scene_time
        bodies = []
        for b in self.bodies:
            pose = self.scene.robot_pose(b.robot, at) if b.robot else self.scene.robot(at)
            position, orientation = motive_pose(pose.x, pose.y, pose.heading, b.height_m, self.up_axis)
            bodies.append(n.RigidBody(b.body_id, position, orientation, 0.0002, 1))
        ticks = int(t * CLOCK_FREQUENCY_HZ)
        return n.FrameOfData(
            frame_number=number,
            rigid_bodies=tuple(bodies),
            timestamp_s=t,
            camera_mid_exposure_ticks=ticks,
            data_received_ticks=ticks + 100,
            transmit_ticks=ticks + 200,
        )

    # ----- threads --------------------------------------------------------------------------
    def _serve_commands(self) -> None:
        while not self._stop.is_set():
            try:
                datagram, client = self._socket.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            if self.clock() < self._silent_until:
                continue
            try:
                message, payload = n.split_packet(datagram)
            except n.ProtocolError:
                continue
            with self._lock:
                self._clients[client] = self.clock()
            if message == n.MessageId.CONNECT:
                self._send(n.packet(n.MessageId.SERVER_INFO, self.server_info().encode()), client)
            elif message == n.MessageId.REQUEST_MODEL_DEF:
                self._send(n.packet(n.MessageId.MODEL_DEF, self.model_definitions().encode(self.version)), client)
            elif message == n.MessageId.ECHO_REQUEST:
                request = n.EchoRequest.decode(payload)
                now_ticks = int((self.clock() - self._t0) * CLOCK_FREQUENCY_HZ)
                reply = n.EchoResponse(request.client_timestamp, now_ticks)
                self._send(n.packet(n.MessageId.ECHO_RESPONSE, reply.encode()), client)
            elif message == n.MessageId.KEEP_ALIVE:
                pass
            elif message == n.MessageId.DISCONNECT:
                with self._lock:
                    self._clients.pop(client, None)
            else:
                self._send(n.packet(n.MessageId.UNRECOGNIZED_REQUEST, b""), client)

    def _stream(self) -> None:
        number = 0
        next_time = self.clock()
        while not self._stop.is_set():
            now = self.clock()
            if now < next_time:
                time.sleep(min(next_time - now, 0.005))
                continue
            next_time += 1.0 / self.rate_hz
            number += 1
            t = now - self._t0
            if now < self._silent_until:
                continue
            # The scene runs on the shared clock (as the lidar emulators' do); the frame's own
            # timestamp counts from the server's start, as Motive's does.
            frame = self.frame(number, t, scene_time=now)
            pose = self.scene.robot(now)
            self.truth_log.append((number, now, pose.x, pose.y, pose.heading))
            datagram = n.packet(n.MessageId.FRAME_OF_DATA, frame.encode(self.version))
            if self.multicast_group:
                clients = [(self.multicast_group, self.data_port)]
            else:
                with self._lock:
                    clients = [c for c, seen in self._clients.items() if now - seen < self.client_timeout_s]
            for client in clients:
                if self._rng.random() < self.loss_probability:
                    continue
                out = datagram
                if self._rng.random() < self.malformed_probability:
                    out = datagram[: int(self._rng.integers(4, len(datagram)))]
                self._send(out, client, self._data_socket or self._socket)
            self.frames_sent += 1

    def _send(self, datagram: bytes, client: tuple[str, int], sock: socket.socket | None = None) -> None:
        with contextlib.suppress(OSError):
            (sock or self._socket).sendto(datagram, client)
