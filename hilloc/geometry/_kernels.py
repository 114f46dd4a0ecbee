"""Compiled twins of the polygon primitives (numba), bit for bit the pure-Python reference.

``hilloc.geometry.polygon`` holds the reference: plain Python on tuples, proven outer in
``docs/soundness.md``. These kernels perform the same floating-point operations in the same
order on (N, 2) float64 arrays, so they return the same vertices (the tests compare them on
random and adversarial inputs). The exact predicates are the same too: the float filter,
then, where it cannot decide, the exact sign of the determinant, here as the sum of its
products in floating-point expansions (Dekker's product, Shewchuk's Grow-Expansion) instead
of integers. Expansions are exact only away from overflow and underflow: when an exact
predicate that the filter cannot decide meets a coordinate outside [2^-450, 2^450] (zero
aside), the kernel gives up (status ``GIVE_UP``) and the caller runs the reference instead.
Coordinates beyond ``polygon.MAX_COORDINATE`` (1e150 m) are refused by the constructors,
and intersection and bearing range answer outer past it before any kernel runs. No
fast-math: numba keeps IEEE semantics and does not contract products into fused
multiply-adds. numba does not check array bounds: every
work array is sized for the worst case of its loop (noted where it is allocated), which the
review-3 findings (``tests/test_review3_findings.py``) check with crafted inputs.

Every kernel returns ``(status, ...)``: ``DONE`` with its result, or ``GIVE_UP``.
"""

from __future__ import annotations

import math
import os

import numpy as np

# Intel's SVML would vectorise the cos/sin loops with its own rounding; the kernels must call
# the same libm as the reference (set before numba is first imported).
os.environ.setdefault("NUMBA_DISABLE_INTEL_SVML", "1")
from numba import njit  # noqa: E402

_EPS = 2.0**-53
# The predicates' constants live here, not in ``predicates`` (which imports them): numba's
# cache is invalidated only when this file changes, so a constant defined elsewhere could be
# changed for the reference and stay frozen in the compiled kernels.
#: Shewchuk's ccwerrboundA, (3 + 16 eps) eps, rounded up to a float above it.
ORIENT_FILTER = (3.0 + 16.0 * _EPS) * _EPS * (1.0 + 4 * _EPS)
#: The same filter for (b - a) x (d - c) with four independent points (two more differences).
CROSS_FILTER = (4.0 + 32.0 * _EPS) * _EPS * (1.0 + 4 * _EPS)
#: Added to every filter bound: below it products may have underflowed (relative bounds
#: fail there), so such determinants are always evaluated exactly.
UNDERFLOW_GUARD = 1e-280

DONE = 0
GIVE_UP = 1
#: An orientation the kernels could not decide exactly (their caller gives up).
_UNDECIDED = 2
#: Relative tolerance of the clip (times the coordinates' scale): vertices within it of a
#: clipping line are kept, which only adds area (``polygon`` reads it from here).
CLIP_REL_TOL = 1e-12
_SPLITTER = 134217729.0  # 2^27 + 1
_TINY = 2.0**-450
_HUGE = 2.0**450


# ----- exact predicates ------------------------------------------------------------------------
@njit(cache=True)
def _two_sum(a, b):
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


@njit(cache=True)
def _two_product(a, b):
    """a * b = x + err exactly (Dekker), for |a|, |b| in [2^-450, 2^450] or zero."""
    x = a * b
    c = _SPLITTER * a
    a_hi = c - (c - a)
    a_lo = a - a_hi
    c = _SPLITTER * b
    b_hi = c - (c - b)
    b_lo = b - b_hi
    return x, a_lo * b_lo - (((x - a_hi * b_hi) - a_lo * b_hi) - a_hi * b_lo)


@njit(cache=True)
def edge_length(ex, ey):
    """|(ex, ey)|: sqrt(ex^2 + ey^2), scaled where the squares could overflow or underflow
    (``polygon._edge_length`` computes the same floats)."""
    length = math.sqrt(ex * ex + ey * ey)
    if 1e-150 < length < 1e150:
        return length
    s = max(abs(ex), abs(ey))
    if s == 0.0:
        return 0.0
    u, w = ex / s, ey / s
    return s * math.sqrt(u * u + w * w)


@njit(cache=True)
def _in_range(v):
    a = abs(v)
    return a == 0.0 or (_TINY <= a <= _HUGE)


@njit(cache=True)
def _grow(expansion, m, b):
    """Grow-Expansion: add b to the nonoverlapping expansion's first m components."""
    q = b
    for i in range(m):
        q, h = _two_sum(q, expansion[i])
        expansion[i] = h
    expansion[m] = q
    return m + 1


@njit(cache=True)
def _expansion_sign(expansion, m):
    for i in range(m - 1, -1, -1):
        if expansion[i] > 0.0:
            return 1
        if expansion[i] < 0.0:
            return -1
    return 0


@njit(cache=True)
def exact_cross_sign(ax, ay, bx, by, cx, cy, dx, dy):
    """Sign of (b - a) x (d - c) exactly, or ``_UNDECIDED`` outside the exact range."""
    if not (_in_range(ax) and _in_range(ay) and _in_range(bx) and _in_range(by)
            and _in_range(cx) and _in_range(cy) and _in_range(dx) and _in_range(dy)):  # fmt: skip
        return _UNDECIDED
    # (b - a) x (d - c) = bx dy - bx cy - ax dy + ax cy - by dx + by cx + ay dx - ay cx
    e = np.empty(16)
    m = 0
    for u, v, sign in ((bx, dy, 1.0), (bx, cy, -1.0), (ax, dy, -1.0), (ax, cy, 1.0),
                       (by, dx, -1.0), (by, cx, 1.0), (ay, dx, 1.0), (ay, cx, -1.0)):  # fmt: skip
        hi, lo = _two_product(u, v)
        m = _grow(e, m, sign * lo)
        m = _grow(e, m, sign * hi)
    return _expansion_sign(e, m)


@njit(cache=True)
def orient(ax, ay, bx, by, cx, cy):
    """``predicates.orient``: +1 left turn, -1 right, 0 collinear, or ``_UNDECIDED``."""
    left = (bx - ax) * (cy - ay)
    right = (by - ay) * (cx - ax)
    det = left - right
    bound = ORIENT_FILTER * (abs(left) + abs(right)) + UNDERFLOW_GUARD
    if det > bound:
        return 1
    if det < -bound:
        return -1
    if left == 0.0 and right == 0.0 and (bx - ax == 0.0 or cy - ay == 0.0) and (by - ay == 0.0 or cx - ax == 0.0):
        return 0
    return exact_cross_sign(ax, ay, bx, by, ax, ay, cx, cy)


@njit(cache=True)
def cross_sign(ax, ay, bx, by, cx, cy, dx, dy):
    """``predicates.cross_sign``, or ``_UNDECIDED``."""
    ex, ey, fx, fy = bx - ax, by - ay, dx - cx, dy - cy
    left = ex * fy
    right = ey * fx
    det = left - right
    bound = CROSS_FILTER * (abs(left) + abs(right)) + UNDERFLOW_GUARD
    if det > bound:
        return 1
    if det < -bound:
        return -1
    return exact_cross_sign(ax, ay, bx, by, cx, cy, dx, dy)


# ----- small helpers -----------------------------------------------------------------------------
@njit(cache=True)
def bounds(xy):
    """(xmin, ymin, xmax, ymax) of a non-empty vertex array."""
    xmin = xmax = xy[0, 0]
    ymin = ymax = xy[0, 1]
    for k in range(1, xy.shape[0]):
        x, y = xy[k, 0], xy[k, 1]
        if x < xmin:
            xmin = x
        if x > xmax:
            xmax = x
        if y < ymin:
            ymin = y
        if y > ymax:
            ymax = y
    return xmin, ymin, xmax, ymax


@njit(cache=True)
def signed_area(xy):
    n = xy.shape[0]
    total = 0.0
    for i in range(n):
        j = (i + 1) % n
        total += xy[i, 0] * xy[j, 1] - xy[j, 0] * xy[i, 1]
    return 0.5 * total


@njit(cache=True)
def _scale(xy):
    if xy.shape[0] == 0:
        return 1.0
    xmin, ymin, xmax, ymax = bounds(xy)
    return 1.0 + max(-xmin, xmax) + max(-ymin, ymax)


# ----- hulls -------------------------------------------------------------------------------------
@njit(cache=True)
def convex_hull(xy):
    """``polygon._convex_hull``: (status, vertices)."""
    n = xy.shape[0]
    # By x, then y, equal points in input order: stable sorts by y, then by x.
    by_y = np.argsort(xy[:, 1], kind="mergesort")
    order = by_y[np.argsort(xy[by_y, 0], kind="mergesort")]
    pts = np.empty((n, 2))
    m = 0
    for i in range(n):  # the first of equal points (in input order) stands for them, as in a set
        k = order[i]
        if m > 0 and pts[m - 1, 0] == xy[k, 0] and pts[m - 1, 1] == xy[k, 1]:
            continue
        pts[m, 0] = xy[k, 0]
        pts[m, 1] = xy[k, 1]
        m += 1
    if m <= 2:
        return DONE, pts[:m].copy()
    out = np.empty((2 * m, 2))  # the lower chain, then the upper: at most m points each
    lower = _hull_chain(pts, m, False, out, 0)
    if lower < 0:
        return GIVE_UP, pts[:0].copy()
    start = lower  # the upper chain, built after the lower one
    h = _hull_chain(pts, m, True, out, start)
    if h < 0:
        return GIVE_UP, pts[:0].copy()
    result = np.empty((lower - 1 + h - start - 1, 2))
    result[: lower - 1] = out[: lower - 1]
    result[lower - 1 :] = out[start : h - 1]
    return DONE, result


@njit(cache=True)
def _hull_chain(pts, m, backwards, out, start):
    """The reference's ``chain`` over the first m sorted points (backwards: the upper chain),
    written into ``out`` from row ``start``; the row after its end, or -1 when undecided."""
    h = start
    for s in range(m):
        i = m - 1 - s if backwards else s
        while h - start >= 2:
            o = orient(out[h - 2, 0], out[h - 2, 1], out[h - 1, 0], out[h - 1, 1], pts[i, 0], pts[i, 1])
            if o == _UNDECIDED:
                return -1
            if o > 0:
                break
            h -= 1
        out[h, 0] = pts[i, 0]
        out[h, 1] = pts[i, 1]
        h += 1
    return h


@njit(cache=True)
def convex_or_hull(cycle):
    """``polygon._convex_or_hull``: (status, vertices)."""
    n = cycle.shape[0]
    if n < 3:
        return convex_hull(cycle)
    kept = np.empty((n, 2))  # a subset of the cycle
    m = 0
    ax, ay = cycle[n - 2, 0], cycle[n - 2, 1]
    bx, by = cycle[n - 1, 0], cycle[n - 1, 1]
    if ax == bx and ay == by:
        return convex_hull(cycle)
    changes = 0
    half = -1
    for k in range(n):
        cx, cy = cycle[k, 0], cycle[k, 1]
        if cx == bx and cy == by:
            continue
        left = (bx - ax) * (cy - ay)
        right = (by - ay) * (cx - ax)
        turn = 1
        if not left - right > ORIENT_FILTER * (abs(left) + abs(right)) + UNDERFLOW_GUARD:
            turn = orient(ax, ay, bx, by, cx, cy)
            if turn == _UNDECIDED:
                return GIVE_UP, cycle[:0].copy()
        if turn > 0:
            kept[m, 0] = bx
            kept[m, 1] = by
            m += 1
            dy = cy - by
            new_half = 0 if dy > 0 or (dy == 0 and cx > bx) else 1
            if half >= 0 and new_half != half:
                changes += 1
            half = new_half
            ax, ay = bx, by
        elif not (turn == 0 and min(ax, cx) <= bx <= max(ax, cx) and min(ay, cy) <= by <= max(ay, cy)
                  and not (ax == cx and ay == cy)):  # fmt: skip
            return convex_hull(cycle)
        bx, by = cx, cy
    if m < 3:
        return convex_hull(cycle)
    dy = kept[1, 1] - kept[0, 1]
    first_half = 0 if dy > 0 or (dy == 0 and kept[1, 0] > kept[0, 0]) else 1
    if first_half != half:
        changes += 1
    if changes == 2:
        return DONE, kept[:m].copy()
    return convex_hull(cycle)


@njit(cache=True)
def _winds_once(cycle, m):
    """``polygon._if_winding_once`` on the first m rows: whether the edges wind once."""
    if m < 3:
        return False
    changes = 0
    px, py = cycle[m - 1, 0], cycle[m - 1, 1]
    dy = py - cycle[m - 2, 1]
    previous = 0 if dy > 0 or (dy == 0 and px > cycle[m - 2, 0]) else 1
    for k in range(m):
        qx, qy = cycle[k, 0], cycle[k, 1]
        dy = qy - py
        half = 0 if dy > 0 or (dy == 0 and qx > px) else 1
        if half != previous:
            changes += 1
        previous = half
        px, py = qx, qy
    return changes == 2


# ----- intersection ------------------------------------------------------------------------------
@njit(cache=True)
def _outward_crossing(ux, uy, wx, wy, t, ax, ay, bx, by):
    """``polygon._outward_crossing``: (found, x, y), found -1 when undecided."""
    ex, ey = wx - ux, wy - uy
    length = edge_length(ex, ey)
    if length == 0.0:
        return 0, 0.0, 0.0
    cx, cy = ux + t * ex, uy + t * ey
    nx, ny = ey / length, -ex / length
    step = 16 * _EPS * (abs(ux) + abs(uy) + abs(wx) + abs(wy)) + 1e-300
    for _ in range(40):
        px, py = cx + step * nx, cy + step * ny
        o = orient(ux, uy, wx, wy, px, py)
        if o == _UNDECIDED:
            return -1, 0.0, 0.0
        if o <= 0:
            o = orient(ax, ay, bx, by, px, py)
            if o == _UNDECIDED:
                return -1, 0.0, 0.0
            return (1, px, py) if o < 0 else (0, 0.0, 0.0)
        step *= 4.0
    return 0, 0.0, 0.0


@njit(cache=True)
def _repair_cut(cycle, n, first, second):
    """``polygon._repair_cut``: (status, repaired or empty); status ``_UNDECIDED`` to give up."""
    k = first
    if second != (k + 1) % n:
        k = second
        if first != (k + 1) % n:
            return 0, np.empty((0, 2))
    run = np.empty((n, 2))  # n - 2 of the cycle's points
    r = 0
    if k + 2 <= n:
        for i in range(k + 2, n):
            run[r] = cycle[i]
            r += 1
        for i in range(k):
            run[r] = cycle[i]
            r += 1
    else:
        for i in range((k + 2) % n, k):
            run[r] = cycle[i]
            r += 1
    ox, oy = cycle[k, 0], cycle[k, 1]
    ix, iy = cycle[(k + 1) % n, 0], cycle[(k + 1) % n, 1]
    lo, hi = 0, r  # run[lo:hi]
    while hi - lo >= 2:
        o = orient(run[hi - 2, 0], run[hi - 2, 1], run[hi - 1, 0], run[hi - 1, 1], ox, oy)
        if o == _UNDECIDED:
            return _UNDECIDED, np.empty((0, 2))
        if o > 0:
            break
        hi -= 1
    while hi - lo >= 2:
        o = orient(ix, iy, run[lo, 0], run[lo, 1], run[lo + 1, 0], run[lo + 1, 1])
        if o == _UNDECIDED:
            return _UNDECIDED, np.empty((0, 2))
        if o > 0:
            break
        lo += 1
    if hi - lo < 2:
        return 0, np.empty((0, 2))
    o = orient(run[hi - 1, 0], run[hi - 1, 1], ox, oy, ix, iy)
    if o == _UNDECIDED:
        return _UNDECIDED, np.empty((0, 2))
    if o <= 0:
        return 0, np.empty((0, 2))
    o = orient(ox, oy, ix, iy, run[lo, 0], run[lo, 1])
    if o == _UNDECIDED:
        return _UNDECIDED, np.empty((0, 2))
    if o <= 0:
        return 0, np.empty((0, 2))
    m = hi - lo + 2
    out = np.empty((m, 2))
    out[: hi - lo] = run[lo:hi]
    out[m - 2, 0], out[m - 2, 1] = ox, oy
    out[m - 1, 0], out[m - 1, 1] = ix, iy
    if _winds_once(out, m):
        return 1, out
    return 0, np.empty((0, 2))


@njit(cache=True)
def _clip(pts, ax, ay, bx, by, tol, box):
    """``polygon._clip``: (status, vertices)."""
    ex, ey = bx - ax, by - ay
    length = edge_length(ex, ey)
    if length == 0.0:
        return DONE, pts
    nx, ny = -ey / length, ex / length
    cx = box[0] if nx > 0 else box[2]
    cy = box[1] if ny > 0 else box[3]
    if (cx - ax) * nx + (cy - ay) * ny >= -tol:
        return DONE, pts
    m = pts.shape[0]
    dist = np.empty(m)
    lowest = math.inf
    highest = -math.inf
    for i in range(m):
        d = (pts[i, 0] - ax) * nx + (pts[i, 1] - ay) * ny
        dist[i] = d
        if d < lowest:
            lowest = d
        if d > highest:
            highest = d
    if lowest >= -tol:
        return DONE, pts
    if highest < -tol:
        return DONE, pts[:0].copy()
    kept = np.empty((2 * m, 2))  # each edge keeps at most its start and one crossing
    n = 0
    crossings = np.empty(m, dtype=np.int64)
    c = 0
    for i in range(m):
        j = (i + 1) % m
        d0, d1 = dist[i], dist[j]
        if d0 >= -tol:
            kept[n] = pts[i]
            n += 1
        if (d0 >= -tol) != (d1 >= -tol):
            t = (d0 + tol) / (d0 - d1)
            found, px, py = _outward_crossing(pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], t, ax, ay, bx, by)
            if found < 0:
                return GIVE_UP, pts
            crossings[c] = n
            c += 1
            if found == 1:
                kept[n, 0], kept[n, 1] = px, py
            elif d0 >= -tol:
                kept[n] = pts[j]
            else:
                kept[n] = pts[i]
            n += 1
    kept = kept[:n].copy()
    if m >= 3 and c == 2:
        status, repaired = _repair_cut(kept, n, crossings[0], crossings[1])
        if status == _UNDECIDED:
            return GIVE_UP, pts
        if status == 1:
            return DONE, repaired
    return convex_or_hull(kept)


@njit(cache=True)
def intersection(p, q):
    """``ConvexPolygon.intersection`` of two polygons of >= 3 vertices: (status, vertices)."""
    pxmin, pymin, pxmax, pymax = bounds(p)
    qxmin, qymin, qxmax, qymax = bounds(q)
    tol = CLIP_REL_TOL * max(1.0 + max(-pxmin, pxmax) + max(-pymin, pymax),
                              1.0 + max(-qxmin, qxmax) + max(-qymin, qymax))  # fmt: skip
    empty = p[:0].copy()
    if pxmin > qxmax + tol or qxmin > pxmax + tol or pymin > qymax + tol or qymin > pymax + tol:
        return DONE, empty
    box = np.array((pxmin, pymin, pxmax, pymax))
    subject, clipper = p, q
    if q.shape[0] > p.shape[0]:
        subject, clipper = q, p
        box = np.array((qxmin, qymin, qxmax, qymax))
    out = subject
    nq = clipper.shape[0]
    for k in range(nq):
        j = (k + 1) % nq
        status, out = _clip(out, clipper[k, 0], clipper[k, 1], clipper[j, 0], clipper[j, 1], tol, box)
        if status != DONE:
            return GIVE_UP, empty
        if out.shape[0] == 0:
            return DONE, empty
    return DONE, out


# ----- Minkowski sum -----------------------------------------------------------------------------
@njit(cache=True)
def _edge_list(xy):
    """``ConvexPolygon._edge_list`` as arrays: (dx, dy, half, start x, y, end x, y, quadrant)."""
    n = xy.shape[0]
    count = n if n > 1 else 0
    e = np.empty((count, 6))
    half = np.empty(count, dtype=np.int64)
    quadrant = np.empty(count, dtype=np.int64)
    if count == 0:
        return e, half, quadrant
    k0 = 0
    for k in range(1, n):
        if xy[k, 0] < xy[k0, 0] or (xy[k, 0] == xy[k0, 0] and xy[k, 1] < xy[k0, 1]):
            k0 = k
    for s in range(n):
        a = (k0 + s) % n
        b = (k0 + s + 1) % n
        dx, dy = xy[b, 0] - xy[a, 0], xy[b, 1] - xy[a, 1]
        if dy > 0:
            quad = 0 if dx <= 0 else 3
        elif dy < 0:
            quad = 2 if dx >= 0 else 1
        else:
            quad = 3 if dx > 0 else 1
        e[s, 0], e[s, 1] = dx, dy
        e[s, 2], e[s, 3] = xy[a, 0], xy[a, 1]
        e[s, 4], e[s, 5] = xy[b, 0], xy[b, 1]
        half[s] = 0 if dx > 0 or (dx == 0 and dy > 0) else 1
        quadrant[s] = quad
    return e, half, quadrant


@njit(cache=True)
def _sum_boundary(p, q):
    """``polygon._sum_boundary``: (status, rows of (p_i x, y, q_j x, y), quadrants in, out)."""
    pe, ph, pq = _edge_list(p)
    qe, qh, qq = _edge_list(q)
    n_p, n_q = pe.shape[0], qe.shape[0]
    rows = np.empty((n_p + n_q, 4))  # every step takes at least one edge
    q_ins = np.empty(n_p + n_q, dtype=np.int64)
    q_outs = np.empty(n_p + n_q, dtype=np.int64)
    if n_p:
        pix, piy = pe[0, 2], pe[0, 3]
    else:
        pix, piy = p[0, 0], p[0, 1]
    if n_q:
        qjx, qjy = qe[0, 2], qe[0, 3]
    else:
        qjx, qjy = q[0, 0], q[0, 1]
    if not n_q:
        q_in = pq[n_p - 1]
    elif not n_p:
        q_in = qq[n_q - 1]
    else:
        # _edge_order(qe[-1], pe[-1]) < 0: the last edge of Q comes first, P's is the last
        if qh[n_q - 1] != ph[n_p - 1]:
            order = -1 if qh[n_q - 1] < ph[n_p - 1] else 1
        else:
            s = cross_sign(qe[n_q - 1, 2], qe[n_q - 1, 3], qe[n_q - 1, 4], qe[n_q - 1, 5],
                           pe[n_p - 1, 2], pe[n_p - 1, 3], pe[n_p - 1, 4], pe[n_p - 1, 5])  # fmt: skip
            if s == _UNDECIDED:
                return GIVE_UP, rows[:0], q_ins[:0], q_outs[:0]
            order = -s
        q_in = pq[n_p - 1] if order < 0 else qq[n_q - 1]
    i = j = 0
    r = 0
    while i < n_p or j < n_q:
        if i < n_p and j < n_q:
            if ph[i] != qh[j]:
                order = -1 if ph[i] < qh[j] else 1
            else:
                left, right = pe[i, 0] * qe[j, 1], pe[i, 1] * qe[j, 0]
                bound = CROSS_FILTER * (abs(left) + abs(right)) + UNDERFLOW_GUARD
                if left - right > bound:
                    order = -1
                elif left - right < -bound:
                    order = 1
                else:
                    s = cross_sign(pe[i, 2], pe[i, 3], pe[i, 4], pe[i, 5], qe[j, 2], qe[j, 3], qe[j, 4], qe[j, 5])
                    if s == _UNDECIDED:
                        return GIVE_UP, rows[:0], q_ins[:0], q_outs[:0]
                    order = -s
        else:
            order = -1 if i < n_p else 1
        q_out = pq[i] if order <= 0 else qq[j]
        rows[r, 0], rows[r, 1], rows[r, 2], rows[r, 3] = pix, piy, qjx, qjy
        q_ins[r] = q_in
        q_outs[r] = q_out
        r += 1
        if order <= 0:
            pix, piy = pe[i, 4], pe[i, 5]
            i += 1
        if order >= 0:
            qjx, qjy = qe[j, 4], qe[j, 5]
            j += 1
        q_in = q_out
    return DONE, rows[:r], q_ins[:r], q_outs[:r]


@njit(cache=True)
def minkowski(p, q):
    """``ConvexPolygon.minkowski`` when one operand has >= 2 vertices: (status, vertices)."""
    status, rows, q_ins, q_outs = _sum_boundary(p, q)
    if status != DONE:
        return GIVE_UP, p[:0].copy()
    corners = np.empty((4 * rows.shape[0], 2))  # a normal cone meets at most 4 quadrants
    c = 0
    for r in range(rows.shape[0]):
        ux, uy, wx, wy = rows[r, 0], rows[r, 1], rows[r, 2], rows[r, 3]
        sx, sy = ux + wx, uy + wy
        bx, by = sx - ux, sy - uy
        err_x = (ux - (sx - bx)) + (wx - bx)
        err_y = (uy - (sy - by)) + (wy - by)
        quadrant = q_ins[r]
        while True:
            if quadrant == 0 or quadrant == 3:
                x = np.nextafter(sx, np.inf) if err_x > 0 else sx
            else:
                x = np.nextafter(sx, -np.inf) if err_x < 0 else sx
            if quadrant <= 1:
                y = np.nextafter(sy, np.inf) if err_y > 0 else sy
            else:
                y = np.nextafter(sy, -np.inf) if err_y < 0 else sy
            corners[c, 0], corners[c, 1] = x, y
            c += 1
            if quadrant == q_outs[r]:
                break
            quadrant = (quadrant + 1) % 4
    return convex_or_hull(corners[:c])


# ----- bearing range -----------------------------------------------------------------------------
@njit(cache=True)
def bearing_range(o, t):
    """``polygon.bearing_range``: (status, full, start, end) for ``Arc.from_bounds``."""
    tol = CLIP_REL_TOL * (_scale(o) + _scale(t))
    n_o, n_t = o.shape[0], t.shape[0]
    rx = ry = 0.0
    lo = hi = 0.0
    d2min = math.inf
    walked = False
    if n_o * n_t > 64 and (n_o > 1 or n_t > 1):
        status, rows, _, _ = _sum_boundary(t, -o)
        if status != DONE:
            return GIVE_UP, True, 0.0, 0.0
        walked = True
        count = rows.shape[0]
    else:
        count = n_o * n_t
    for k in range(count):
        if walked:
            px, py, qx, qy = rows[k, 0], rows[k, 1], -rows[k, 2], -rows[k, 3]
        else:
            px, py = t[k // n_o, 0], t[k // n_o, 1]
            qx, qy = o[k % n_o, 0], o[k % n_o, 1]
        dx, dy = px - qx, py - qy
        if rx == 0.0 and ry == 0.0:
            rx, ry = dx, dy
        rel = math.atan2(rx * dy - ry * dx, rx * dx + ry * dy)
        if rel < lo:
            lo = rel
        elif rel > hi:
            hi = rel
        d2 = dx * dx + dy * dy
        if d2 < d2min:
            d2min = d2
    dmin = math.sqrt(d2min)
    if dmin <= 16 * tol or hi - lo >= math.pi - 1e-9:
        return DONE, True, 0.0, 0.0
    margin = 8 * tol / dmin + 16 * _EPS * 2 * math.pi
    ref = math.atan2(ry, rx)
    return DONE, False, ref + lo - margin, ref + hi + margin


# ----- curved sets -------------------------------------------------------------------------------
@njit(cache=True)
def sector_points(cx, cy, r_out, r_in, t0, width, pieces, step, r_tan, half_turn_or_less):
    """The points of ``ConvexPolygon.annular_sector`` (same order), then ``convex_or_hull``."""
    t1 = t0 + width
    count = pieces + 3 if r_in <= 0 else (pieces + 4 if half_turn_or_less else pieces + 2)
    pts = np.empty((count, 2))
    pts[0, 0], pts[0, 1] = cx + r_out * math.cos(t0), cy + r_out * math.sin(t0)
    n = 1
    for k in range(pieces):
        t = t0 + (k + 0.5) * step
        pts[n, 0], pts[n, 1] = cx + r_tan * math.cos(t), cy + r_tan * math.sin(t)
        n += 1
    pts[n, 0], pts[n, 1] = cx + r_out * math.cos(t1), cy + r_out * math.sin(t1)
    n += 1
    if r_in <= 0:
        pts[n, 0], pts[n, 1] = cx, cy
        n += 1
    elif half_turn_or_less:
        pts[n, 0], pts[n, 1] = cx + r_in * math.cos(t1), cy + r_in * math.sin(t1)
        pts[n + 1, 0], pts[n + 1, 1] = cx + r_in * math.cos(t0), cy + r_in * math.sin(t0)
        n += 2
    return convex_or_hull(pts[:n])


@njit(cache=True)
def disk_points(cx, cy, r, n_vertices, step):
    """The points of ``ConvexPolygon.disk``, then ``convex_or_hull``."""
    pts = np.empty((n_vertices, 2))
    for k in range(n_vertices):
        pts[k, 0], pts[k, 1] = cx + r * math.cos(k * step), cy + r * math.sin(k * step)
    return convex_or_hull(pts)
