"""Counterexamples from the fourth adversarial review: the compiled kernels and their rules (main at 028f31e).

Each test is one concrete, deterministic input and fails on the code under review. Bits are
compared as raw float64 bytes (signed zeros included); containment is decided exactly
(``exact_oracle``: fractions.Fraction on the float vertices, mpmath at 60 digits for
directions). Crashes are reproduced in a child process.
"""

import math
import struct
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

from hilloc.geometry import Arc, ConvexPolygon, bearing_range
from hilloc.geometry import _kernels as k
from hilloc.geometry.polygon import use_kernels

import exact_oracle as exact

ROOT = Path(__file__).resolve().parents[1]


def bits(points) -> list[bytes]:
    return [struct.pack("<dd", float(x), float(y)) for x, y in points]


def exact_area(poly: ConvexPolygon) -> Fraction:
    pts = [exact.rational(p) for p in poly.points]
    n = len(pts)
    return sum((pts[i][0] * pts[(i + 1) % n][1] - pts[(i + 1) % n][0] * pts[i][1] for i in range(n)), Fraction(0)) / 2


# ----- bearing ranges: products of differences overflow above ~1.34e154 ---------------------------
def test_bearing_range_of_a_point_inside_a_huge_square_is_a_sliver():
    """Rule 8 (and "at any coordinate scale", docs/soundness.md): a point sensor at the centre of
    a square of half-width 1.4e154 sees the square in every direction, so the arc must be the
    whole circle. ``bearing_range`` (kernel, which returns DONE, and reference alike) computes
    ``rel = atan2(rx*dy - ry*dx, rx*dx + ry*dy)`` on differences of 1.4e154: the products
    overflow, ``inf - inf`` is NaN, ``atan2`` of NaN is NaN, and ``rel < lo`` / ``rel > hi`` are
    False for NaN, so those directions are silently skipped (``d2`` is inf as well, so the
    "sets touch" test cannot fire either). The result is a 2.6e-14 rad arc at pi/4: three of
    the square's four corners, exactly, lie outside it (soundness; the review-3 fix scaled the
    clip's edge lengths at this magnitude, not the bearing range)."""
    s = 1.4e154
    square = ConvexPolygon([(-s, -s), (s, -s), (s, s), (-s, s)])
    sensor = ConvexPolygon([(0.0, 0.0)])
    assert k.bearing_range(sensor._coords(), square._coords())[0] == k.DONE
    for kernels in (True, False):
        with use_kernels(kernels):
            arc = bearing_range(sensor, square)
        missed = [v for v in square.points if not exact.direction_in_arc(Fraction(v[0]), Fraction(v[1]), arc)]
        assert not missed, f"kernels={kernels}: {arc} misses the directions to {missed}"


# ----- near the float limit: vertex differences overflow -------------------------------------------
# P is a triangle 2e308 wide (its first edge vector overflows to inf); Q lies inside P exactly.
BIG_P = [(-1e308, 0.0), (1e308, 0.0), (0.0, 1e307)]
BIG_Q = [(-1e307, 1e306), (1e307, 1e306), (0.0, 5e306)]


def test_reference_intersection_is_empty_when_an_edge_vector_overflows():
    """``polygon._clip`` by P's edge (-1e308, 0) -> (1e308, 0): ex = inf, ``_edge_length`` is
    NaN (inf / inf in the scaled branch), the normal is NaN and every distance is NaN. Python's
    ``min(dist)`` and ``max(dist)`` return NaN, both early exits fail, no vertex passes
    ``d0 >= -tol``, and the clip returns (): ``Q & P`` is empty although Q lies inside P
    (checked exactly), and so is ``P & P``. The reference, which rules 1-8 prove, is inner
    here (soundness; docs/soundness.md says rule 3 "holds at any magnitude")."""
    p, q = ConvexPolygon(BIG_P), ConvexPolygon(BIG_Q)
    assert exact.contains_all(p, q.points)
    with use_kernels(False):
        assert exact.contains_all(q & p, q.points), "the reference's Q & P misses Q, which lies in P"
        assert exact.contains_all(p & p, p.points), "the reference's P & P misses P"


def test_kernel_returns_done_but_not_the_references_vertices_near_the_float_limit():
    """The claim of rule 10 and of the module docs: a kernel result is the reference's, bit for
    bit, and "a coordinate outside [2^-450, 2^450] (zero aside) makes a kernel give up". Here
    the coordinates are at 1e308, yet ``_kernels.intersection`` returns DONE: its loop ignores
    NaN distances (``lowest`` stays inf, so ``lowest >= -tol`` returns the subject), where the
    reference's ``min`` returns NaN and the reference clips everything away. Kernel: Q; reference:
    the empty set. Same float operations, different NaN semantics of ``min``/``max``."""
    p, q = ConvexPolygon(BIG_P), ConvexPolygon(BIG_Q)
    status, got = k.intersection(q._coords(), p._coords())
    assert status == k.DONE
    with use_kernels(False):
        want = (q & p).points
    assert bits(got.tolist()) == bits(want)


def test_a_coordinate_outside_the_exact_range_does_not_make_a_kernel_give_up():
    """``_kernels``' module doc (and rule 10, polygon.py's module doc): "a coordinate outside
    [2^-450, 2^450] (zero aside) makes a kernel give up (status GIVE_UP) and the caller runs the
    reference instead". A kernel gives up only when such a coordinate reaches an undecided exact
    predicate: the bearing range of two squares at 1e300 and the intersection of the triangles
    at 1e308 above run to DONE, on float operations (overflowing products, NaN) that the proofs
    never consider (cosmetic as a statement; it is what lets the findings above through)."""
    a = ConvexPolygon([(0.0, 0.0), (1e300, 0.0), (1e300, 1e300), (0.0, 1e300)])
    c = ConvexPolygon([(2e299, 2e299), (4e299, 2e299), (4e299, 4e299), (2e299, 4e299)])
    assert not k._in_range(1e300) and not k._in_range(1e308)
    statuses = {
        "bearing_range at 1e300": k.bearing_range(a._coords(), c._coords())[0],
        "intersection at 1e308": k.intersection(ConvexPolygon(BIG_Q)._coords(), ConvexPolygon(BIG_P)._coords())[0],
    }
    assert all(status == k.GIVE_UP for status in statuses.values()), f"DONE (0) outside the range: {statuses}"


def test_intersection_and_sum_near_the_float_limit_raise_instead_of_reporting():
    """Crash (brief: "never crash"): with the kernels on (the default), ``P & Q`` raises
    ``ValueError: cannot convert NaN to integer ratio`` (the kernel gives up on the NaN crossing
    point, the reference's exact predicate is handed NaN) and ``P + P`` raises ``OverflowError:
    cannot convert Infinity to integer ratio`` (the vertex sums overflow to inf). Run in a child
    process; it must exit 0."""
    script = (
        "from hilloc.geometry import ConvexPolygon\n"
        f"p = ConvexPolygon({BIG_P!r}); q = ConvexPolygon({BIG_Q!r})\n"
        "failures = []\n"
        "for name, op in (('P & Q', lambda: p & q), ('P + P', lambda: p + p)):\n"
        "    try:\n"
        "        op()\n"
        "    except Exception as e:\n"
        "        failures.append(f'{name}: {type(e).__name__}: {e}')\n"
        "print('; '.join(failures))\n"
        "raise SystemExit(3 if failures else 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, f"child exited {done.returncode}: {done.stdout.strip()} {done.stderr.strip()[-300:]}"


# ----- sectors past a half-turn: widened for inner points that are no longer there -----------------
def test_a_ring_past_a_half_turn_gets_a_larger_polygon_than_the_sector_around_it():
    """Rule 7 after the sector change: past a half-turn no inner points are placed, but the
    angular widening still divides by r_min - guard (``nearest``). With a small positive r_min
    far from the origin the widening reaches the gap and the set becomes a 120-gon disk: the
    annular sector r in [1e-7, 30], t in [0, 1.5 pi] at (1e7, 0) gets exact area 2828.1, while
    the circular sector r in [0, 30] over the same arc, which contains it, gets 2571.0 (10 %
    less; at (1e4, 0) with r_min = 1.2e-9, 9.7 %). Outer, so a precision finding. (Simply
    widening by r_max + guard past a half-turn would be unsound: the r_min - guard term is what
    keeps the inner arc's ends inside the rounded chord near the centre, see the report; past a
    half-turn the circular sector's polygon, whose apex is exact, contains the ring and is the
    tighter sound answer.)"""
    arc = Arc.from_bounds(0.0, 1.5 * math.pi)
    ring = ConvexPolygon.annular_sector((1e7, 0.0), 1e-7, 30.0, arc)
    sector = ConvexPolygon.annular_sector((1e7, 0.0), 0.0, 30.0, arc)
    assert exact_area(ring) <= exact_area(sector), f"{len(ring)} vertices, area {ring.area} > {sector.area}"


# ----- what the rules say about the code --------------------------------------------------------
def test_soundness_rules_describe_the_kernels_and_the_walk_as_coded():
    """docs/soundness.md, three statements the code contradicts (cosmetic):
    rule 10 says the exact fallback writes ``orient``'s determinant as 6 products (12 terms),
    but ``_kernels.orient`` calls ``exact_cross_sign(ax, ay, bx, by, ax, ay, cx, cy)``: 8
    products, 16 terms (two of them cancel); rule 3 says the crossing point is pushed "in 40
    doublings", but ``_outward_crossing`` multiplies the step by 4 (40 quadruplings, up to 2^80
    times the first step); rule 4 says the edges are listed "from its lowest (then leftmost)
    vertex so that their directions increase through [0, 2 pi)", but ``_edge_list`` (both twins)
    starts at the leftmost (then lowest) vertex and orders directions through (-pi/2, 3pi/2]."""
    text = (ROOT / "docs" / "soundness.md").read_text()
    wrong = [phrase for phrase in ("6 for `orient`", "40 doublings", "lowest (then leftmost)") if phrase in text]
    assert not wrong, f"docs/soundness.md still says: {wrong}"
