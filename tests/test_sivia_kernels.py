"""The compiled room tests (hilloc/intervals/kernels.py) return the very floats of their numpy references."""

import numpy as np
import pytest

from hilloc.intervals import kernels
from hilloc.intervals.boxes import IntervalArray, _periodic_range
from hilloc.intervals.cases import CASE3_ROOM, PAPER_MAP, sonar_ring
from hilloc.intervals.room import RoomMap, _offset_points, _polar, in_room_boxes, remoteness_boxes

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")

#: A room whose segment vectors are not floats exactly (so the interval branch runs).
INEXACT_ROOM = RoomMap.from_loops([[(-3.1, -2.7), (2.9, -2.3), (3.3, 1.9), (-2.7, 2.1)],
                                   [(0.1, 0.3), (0.1, 0.7), (0.7, 0.7), (0.7, 0.3)]])  # fmt: skip


def random_boxes(rng, n, span=10.0):
    """Configuration boxes of widths from 1e-9 m to several metres, some straddling walls."""
    centre = rng.uniform(-span, span, (n, 3))
    centre[:, 2] = rng.uniform(0, 2 * np.pi, n)
    half = 10.0 ** rng.uniform(-9, 0.5, (n, 3))
    return centre - half, centre + half


@pytest.mark.parametrize("room", [PAPER_MAP, CASE3_ROOM, INEXACT_ROOM], ids=["paper", "case3", "inexact"])
def test_remoteness_kernel_equals_the_numpy_reference(room):
    assert isinstance(room.ab_x, IntervalArray) == (room is INEXACT_ROOM)
    rng = np.random.default_rng(1)
    ring = sonar_ring()
    radius, angle = _polar(ring.x, ring.y)
    lo, hi = random_boxes(rng, 3000)
    rows = np.repeat(np.arange(len(lo)), 2)
    cols = rng.integers(0, ring.size, len(rows))
    sx, sy = _offset_points(lo, hi, rows, radius[cols], angle[cols])
    heading = IntervalArray(lo[rows, 2], hi[rows, 2]) + ring.heading[cols]
    within = 10.0 ** rng.uniform(-1, 1.5, len(rows))
    got = remoteness_boxes(sx, sy, heading, ring.half_aperture[cols], room, within=within, compiled=True)
    want = remoteness_boxes(sx, sy, heading, ring.half_aperture[cols], room, within=within, compiled=False)
    assert np.array_equal(got.lo, want.lo) and np.array_equal(got.hi, want.hi)
    assert np.isfinite(want.hi).sum() > 100 and np.isinf(want.lo).sum() > 10  # both kinds of answers occur


@pytest.mark.parametrize("room", [PAPER_MAP, INEXACT_ROOM], ids=["paper", "inexact"])
def test_in_room_kernel_equals_the_numpy_reference(room):
    rng = np.random.default_rng(2)
    lo, hi = random_boxes(rng, 20000)
    px, py = IntervalArray(lo[:, 0], hi[:, 0]), IntervalArray(lo[:, 1], hi[:, 1])
    got = in_room_boxes(px, py, room, compiled=True)
    want = in_room_boxes(px, py, room, compiled=False)
    assert got.dtype == want.dtype and np.array_equal(got, want)
    assert len(np.unique(want)) == 3  # true, false and undecided boxes all tried


def test_periodic_range_kernel_equals_the_numpy_reference():
    """Interval sine and cosine: narrow, wide, wider than 2 pi, around extrema, and infinite ends."""
    rng = np.random.default_rng(3)
    lo = rng.uniform(-20, 20, 20000)
    width = 10.0 ** rng.uniform(-12, 1.2, len(lo))
    width[:50] = 0.0
    lo[50:100] = np.round(lo[50:100] / (np.pi / 2)) * (np.pi / 2)  # ends on (float) extrema
    hi = lo + width
    hi[100:110], lo[110:120] = np.inf, -np.inf
    for func, phase in ((np.cos, 0.0), (np.sin, np.pi / 2)):
        with np.errstate(invalid="ignore"):  # the trigonometric functions of infinite ends
            got = _periodic_range(func, IntervalArray(lo, hi), phase, compiled=True)
            want = _periodic_range(func, IntervalArray(lo, hi), phase, compiled=False)
        assert np.array_equal(got.lo, want.lo) and np.array_equal(got.hi, want.hi)
        assert (want.hi == 1.0).sum() > 100 and (want.hi < 1.0).sum() > 100
