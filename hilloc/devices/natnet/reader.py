"""A threaded OptiTrack (NatNet 3.0-4.1) reader: rigid-body poses on the lab's floor plane.

Why not natnetclient (0.8.3): it reads the NatNet 2.x frame layout only (per-body
marker arrays, no 3.0 timestamps, no 4.1 per-dataset byte sizes), is multicast-only,
and binds its data socket in a way that may receive no multicast on Linux. The
maintained ``natnet`` package (python-natnet-client) covers 2.x-4.1 but leaves gaps
in the 4.x frame suffix. The codec here (``hilloc.devices.natnet.protocol``) is
checked byte for byte against datagrams captured from Motive 2.1 and round-trips
every version it claims.

Unicast: the reader sends CONNECT from one UDP socket, learns the server's NatNet
version from SERVER_INFO, asks for the model definitions (rigid body names ->
ids), and receives frames on that same socket, sending KEEP_ALIVE every second.
If the server falls silent for ``timeout_s`` it connects again. Multicast:
``multicast_group`` joins the group on the data port for frames (commands still
go unicast).

Trust boundary: only the configured server speaks. Replies must come from its
address and command port; unicast frames from its address and its command or data
port (SERVER_INFO names the data port); multicast frames from its address. Anything
else is counted (``rejected``, the last source in ``last_rejected``) and ignored, as
are undecodable datagrams (``malformed``) and poses that are not finite or whose
orientation is not a unit quaternion (``poses_dropped``). The sockets bind to the
interface that routes to the server (loopback for a loopback server) unless
``local_address`` names one; ``"0.0.0.0"`` binds every interface, on request only.

Axes: Motive streams Y up by default, the floor being its X-Z plane; the lab's
plane is x = X, y = -Z, and the heading is the yaw about +Y. With ``up_axis="z"``
the plane is X-Y and the yaw is about +Z.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from dataclasses import dataclass

from hilloc.devices.natnet import protocol as n
from hilloc.devices.threaded import DeviceReader
from hilloc.frames import MocapFrame, RigidBodyPose


class NatNetError(RuntimeError):
    """The server is unreachable or does not serve what the configuration asks for."""


@dataclass(frozen=True)
class NatNetHealth:
    connected: bool = False
    server_version: str | None = None
    server_name: str | None = None
    local_address: str | None = None  # the address the sockets are bound to
    packets: int = 0
    frames: int = 0
    frames_dropped: int = 0  # queue full
    frames_stale: int = 0  # waited in the socket while this thread did not run: their arrival time is unknown
    frames_missing: int = 0  # gaps in the frame numbers of accepted frames (lost datagrams)
    frames_out_of_sequence: int = 0  # repeated, backward or implausibly far ahead: not counted as gaps
    malformed: int = 0
    rejected: int = 0  # datagrams from anyone but the server
    last_rejected: str | None = None  # "address:port" of the last of them
    poses_dropped: int = 0  # non-finite positions, non-unit orientations
    connects: int = 0
    timeouts: int = 0
    last_error: str | None = None


#: The read loop turns at least every 50 ms (the sockets' timeout): a longer turn is this
#: thread not running (a loaded host), not the server falling silent. The frames that came
#: meanwhile waited in the socket: stamped as read, they would say where the body was up to
#: that long ago is where it is now (the ground truth would be off by the body's motion).
STALLED_S = 0.25

#: No Motive frame rate exceeds this (Hz): a frame number further ahead than this rate allows
#: since the last accepted frame is a corrupted number, not lost frames.
MAX_FRAME_RATE_HZ = 2000.0


class FrameSequence:
    """Counts the frames lost between accepted frames from their numbers, robustly: a number
    at or behind the last one (a repeat, a restart, a corruption) or further ahead than
    ``MAX_FRAME_RATE_HZ`` allows for the time elapsed re-bases the count and adds nothing."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.last_time_s = 0.0
        self.missing = 0
        self.out_of_sequence = 0

    def accept(self, number: int, time_s: float) -> int:
        """The frames missing before this one (0 for the first or an out-of-sequence one)."""
        gap = 0
        if self.last is not None:
            ahead = number - self.last
            plausible = math.ceil(max(0.0, time_s - self.last_time_s) * MAX_FRAME_RATE_HZ) + 1
            if 1 <= ahead <= plausible:
                gap = ahead - 1
            else:
                self.out_of_sequence += 1
        self.last, self.last_time_s = number, time_s
        self.missing += gap
        return gap


def route_to(host: str, port: int) -> str:
    """The local address of the interface the system routes to ``host`` through (no packet is
    sent: connecting a UDP socket only picks the route)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.connect((host, port))
        return probe.getsockname()[0]


def _drain(sock: socket.socket) -> int:
    """Throw away the datagrams waiting in ``sock``; how many there were."""
    count = 0
    sock.setblocking(False)
    try:
        while True:
            try:
                sock.recvfrom(65536)
            except BlockingIOError:
                return count
            count += 1
    finally:
        sock.settimeout(0.05)


def finite_pose(body: n.RigidBody) -> bool:
    """A position and mean error that are numbers, and an orientation that is a rotation."""
    values = (*body.position, *body.orientation, body.mean_error)
    if not all(math.isfinite(v) for v in values):
        return False
    return abs(math.fsum(q * q for q in body.orientation) - 1.0) < 1e-3


def floor_pose(position, orientation, up_axis: str) -> tuple[float, float, float, float]:
    """(x, y, heading, height) on the lab's floor plane from a Motive pose."""
    qx, qy, qz, qw = orientation
    # The body's x axis rotated into the world: first column of the rotation matrix.
    vx = 1 - 2 * (qy * qy + qz * qz)
    vy = 2 * (qx * qy + qz * qw)
    vz = 2 * (qx * qz - qy * qw)
    if up_axis == "y":
        return position[0], -position[2], math.atan2(-vz, vx), position[1]
    if up_axis == "z":
        return position[0], position[1], math.atan2(vy, vx), position[2]
    raise ValueError(f"up_axis must be 'y' or 'z', got {up_axis!r}")


class NatNetReader(DeviceReader[MocapFrame]):
    """Reads motion-capture frames into a bounded queue of ``MocapFrame`` (newest kept)."""

    def __init__(
        self,
        server: tuple[str, int],
        rigid_bodies: tuple[str, ...],
        *,
        up_axis: str = "y",
        local_address: str | None = None,
        multicast_group: str | None = None,
        data_port: int = 1511,
        queue_size: int = 256,
        timeout_s: float = 1.0,
        every_body: bool = False,
        clock=time.monotonic,
    ) -> None:
        """``rigid_bodies`` must all be streamed; ``every_body`` also emits the other rigid
        bodies Motive describes (for ``hilloc probe``)."""
        if up_axis not in ("y", "z"):
            raise ValueError(f"natnet.up_axis must be 'y' or 'z', got {up_axis!r}")
        if not rigid_bodies:
            raise ValueError("natnet.rigid_bodies is empty: name at least the robot's rigid body")
        super().__init__("natnet", NatNetHealth(), queue_size, reconnect_delay_s=0.2)
        self.server = server
        self.rigid_bodies = tuple(rigid_bodies)
        self.up_axis = up_axis
        self.local_address = local_address
        self.multicast_group = multicast_group
        self.data_port = data_port
        self.timeout_s = timeout_s
        self.every_body = every_body
        self.clock = clock
        self._names: dict[int, str] = {}
        self._server_ip: str | None = None
        self._frame_ports: set[int] = set()

    def _connect_and_read(self) -> None:
        sockets = self._open()
        try:
            self._session(*sockets)
        finally:
            for s in sockets:
                s.close()
            self._count(connected=False)

    def _open(self) -> list[socket.socket]:
        try:
            self._server_ip = socket.gethostbyname(self.server[0])
            local = self.local_address or route_to(self._server_ip, self.server[1])
        except OSError as e:
            raise NatNetError(f"NatNet server {self.server[0]}:{self.server[1]}: {e}") from e
        self._count(local_address=local)
        command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        command.bind((local, 0))
        command.settimeout(0.05)
        sockets = [command]
        if self.multicast_group:
            data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            data.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            data.bind(("", self.data_port))
            interface = socket.inet_aton(local)
            membership = struct.pack("4s4s", socket.inet_aton(self.multicast_group), interface)
            data.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
            data.settimeout(0.05)
            sockets.append(data)
        return sockets

    def _request(self, sock: socket.socket, message: n.MessageId, payload: bytes, expect: n.MessageId) -> bytes:
        sock.sendto(n.packet(message, payload), self.server)
        deadline = self.clock() + self.timeout_s
        while self.clock() < deadline and not self._stop.is_set():
            try:
                datagram, source = sock.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError as e:  # e.g. ICMP port unreachable on a closed port
                raise NatNetError(f"NatNet server {self.server[0]}:{self.server[1]}: {e}") from e
            if source != (self._server_ip, self.server[1]):
                self._reject(source)
                continue
            try:
                got, body = n.split_packet(datagram)
            except n.ProtocolError:
                self._count(malformed=1)
                continue
            if got == expect:
                return body
        self._count(timeouts=1)
        raise NatNetError(
            f"NatNet server {self.server[0]}:{self.server[1]} did not answer {message.name} within {self.timeout_s} s"
        )

    def _session(self, command: socket.socket, data: socket.socket | None = None) -> None:
        hello = n.Sender.make("hilloc", (0, 1, 0, 0), (4, 1, 0, 0))
        info = n.ServerInfo.decode(self._request(command, n.MessageId.CONNECT, hello.encode(), n.MessageId.SERVER_INFO))
        version = info.sender.version
        self._frame_ports = {self.server[1], info.data_port}
        if version not in n.SUPPORTED:
            raise NatNetError(
                f"NatNet server {self.server[0]}:{self.server[1]} streams NatNet {version[0]}.{version[1]}; "
                f"hilloc reads {', '.join(f'{a}.{b}' for a, b in n.SUPPORTED)}"
            )
        models = n.ModelDefinitions.decode(
            self._request(command, n.MessageId.REQUEST_MODEL_DEF, b"", n.MessageId.MODEL_DEF), version
        )
        described = models.rigid_bodies()
        missing = [name for name in self.rigid_bodies if name not in described]
        if missing:
            raise NatNetError(
                f"natnet.rigid_bodies: {', '.join(map(repr, missing))} not streamed by Motive; "
                f"it has {', '.join(map(repr, sorted(described))) or 'no rigid bodies'}"
            )
        wanted = described if self.every_body else self.rigid_bodies
        self._names = {described[name].body_id: name for name in wanted}
        self._count(connected=True, connects=1, server_version=f"{version[0]}.{version[1]}",
                    server_name=info.sender.name)  # fmt: skip
        sequence = FrameSequence()
        last_data = last_keep_alive = last_turn = self.clock()
        source = data or command
        while not self._stop.is_set():
            now = self.clock()
            if now - last_turn > STALLED_S:  # stalled between two reads
                self._count(frames_stale=_drain(source))
                last_data = now = self.clock()
            last_turn = now
            if now - last_keep_alive >= 1.0:
                command.sendto(n.packet(n.MessageId.KEEP_ALIVE, b""), self.server)
                last_keep_alive = now
            if now - last_data > self.timeout_s:
                self._count(timeouts=1)
                raise NatNetError(f"NatNet server {self.server[0]}:{self.server[1]}: no frames for {self.timeout_s} s")
            try:
                datagram, sender = source.recvfrom(65536)
            except TimeoutError:
                continue
            received = self.clock()
            if received - now > STALLED_S:  # stalled in the read: this datagram waited too
                self._count(frames_stale=1 + _drain(source))
                last_data = last_turn = self.clock()
                continue
            self._count(packets=1)
            if not self._from_server(sender, multicast=data is not None):
                self._reject(sender)
                continue
            try:
                message, payload = n.split_packet(datagram)
                if message != n.MessageId.FRAME_OF_DATA:
                    continue
                frame = n.FrameOfData.decode(payload, version)
            except n.ProtocolError as e:
                self._count(malformed=1, last_error=f"malformed frame: {e}")
                continue
            last_data = received
            before = sequence.out_of_sequence
            self._count(frames_missing=sequence.accept(frame.frame_number, received),
                        frames_out_of_sequence=sequence.out_of_sequence - before)  # fmt: skip
            self._emit(frame, received)

    def _from_server(self, sender: tuple[str, int], multicast: bool) -> bool:
        """Frames come from the server's address (and, in unicast, one of its ports)."""
        return sender[0] == self._server_ip and (multicast or sender[1] in self._frame_ports)

    def _reject(self, sender: tuple[str, int]) -> None:
        self._count(rejected=1, last_rejected=f"{sender[0]}:{sender[1]}")

    def _emit(self, frame: n.FrameOfData, received: float) -> None:
        bodies = []
        for body in frame.rigid_bodies:
            name = self._names.get(body.body_id)
            if name is None:
                continue
            if not finite_pose(body):
                self._count(poses_dropped=1)
                continue
            x, y, heading, height = floor_pose(body.position, body.orientation, self.up_axis)
            bodies.append(
                RigidBodyPose(name, body.body_id, x, y, heading, height, body.tracking_valid, body.mean_error)
            )
        out = MocapFrame(frame.frame_number, frame.timestamp_s, received, time.time(), tuple(bodies))
        if self._put_newest(out):
            self._count(frames_dropped=1)
        self._count(frames=1)
