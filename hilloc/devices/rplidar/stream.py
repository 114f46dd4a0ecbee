"""Scan byte streams -> measurements; resynchronisation delivers only what the protocol can tell is sent.

Pure: bytes in, samples out, no clock and no I/O. Each sample carries its stream
position (bytes since the scan's response descriptor) so the reader can stamp it.

Standard scans (5-byte nodes) carry little redundancy: two check bits and an angle
below 360 deg pass by chance for 18 % of random 5-byte windows. So a node is
delivered only when both of its ends are confirmed:

* its start: it begins right after the descriptor, or right after a delivered
  node, or right after the first node of a new run (after a resync, a run of
  ``RESYNC_CONFIRM_NODES`` + 1 valid, continuous nodes; its first nodes may be
  garbage that happens to line up, so ``RESYNC_BOUNDARY_NODES`` of them only mark
  the boundary and are not delivered);
* its end: the two nodes after it are valid and continuous with it, or the one
  after it is and its range is within ``TAIL_RANGE_STEP_M`` of the node before
  (the last node before a garbage run may have garbage for distance bytes).

"Continuous" is what a spinning head produces: the angle steps by
``-MAX_ANGLE_BACK_DEG .. MAX_ANGLE_STEP_DEG`` from one node to the next, and a
node with the start flag lies within ``START_FLAG_WINDOW_DEG`` of 0 deg and follows
one without it. A new run must also continue the angle sequence of the last node
delivered: with g bytes between them, at most g // 5 sent nodes were lost, so its
head lies at most (g // 5 + 1) steps ahead of it, and not behind it by more than
one step's jitter (replayed bytes of earlier nodes are not a new run).

What this guarantees, and what it cannot. Call a 5-byte window *forged* if its three
header bytes (flags and angle) are not those of a sent node at that node's own place
on the wire: garbage, or sent bytes off their place (shifted or replayed). Take a
stream of sent nodes with garbage inserted anywhere. A delivered sample X that was
never sent is either forged itself, or has a sent node's header with garbage for its
distance bytes, and then the window right after it starts inside the garbage and is
forged. Both lie in X's confirmation chain, so an invented sample needs **one forged
window that passes both check bits and the angle range and continues the angle
sequence from the window before it and into the window after it**; the exceptions
are a forged first node right after the descriptor (into the window after it only)
and the fallback above (the forged window after X continues from X only, and X's
range is within ``TAIL_RANGE_STEP_M`` of the node before X). After a resync the
boundary nodes are what gives a forged head a window before it. No rule over the
bytes can do better than one window: 5 bytes that pass the checks and lie between
the angles of their neighbours are, byte for byte, a node a device sends (an extra
node could be told from the step between nodes only if the angle jitter were below a
quarter of that step; the emulated A1 steps 1 deg with +-1 deg of bearing noise), so
rejecting them rejects real nodes; an adversary, or a replay of the last node, forges
such a window at will. Zero invented samples is therefore not
provable for an arbitrary stream. For uniformly random garbage bytes a forged window
passes with probability at most 1/4 x (9 deg / 512 deg) = 4.4e-3. Only a run of exactly
5 bytes needs just one: a run of 5k bytes needs k forged windows in a row, and any other
length moves the grid, so the chain breaks and the new run's boundary nodes and first
node must all be forged (``benchmarks/bench_rplidar_garbage.py --decoder-events``, 3 x
100 000 runs each: 6e-5 to 9e-5 invented samples per random run of 1-40 bytes, 3.3e-3 to
3.6e-3 per run of exactly 5, 1e-5 to 3e-5 per run of 10, 1.7e-3 to 2.2e-3 per replay of
recently sent bytes).

What it costs (same benchmark: of the intact nodes 3, 2, 1 before a run 100 %, 98.6 %,
39.6 % are delivered, of those 1, 2, 3 after it 0 %, 15 %, 100 %): the intact node just
before a garbage run is delivered only when the garbage begins inside the next node's
distance bytes (that node's header still follows it; the fallback above). When the
garbage begins at a node boundary or in a header, the window before the break reads
the same whether its distance bytes were sent or are garbage that began right after
its header, which happens in 2 runs of 5: delivering it would deliver those garbage
distances. After a resync the first ``RESYNC_BOUNDARY_NODES`` nodes only mark the
boundary; with one boundary node, a run that ends 1-2 bytes into a node leaves a head
with a garbage flag byte that passes often (measured: 3.3e-4 invented samples per
random run instead of 6.7e-5, for one more node delivered after each run).

Express scans (84-byte capsules) have 16 bits of sync and checksum; as in
Slamtec's SDK a capsule's 32 samples are decoded with the next capsule's start
angle, and the chain is reset by any bad byte or capsule: samples come only from
two capsules that were adjacent on the wire, both valid, start angles below
360 deg and at most ``MAX_CAPSULE_SPAN_DEG`` apart.
"""

from __future__ import annotations

from dataclasses import dataclass

from hilloc.devices.rplidar import protocol as p

#: Largest forward angle step between consecutive standard nodes: an A1 at 10 Hz and
#: 2 k samples/s steps 1.8 deg; the rest is room for bearing noise.
MAX_ANGLE_STEP_DEG = 6.0
#: Largest backward step (bearing noise of two neighbours in opposite directions).
MAX_ANGLE_BACK_DEG = 3.0
#: A node flagged as the start of a revolution lies this close to 0 deg.
START_FLAG_WINDOW_DEG = 10.0
#: Largest angle two consecutive capsules' start angles may differ by (32 samples at
#: 4 k samples/s are 29 deg at 10 Hz).
MAX_CAPSULE_SPAN_DEG = 60.0

#: Nodes after a resync candidate that must line up before it is taken: a view of real
#: nodes shifted by 1-4 bytes passes one node's checks often (the angle's high byte in
#: place of the flags, smooth distances in place of the angle), but rarely six in a row.
RESYNC_CONFIRM_NODES = 6
#: Nodes at the head of a new run that only mark its boundary (one garbage window passes
#: for a node continuous with the next about one time in 300; two in a row, 1e-5).
RESYNC_BOUNDARY_NODES = 2
#: The last node before a break is kept only within this range of the node before it (m).
TAIL_RANGE_STEP_M = 0.1

_STEP_Q6 = round(MAX_ANGLE_STEP_DEG * 64)
_BACK_Q6 = round(MAX_ANGLE_BACK_DEG * 64)
_START_Q6 = round(START_FLAG_WINDOW_DEG * 64)
_SPAN_Q6 = round(MAX_CAPSULE_SPAN_DEG * 64)
_TAIL_RANGE_Q2 = round(TAIL_RANGE_STEP_M * 4000)


@dataclass(frozen=True)
class Sample:
    """One decoded measurement: device units (clockwise degrees, millimetres) and the stream
    position (bytes) at which its data was complete."""

    start: bool
    quality: int
    angle_deg: float
    distance_mm: float
    position: float


def _node_fields(buf: bytearray, i: int) -> tuple[bool, int] | None:
    """(start flag, angle q6) of a node passing the protocol's checks, else None."""
    if not p.ScanNode.is_valid_frame(buf, i):
        return None
    angle_q6 = (buf[i + 1] >> 1) | (buf[i + 2] << 7)
    if angle_q6 >= p.FULL_TURN_Q6:
        return None
    return bool(buf[i] & 1), angle_q6


def _continuous(before: tuple[bool, int], after: tuple[bool, int]) -> bool:
    step = (after[1] - before[1]) % p.FULL_TURN_Q6
    if step > p.FULL_TURN_Q6 // 2:
        step -= p.FULL_TURN_Q6
    if not -_BACK_Q6 <= step <= _STEP_Q6:
        return False
    if not after[0]:
        return True
    # a start flag comes once a turn, near 0 deg: never on two nodes in a row
    return not before[0] and min(after[1], p.FULL_TURN_Q6 - after[1]) <= _START_Q6


def _continues_across_gap(before: tuple[bool, int], after: tuple[bool, int], gap_bytes: int) -> bool:
    """Whether ``after`` can be a sent node that followed the sent node ``before`` with
    ``gap_bytes`` on the wire between them. The gap holds at most ``gap_bytes // 5`` sent nodes,
    so the head turned by at most that many steps plus one, each at most ``MAX_ANGLE_STEP_DEG``;
    and it never turned back by more than one step's jitter (``MAX_ANGLE_BACK_DEG``)."""
    ahead_q6 = (gap_bytes // p.ScanNode.SIZE + 1) * _STEP_Q6
    if ahead_q6 + _BACK_Q6 >= p.FULL_TURN_Q6:
        return True
    forward = (after[1] - before[1]) % p.FULL_TURN_Q6
    return forward <= ahead_q6 or forward >= p.FULL_TURN_Q6 - _BACK_Q6


class StandardScanStream:
    """Standard-scan nodes from a byte stream that starts right after the SCAN descriptor."""

    def __init__(self) -> None:
        self.bytes_dropped = 0
        self.resyncs = 0
        self._buffer = bytearray()
        self._base = 0  # stream position of _buffer[0]
        self._next = 0  # position where the next node starts if the stream is aligned
        self._last: tuple[bool, int] | None = None  # the node delivered last, ending at _next
        self._last_distance_q2 = 0
        self._scan = 0  # position of the next candidate node

    @property
    def position(self) -> int:
        """Bytes fed so far."""
        return self._base + len(self._buffer)

    @staticmethod
    def _chain(buf: bytearray, i: int, ahead: int, before: tuple[bool, int] | None) -> bool:
        """Whether the node at i and the ``ahead`` nodes after it are valid and continuous
        (with ``before`` too, when given)."""
        previous = before
        for k in range(ahead + 1):
            fields = _node_fields(buf, i + k * p.ScanNode.SIZE)
            if fields is None or (previous is not None and not _continuous(previous, fields)):
                return False
            previous = fields
        return True

    def _range_close(self, buf: bytearray, i: int) -> bool:
        distance_q2 = buf[i + 3] | (buf[i + 4] << 8)
        if distance_q2 == 0 or self._last_distance_q2 == 0:
            return distance_q2 == self._last_distance_q2
        return abs(distance_q2 - self._last_distance_q2) <= _TAIL_RANGE_Q2

    def feed(self, data: bytes) -> list[Sample]:
        buf = self._buffer
        buf += data
        size = p.ScanNode.SIZE
        samples: list[Sample] = []
        i = self._scan - self._base
        while True:
            aligned = self._base + i == self._next
            if aligned and self._last is not None:
                if len(buf) - i < 3 * size:
                    break
                # The node after this one confirms where this one ends; if the node after that
                # does not line up, this may be the last node before a garbage run whose
                # distance bytes are garbage already: take it only if its range is plausible.
                ok = self._chain(buf, i, 2, self._last) or (
                    self._chain(buf, i, 1, self._last) and self._range_close(buf, i)
                )
                if not ok:
                    i += 1
                    continue
            else:
                if len(buf) - i < (RESYNC_CONFIRM_NODES + 1) * size:
                    break
                if not self._chain(buf, i, RESYNC_CONFIRM_NODES, None):
                    i += 1
                    continue
                if (
                    not aligned
                    and self._last is not None
                    and not _continues_across_gap(self._last, _node_fields(buf, i), self._base + i - self._next)
                ):
                    i += 1  # a run that does not continue the angle sequence: replayed or garbage
                    continue
                if not aligned:
                    # A new run: its first node's start is not confirmed (it may begin with
                    # garbage that passes for a node continuous with the next), so its first
                    # RESYNC_BOUNDARY_NODES only mark the boundary and are not delivered.
                    boundary = i + (RESYNC_BOUNDARY_NODES - 1) * size
                    self.bytes_dropped += self._base + boundary + size - self._next
                    self.resyncs += 1
                    self._next = self._base + boundary + size
                    self._last = _node_fields(buf, boundary)
                    self._last_distance_q2 = buf[boundary + 3] | (buf[boundary + 4] << 8)
                    i = boundary + size
                    continue
            here = _node_fields(buf, i)
            start = self._base + i
            if start != self._next:
                self.bytes_dropped += start - self._next
                self.resyncs += 1
            node = p.ScanNode.decode(buf, i)
            samples.append(Sample(node.start, node.quality, node.angle_deg, node.distance_mm, start + size))
            self._next = start + size
            self._last = here
            self._last_distance_q2 = node.distance_q2
            i += size
        self._scan = self._base + i
        keep_from = i
        del buf[:keep_from]
        self._base += keep_from
        return samples


class ExpressScanStream:
    """Legacy express capsules from a byte stream that starts right after the descriptor."""

    def __init__(self) -> None:
        self.bytes_dropped = 0
        self.resyncs = 0
        self.chain_resets = 0
        self._buffer = bytearray()
        self._base = 0
        self._next = 0  # where the next capsule starts if the stream is aligned
        self._previous: tuple[p.ExpressCapsule, int] | None = None  # capsule, end position

    @property
    def position(self) -> int:
        return self._base + len(self._buffer)

    def feed(self, data: bytes) -> list[Sample]:
        buf = self._buffer
        buf += data
        size = p.ExpressCapsule.SIZE
        samples: list[Sample] = []
        i = 0
        while len(buf) - i >= size:
            capsule = self._capsule_at(buf, i)
            if capsule is None:
                i += 1
                continue
            start = self._base + i
            if start != self._next:
                self.bytes_dropped += start - self._next
                self.resyncs += 1
            end = start + size
            previous = self._previous
            if capsule.new_scan or previous is None or previous[1] != start or not self._span_ok(previous[0], capsule):
                if previous is not None:
                    self.chain_resets += 1  # the previous capsule's samples need this one: lost
            else:
                nodes = p.capsule_nodes(previous[0], capsule)
                for k, n in enumerate(nodes):
                    position = previous[1] + (end - previous[1]) * k / len(nodes)
                    samples.append(Sample(n.start, n.quality, n.angle_deg, n.distance_mm, position))
            self._previous = (capsule, end)
            self._next = end
            i += size
        del buf[:i]
        self._base += i
        return samples

    @staticmethod
    def _capsule_at(buf: bytearray, i: int) -> p.ExpressCapsule | None:
        if not p.ExpressCapsule.is_valid_frame(buf, i):
            return None
        try:
            return p.ExpressCapsule.decode(buf, i)
        except p.ProtocolError:  # start angle out of range
            return None

    @staticmethod
    def _span_ok(previous: p.ExpressCapsule, current: p.ExpressCapsule) -> bool:
        return (current.start_angle_q6 - previous.start_angle_q6) % p.FULL_TURN_Q6 <= _SPAN_Q6
