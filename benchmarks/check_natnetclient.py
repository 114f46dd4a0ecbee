"""Does natnetclient 0.8.3 read what Motive 2.x/3.x (NatNet 3.0+) streams? (run by hand)

    pip install natnetclient==0.8.3 && python benchmarks/check_natnetclient.py

natnetclient only listens on multicast, which a test here must not send, so this feeds
frames from hilloc's NatNet emulator to natnetclient's own parser (``NatClient.get_data``)
through a stand-in for its data socket, and compares the rigid body it reports with the
emulated truth, for NatNet 2.x-shaped expectations and for each version hilloc supports.
"""

from __future__ import annotations

from natnetclient.natnet import NatClient, NatPacket
from natnetclient.tracker import RigidBody

from hilloc.devices.natnet import protocol as n
from hilloc.devices.natnet.emulator import NatNetEmulator
from hilloc.simulation.scene import Scene


class _Socket:
    def __init__(self, datagram: bytes) -> None:
        self.datagram = datagram

    def recv(self) -> NatPacket:
        return NatPacket(self.datagram)


def main() -> None:
    emulator = NatNetEmulator(Scene())
    for version in n.SUPPORTED:
        emulator.version = version
        frame = emulator.frame(1, 12.0)
        datagram = n.packet(n.MessageId.FRAME_OF_DATA, frame.encode(version))
        client = object.__new__(NatClient)  # its parser without its multicast sockets
        client.natnet_version = (*version, 0, 0)
        client.marker_sets, client.rigid_bodies, client.rigid_bodies_by_id, client.labeled_markers = {}, {}, {}, {}
        body = RigidBody(name="robot", id=frame.rigid_bodies[0].body_id)
        client.rigid_bodies_by_id[body.id] = body
        client.data_sock = _Socket(datagram)
        try:
            client.get_data()
            outcome = f"position {tuple(round(v, 4) for v in body.position)}, error field {body.error}"
        except Exception as e:  # noqa: BLE001 - the point is to see how it fails
            outcome = f"fails: {type(e).__name__}: {e}"
        truth = tuple(round(v, 4) for v in frame.rigid_bodies[0].position)
        print(f"NatNet {version[0]}.{version[1]}: truth {truth}; natnetclient {outcome}")


if __name__ == "__main__":
    main()
