"""Ground truth as evidence: OptiTrack frames cleaned of what is not a measurement, and a
containment judge that stays sound however sparse the truth is (pure: no I/O, no clock).

Cleaning (``TruthFilter``): a frame of the body counts only if Motive tracked it
(``tracking_valid``), its pose is finite, its time is later than the last one kept, and it
is not a *frozen* repeat. While Motive has lost a body it keeps sending the last pose, bit
for bit, and then jumps (seen: 2.9 s frozen, then 75 mm): a pose identical to the previous
frame's (x, y, heading, height) is such a repeat, not a measurement at its own time, and is
left out (counted), so neither the judge nor ``speed_bound`` sees a robot standing still
and then teleporting. Real tracking never repeats a float32 pose exactly: its jitter moves
the last bits of every coordinate.

Judging (``judge``): between two truth frames p0 (time t0) and p1 (t1) the robot can be only
in the lens D = B(p0, v_max (t - t0)) ∩ B(p1, v_max (t1 - t)). The check is made on the
**reachable set**, not on an interpolated point:

- *inside* when all of D is inside the set (the marker set P1; for the body set, the
  robot disk around every point of D),
- *outside* when none of D is (a proven violation),
- *undecided* otherwise (the truth is too sparse at that time to tell; counted apart).

Each of the two disks holds D, so a disk inside the set proves *inside* and a disk that
misses it proves *outside*; both tests use the signed distance to a convex polygon, which
is 1-Lipschitz. Decided with exact rational arithmetic on the float vertices and
coordinates (no tolerance near the guard). With 120 Hz truth the disks have radii under a
millimetre and the judge reduces to the point test; with 4 Hz truth at 0.1 m/s they are up
to ~2 cm and near-boundary steps become undecided instead of wrongly "inside".
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from fractions import Fraction

from hilloc.frames import MocapFrame, RigidBodyPose

INSIDE, OUTSIDE, UNDECIDED = "inside", "outside", "undecided"


@dataclass
class TruthCounts:
    """What cleaning did with the frames of one body."""

    kept: int = 0
    invalid: int = 0  # tracking_valid false or a non-finite pose
    frozen: int = 0  # an exact repeat of the previous frame's pose
    out_of_order: int = 0  # not later than the last frame kept
    absent: int = 0  # frames without the body

    def lines(self, body: str) -> list[str]:
        return [
            f"ground truth ({body!r}): {self.kept} frames used; left out: {self.invalid} invalid "
            f"(tracking lost or not finite), {self.frozen} frozen repeats of the last pose, "
            f"{self.out_of_order} out of order, {self.absent} without the body"
        ]


class TruthFilter:
    """Decides, frame by frame, which poses of one body are measurements (see the module doc)."""

    def __init__(self, body: str) -> None:
        self.body = body
        self.counts = TruthCounts()
        self._previous: tuple[float, float, float, float] | None = None
        self._last_time: float | None = None

    def accept(self, time_s: float, pose: RigidBodyPose | None) -> bool:
        c = self.counts
        if pose is None:
            c.absent += 1
            return False
        key = (pose.x_m, pose.y_m, pose.heading_rad, pose.height_m)
        repeat, self._previous = key == self._previous, key
        if not pose.tracking_valid or not all(math.isfinite(v) for v in key):
            c.invalid += 1
            return False
        if repeat:
            c.frozen += 1
            return False
        if self._last_time is not None and time_s <= self._last_time:
            c.out_of_order += 1
            return False
        self._last_time = time_s
        c.kept += 1
        return True


def clean_track(frames, body: str) -> tuple[list[float], list[tuple[float, float]], TruthCounts]:
    """Times (``t_received_s``) and floor positions of the measured poses of ``body``."""
    keep = TruthFilter(body)
    times, xy = [], []
    for frame in frames:
        pose = frame.body(body)
        if keep.accept(frame.t_received_s, pose):
            times.append(frame.t_received_s)
            xy.append((pose.x_m, pose.y_m))
    return times, xy, keep.counts


class GroundTruth:
    """The cleaned truth track of one body, fed frame by frame (live or replay). Keeps the
    last ``horizon_s`` seconds: a step older than that against the newest truth is not
    judged."""

    def __init__(self, body: str, horizon_s: float = 30.0) -> None:
        self.filter = TruthFilter(body)
        self.horizon_s = horizon_s
        self.times: deque[float] = deque()
        self.xy: deque[tuple[float, float]] = deque()

    @property
    def counts(self) -> TruthCounts:
        return self.filter.counts

    def add(self, frame: MocapFrame) -> None:
        pose = frame.body(self.filter.body)
        if not self.filter.accept(frame.t_received_s, pose):
            return
        self.times.append(frame.t_received_s)
        self.xy.append((pose.x_m, pose.y_m))
        while self.times[0] < frame.t_received_s - self.horizon_s:
            self.times.popleft()
            self.xy.popleft()

    @property
    def latest_s(self) -> float | None:
        return self.times[-1] if self.times else None

    def neighbours(self, t: float) -> tuple[tuple[float, tuple], tuple[float, tuple]] | None:
        """The truth frames at or around time t: (t0, p0), (t1, p1) with t0 <= t <= t1."""
        times = self.times
        k = bisect.bisect_left(times, t)
        if k < len(times) and times[k] == t:
            return (t, self.xy[k]), (t, self.xy[k])
        if k == 0 or k == len(times):
            return None
        return (times[k - 1], self.xy[k - 1]), (times[k], self.xy[k])


@dataclass(frozen=True)
class TruthCheck:
    """The judge's verdicts at one step, and what it used."""

    marker: str  # INSIDE, OUTSIDE or UNDECIDED
    body: str
    truth_xy: tuple[float, float]  # the interpolated pose (for display only)
    reach_m: float  # radius of the smaller reachable disk used
    gap_s: float  # between the two truth frames
    consistent: bool  # False: the two truth frames are further apart than v_max allows

    @property
    def decided(self) -> bool:
        return self.marker != UNDECIDED


#: A float distance further than this from a threshold decides by itself (its rounding error
#: is ~1e-15 m for coordinates of metres); closer, the comparison is made exactly.
_EXACT_WITHIN_M = 1e-9


def _verdict(points, centre, reach: Fraction, radius: Fraction) -> str:
    """Is B(c, radius) inside the convex polygon for every c in B(centre, reach)?

    With f the signed distance of ``centre`` (the minimum over the edges of the distance to
    the edge's line, > 0 inside), 1-Lipschitz: f >= reach + radius proves INSIDE and
    f < radius - reach proves OUTSIDE (no c of the disk has its robot disk inside)."""
    n = len(points)
    if n < 3:
        return OUTSIDE if n == 0 else UNDECIDED
    need, fail = reach + radius, radius - reach
    inside = True
    for k in range(n):
        a, b = points[k], points[(k + 1) % n]
        if a == b:
            continue
        if inside and not _at_least(a, b, centre, need):
            inside = False
        if not _at_least(a, b, centre, fail):  # below ``fail`` on this edge: f < fail
            return OUTSIDE
    return INSIDE if inside else UNDECIDED


def _at_least(a, b, c, s: Fraction) -> bool:
    """Whether the distance of c to the line a->b (> 0 on its left) is at least s: in floats
    when far from s, else exactly (cross >= s |e|, decided by signs and squares)."""
    ex, ey = b[0] - a[0], b[1] - a[1]
    d = (ex * (c[1] - a[1]) - ey * (c[0] - a[0])) / math.hypot(ex, ey)
    # The float distance is within a few ulps of the coordinates' magnitude of the exact one.
    scale = abs(a[0]) + abs(a[1]) + abs(b[0]) + abs(b[1]) + abs(c[0]) + abs(c[1])
    if abs(d - float(s)) > _EXACT_WITHIN_M + 64 * 2.0**-53 * scale:
        return d > float(s)
    ax, ay, bx, by = (Fraction(v) for v in (*a, *b))
    fx, fy = bx - ax, by - ay
    cross = fx * (Fraction(c[1]) - ay) - fy * (Fraction(c[0]) - ax)
    length2 = fx * fx + fy * fy
    if s >= 0:
        return cross >= 0 and cross * cross >= s * s * length2
    return cross >= 0 or cross * cross <= s * s * length2


def judge(truth: GroundTruth, t: float, marker_set, body_set, robot_radius_m: float,
          max_speed_mps: float) -> TruthCheck | None:  # fmt: skip
    """The verdicts on the marker set (P1) and the body set (P_xy) at time t, or None when
    no truth frame lies on each side of t (the module doc gives the test)."""
    around = truth.neighbours(t)
    if around is None:
        return None
    (t0, p0), (t1, p1) = around
    v = Fraction(max_speed_mps)
    disks = [(p0, v * (Fraction(t) - Fraction(t0))), (p1, v * (Fraction(t1) - Fraction(t)))]
    disks.sort(key=lambda d: d[1])
    gap = t1 - t0
    dx, dy = Fraction(p1[0]) - Fraction(p0[0]), Fraction(p1[1]) - Fraction(p0[1])
    consistent = dx * dx + dy * dy <= (disks[0][1] + disks[1][1]) ** 2
    w = (t - t0) / gap if gap > 0 else 0.0
    shown = (p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1]))
    if not consistent:
        return TruthCheck(UNDECIDED, UNDECIDED, shown, float(disks[0][1]), gap, False)
    verdicts = []
    for points, radius in ((marker_set.points, Fraction(0)), (body_set.points, Fraction(robot_radius_m))):
        found = [_verdict(points, centre, reach, radius) for centre, reach in disks]
        verdicts.append(INSIDE if INSIDE in found else OUTSIDE if OUTSIDE in found else UNDECIDED)
    return TruthCheck(verdicts[0], verdicts[1], shown, float(disks[0][1]), gap, True)
