"""Opening a Zenoh session the way hilloc uses it: peer mode, explicit endpoints.

Peer to peer, no router or broker. Endpoints come from the ``[transport]`` table (or the
command line); multicast scouting is off unless the table turns it on, and gossip scouting
is off, so a session talks only to the endpoints it was given (loopback in the tests).
"""

from __future__ import annotations

import json
import socket

import zenoh

from hilloc.config import TransportConfig


class TransportError(RuntimeError):
    """A Zenoh session that cannot be opened as configured (names the endpoints)."""


def zenoh_config(listen: tuple[str, ...], connect: tuple[str, ...], multicast_scouting: bool = False) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    config.insert_json5("scouting/gossip/enabled", "false")
    # Keep retrying the endpoints we connect to: a node may start before the service.
    config.insert_json5("connect/timeout_ms", "-1")
    config.insert_json5("connect/exit_on_failure", "false")
    return config


def open_session(transport: TransportConfig) -> zenoh.Session:
    try:
        return zenoh.open(zenoh_config(transport.listen, transport.connect, transport.multicast_scouting))
    except zenoh.ZError as e:
        raise TransportError(
            f"cannot open a Zenoh session (listen {list(transport.listen)}, connect {list(transport.connect)}): {e}"
        ) from None


def free_loopback_endpoint() -> str:
    """A ``tcp/127.0.0.1:PORT`` endpoint on a port free right now (for the emulated lab)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"
