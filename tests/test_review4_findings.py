"""Counterexamples from the fourth adversarial review: the compiled kernels and their rules (main at 028f31e).

Each test is one concrete, deterministic input and fails on the code under review. Bits are
compared as raw float64 bytes (signed zeros included); containment is decided exactly
(``exact_oracle``: fractions.Fraction on the float vertices, mpmath at 60 digits for
directions). Crashes are reproduced in a child process.
"""

import math
import struct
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


# ----- past the domain: products of coordinate differences overflow (found at 1.4e154 and 1e308) ---
# Fixed by a domain: constructors refuse coordinates and radii beyond MAX_COORDINATE (1e150 m),
# and the operations that multiply differences answer outer past it (bearing_range the whole
# circle, intersection an operand) for sets that got there anyway (sums of sets near the limit).
BIG_P = [(-1e308, 0.0), (1e308, 0.0), (0.0, 1e307)]
BIG_Q = [(-1e307, 1e306), (1e307, 1e306), (0.0, 5e306)]


def test_coordinates_beyond_the_domain_are_refused_in_one_line():
    """Found: a point sensor inside a square of half-width 1.4e154 got a 2.6e-14 rad bearing arc
    (overflowing products, NaN angles silently skipped), and triangles at 1e308 intersected to
    the empty set (reference) or raised ``cannot convert NaN to integer ratio``. Such sets are
    now refused when made, with a one-line error naming the value."""
    s = 1.4e154
    for make in (lambda: ConvexPolygon([(-s, -s), (s, -s), (s, s), (-s, s)]),
                 lambda: ConvexPolygon(BIG_P),
                 lambda: ConvexPolygon.box(0.0, 0.0, 1e300, 1e300),
                 lambda: ConvexPolygon.disk((0.0, 0.0), 2e150),
                 lambda: ConvexPolygon.annular_sector((1e151, 0.0), 0.0, 1.0, Arc.from_bounds(0.0, 1.0))):  # fmt: skip
        try:
            make()
        except ValueError as e:
            assert "1e+150 m" in str(e) and "\n" not in str(e)
        else:
            raise AssertionError("a set beyond the domain was made")


def test_bearing_range_of_sets_past_the_domain_is_the_whole_circle():
    """The 1.4e154 square of the finding, made internally (as a sum of sets near the limit
    could be): the bearing range is the whole circle, with and without kernels (outer)."""
    s = 1.4e154
    square = ConvexPolygon._wrap(((-s, -s), (s, -s), (s, s), (-s, s)))
    sensor = ConvexPolygon._wrap(((0.0, 0.0),))
    for kernels in (True, False):
        with use_kernels(kernels):
            arc = bearing_range(sensor, square)
        missed = [v for v in square.points if not exact.direction_in_arc(Fraction(v[0]), Fraction(v[1]), arc)]
        assert arc.is_full and not missed


def test_intersection_past_the_domain_is_an_operand_and_never_raises():
    """The 1e308 triangles of the finding, made internally: ``Q & P`` contains Q (which lies in
    P, exactly) and ``P & P`` contains P, with and without kernels, and nothing raises."""
    p, q = ConvexPolygon._wrap(tuple(BIG_P)), ConvexPolygon._wrap(tuple(BIG_Q))
    assert exact.contains_all(p, q.points)
    for kernels in (True, False):
        with use_kernels(kernels):
            assert exact.contains_all(q & p, q.points)
            assert exact.contains_all(p & p, p.points)


def test_the_kernels_doc_says_when_they_give_up():
    """Found: the docs said a coordinate outside [2^-450, 2^450] makes a kernel give up; it does
    so only when an exact predicate that the filter cannot decide meets one."""
    doc = " ".join(k.__doc__.split())
    assert "an exact predicate that the filter cannot decide" in doc and "gives up" in doc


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
