"""Compiled (numba) counterparts of the room tests' hottest numpy code, operation for operation.

Each kernel repeats, per element and in the same order, the IEEE operations of its numpy
reference in ``room.py`` (``boxes.down``/``up``, the interval +, -, *, square, sqrt, abs, the
Boolean-interval bit formulas, Kearfott's chi): +, -, *, / and sqrt are correctly rounded in
both, numba compiles without fast-math (no reassociation, no contraction into fused
multiply-adds), and the sines and cosines are computed by numpy before the kernel is called. So
a kernel returns the very floats of its reference, and ``docs/sivia.md``'s rounding proof covers
both; ``tests/test_sivia_kernels.py`` checks the equality bit for bit. Without numba
(``AVAILABLE`` false) the numpy code runs.
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the numpy reference stands in
    numba = None

AVAILABLE = numba is not None

_REL = 2.0**-51
_ABS = 2.0**-1022
_FALSE, _TRUE = 1, 2


def _jit(func):
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(func) if AVAILABLE else func


@_jit
def _down(x):
    r = x - (abs(x) * _REL + _ABS)
    return r if r < x else x


@_jit
def _up(x):
    r = x + (abs(x) * _REL + _ABS)
    return r if r > x else x


@_jit
def _mul(alo, ahi, blo, bhi):
    p0, p1, p2, p3 = alo * blo, alo * bhi, ahi * blo, ahi * bhi
    return _down(min(min(p0, p1), min(p2, p3))), _up(max(max(p0, p1), max(p2, p3)))


@_jit
def _scale(lo, hi, c):
    a, b = c * lo, c * hi
    return _down(min(a, b)), _up(max(a, b))


@_jit
def _times(lo, hi, c_lo, c_hi, exact):
    if exact:
        return _scale(lo, hi, c_lo)
    return _mul(lo, hi, c_lo, c_hi)


@_jit
def _add(alo, ahi, blo, bhi):
    return _down(alo + blo), _up(ahi + bhi)


@_jit
def _sub(alo, ahi, blo, bhi):
    return _down(alo - bhi), _up(ahi - blo)


@_jit
def _square(lo, hi):
    a, b = abs(lo), abs(hi)
    big, small = max(a, b), min(a, b)
    if lo <= 0 and hi >= 0:
        return 0.0, _up(big * big)
    return max(0.0, _down(small * small)), _up(big * big)


@_jit
def _sqrt(lo, hi):
    return max(0.0, _down(np.sqrt(max(lo, 0.0)))), _up(np.sqrt(max(hi, 0.0)))


@_jit
def _abs(lo, hi):
    a, b = abs(lo), abs(hi)
    if lo <= 0 and hi >= 0:
        return 0.0, max(a, b)
    return min(a, b), max(a, b)


@_jit
def _from_bounds(surely, possibly):
    return (2 if possibly else 0) | (0 if surely else 1)


@_jit
def _positive(lo, hi):
    return _from_bounds(lo >= 0, hi >= 0)


@_jit
def _nonpositive(lo, hi):
    return _from_bounds(hi <= 0, lo <= 0)


@_jit
def _and(a, b):
    return (a & b & 2) | ((a | b) & 1)


@_jit
def _chi_inf(t, lo, hi):
    return (np.inf if t == _FALSE else lo), (hi if t == _TRUE else np.inf)


@_jit
def _divide_nonneg(nlo, nhi, dlo, dhi):
    lo = nlo / dhi if dhi > 0 else 0.0
    hi = nhi / dlo if dlo > 0 else np.inf
    return max(0.0, _down(lo)), _up(hi)


@_jit
def _segment_remoteness(sxl, sxh, syl, syh, u1xl, u1xh, u1yl, u1yh, u2xl, u2xh, u2yl, u2yh,
                        ax, ay, bx, by, abxl, abxh, abyl, abyh, nl, nh, exact):  # fmt: skip
    """room._segment_remoteness for one (cone, segment) pair: (lo, hi, the apex may be on the segment)."""
    saxl, saxh = _down(ax - sxh), _up(ax - sxl)
    sayl, sayh = _down(ay - syh), _up(ay - syl)
    sbxl, sbxh = _down(bx - sxh), _up(bx - sxl)
    sbyl, sbyh = _down(by - syh), _up(by - syl)
    p = _times(saxl, saxh, abyl, abyh, exact)
    q = _times(sayl, sayh, abxl, abxh, exact)
    detl, deth = _sub(p[0], p[1], q[0], q[1])
    if deth < 0:  # the sensor is surely behind the segment: chi(0, ...) = +inf, as the reference ends with
        return np.inf, np.inf, False
    d = _add(*_times(saxl, saxh, abxl, abxh, exact), *_times(sayl, sayh, abyl, abyh, exact))
    e = _add(*_times(sbxl, sbxh, abxl, abxh, exact), *_times(sbyl, sbyh, abyl, abyh, exact))
    f = _add(*_times(u1xl, u1xh, abxl, abxh, exact), *_times(u1yl, u1yh, abyl, abyh, exact))
    g = _add(*_times(u2xl, u2xh, abxl, abxh, exact), *_times(u2yl, u2yh, abyl, abyh, exact))
    between = _and(_nonpositive(d[0], d[1]), _positive(e[0], e[1]))
    t_h = _and(between, _and(_nonpositive(f[0], f[1]), _positive(g[0], g[1])))
    apex = detl <= 0 and between != _FALSE
    r_lo, r_hi = np.inf, np.inf  # chi(0, ...) of every candidate below: nothing to compute
    if t_h != _FALSE:
        dl = _divide_nonneg(max(detl, 0.0), max(deth, 0.0), nl, nh)
        r_lo, r_hi = _chi_inf(t_h, dl[0], dl[1])
    d1a = _sub(*_mul(u1xl, u1xh, sayl, sayh), *_mul(u1yl, u1yh, saxl, saxh))
    d2a = _sub(*_mul(u2xl, u2xh, sayl, sayh), *_mul(u2yl, u2yh, saxl, saxh))
    d1b = _sub(*_mul(u1xl, u1xh, sbyl, sbyh), *_mul(u1yl, u1yh, sbxl, sbxh))
    d2b = _sub(*_mul(u2xl, u2xh, sbyl, sbyh), *_mul(u2yl, u2yh, sbxl, sbxh))
    # the segment's ends inside the cone, eq. (7)
    t_v = _and(_positive(d1a[0], d1a[1]), _nonpositive(d2a[0], d2a[1]))
    if t_v != _FALSE:
        n = _sqrt(*_add(*_square(saxl, saxh), *_square(sayl, sayh)))
        c = _chi_inf(t_v, n[0], n[1])
        r_lo, r_hi = min(r_lo, c[0]), min(r_hi, c[1])
    t_v = _and(_positive(d1b[0], d1b[1]), _nonpositive(d2b[0], d2b[1]))
    if t_v != _FALSE:
        n = _sqrt(*_add(*_square(sbxl, sbxh), *_square(sbyl, sbyh)))
        c = _chi_inf(t_v, n[0], n[1])
        r_lo, r_hi = min(r_lo, c[0]), min(r_hi, c[1])
    # the cone's edges crossing the segment, eq. (8)
    numl, numh = _abs(detl, deth)
    t_u = _and(_nonpositive(d1a[0], d1a[1]), _positive(d1b[0], d1b[1]))
    if t_u != _FALSE:
        den = _abs(*_sub(*_times(u1yl, u1yh, abxl, abxh, exact), *_times(u1xl, u1xh, abyl, abyh, exact)))
        c = _chi_inf(t_u, *_divide_nonneg(numl, numh, den[0], den[1]))
        r_lo, r_hi = min(r_lo, c[0]), min(r_hi, c[1])
    t_u = _and(_nonpositive(d2a[0], d2a[1]), _positive(d2b[0], d2b[1]))
    if t_u != _FALSE:
        den = _abs(*_sub(*_times(u2yl, u2yh, abxl, abxh, exact), *_times(u2xl, u2xh, abyl, abyh, exact)))
        c = _chi_inf(t_u, *_divide_nonneg(numl, numh, den[0], den[1]))
        r_lo, r_hi = min(r_lo, c[0]), min(r_hi, c[1])
    lo, hi = _chi_inf(_positive(detl, deth), r_lo, r_hi)
    return lo, hi, apex


@_jit
def remoteness_within(sxl, sxh, syl, syh, u1xl, u1xh, u1yl, u1yh, u2xl, u2xh, u2yl, u2yh, within, floor,
                      ax, ay, bx, by, abxl, abxh, abyl, abyh, nl, nh, exact):  # fmt: skip
    """room.remoteness_boxes with ``within`` (and ``floor``, -inf for none): per sensor box, the min over
    the near segments, then room._apex_at_zero."""
    n, m = len(sxl), len(ax)
    out_lo, out_hi = np.full(n, np.inf), np.full(n, np.inf)
    for i in range(n):
        reach = within[i] * (1 + 1e-9) + 1e-9
        reach2 = reach * reach
        apex = False
        for j in range(m):
            gx = max(0.0, max(min(ax[j], bx[j]) - sxh[i], sxl[i] - max(ax[j], bx[j])))
            gy = max(0.0, max(min(ay[j], by[j]) - syh[i], syl[i] - max(ay[j], by[j])))
            if not gx * gx + gy * gy <= reach2:
                continue
            lo, hi, on = _segment_remoteness(sxl[i], sxh[i], syl[i], syh[i], u1xl[i], u1xh[i], u1yl[i], u1yh[i],
                                             u2xl[i], u2xh[i], u2yl[i], u2yh[i], ax[j], ay[j], bx[j], by[j],
                                             abxl[j], abxh[j], abyl[j], abyh[j], nl[j], nh[j], exact)  # fmt: skip
            out_lo[i] = min(out_lo[i], lo)
            out_hi[i] = min(out_hi[i], hi)
            apex = apex or on
        if apex and floor[i] <= 0:
            out_lo[i] = min(out_lo[i], 0.0)
        if apex and floor[i] > 0 and out_hi[i] >= floor[i]:
            out_hi[i] = np.inf
    return out_lo, out_hi


@_jit
def _line_side(px_lo, px_hi, py_lo, py_hi, ax, ay, bx, by):
    """(b - a) x (p - a) over the box [px] x [py], as room.in_room_boxes / winding_inside compute it."""
    abx = _down(bx - ax), _up(bx - ax)
    aby = _down(by - ay), _up(by - ay)
    return _sub(*_mul(abx[0], abx[1], _down(py_lo - ay), _up(py_hi - ay)),
                *_mul(aby[0], aby[1], _down(px_lo - ax), _up(px_hi - ax)))  # fmt: skip


@_jit
def in_room(pxl, pxh, pyl, pyh, ax, ay, bx, by):
    """room.in_room_boxes: eq. (20) per point box (Boolean intervals as uint8)."""
    n, m = len(pxl), len(ax)
    out = np.empty(n, dtype=np.uint8)
    for i in range(n):
        meets = False
        for j in range(m):
            if (pxl[i] <= max(ax[j], bx[j]) and pxh[i] >= min(ax[j], bx[j])
                    and pyl[i] <= max(ay[j], by[j]) and pyh[i] >= min(ay[j], by[j])):  # fmt: skip
                lo, hi = _line_side(pxl[i], pxh[i], pyl[i], pyh[i], ax[j], ay[j], bx[j], by[j])
                if lo <= 0 and hi >= 0:
                    meets = True
                    break
        if meets:
            out[i] = 3
            continue
        cx, cy = 0.5 * (pxl[i] + pxh[i]), 0.5 * (pyl[i] + pyh[i])
        winding, undecided = 0, False
        for j in range(m):
            upward = ay[j] <= cy and by[j] > cy
            downward = by[j] <= cy and ay[j] > cy
            if not (upward or downward):
                continue
            lo, hi = _line_side(cx, cx, cy, cy, ax[j], ay[j], bx[j], by[j])
            left, right = lo > 0, hi < 0
            if upward and left:
                winding += 1
            if not upward and right:
                winding -= 1
            if not left and not right:
                undecided = True
        out[i] = 3 if undecided else (_TRUE if winding == 1 else _FALSE)
    return out


@_jit
def periodic_range(x_lo, x_hi, lo_v, hi_v, phase, slack, two_pi):
    """boxes._periodic_range after its two numpy calls: the range of cos(t - phase) over [x_lo, x_hi]
    from the endpoint values ``lo_v``, ``hi_v``, with +-1 where an extremum k pi is inside."""
    n = len(x_lo)
    out_lo, out_hi = np.empty(n), np.empty(n)
    for i in range(n):
        a, b = x_lo[i], x_hi[i]
        if not (np.isfinite(a) and np.isfinite(b)) or b - a >= two_pi:
            out_lo[i], out_hi[i] = -1.0, 1.0
            continue
        lo, hi = min(lo_v[i], hi_v[i]), max(lo_v[i], hi_v[i])
        start = (a - phase) / np.pi
        stop = (b - phase) / np.pi
        k_first = np.ceil(start - 1e-9 * (1.0 + abs(start)))
        reach = stop + 1e-9 * (1.0 + abs(stop))
        has_first = k_first <= reach
        has_second = k_first + 1 <= reach
        first_is_max = k_first % 2.0 == 0
        has_max = (has_first and first_is_max) or (has_second and not first_is_max)
        has_min = (has_first and not first_is_max) or (has_second and first_is_max)
        out_hi[i] = 1.0 if has_max else min(1.0, hi + slack)
        out_lo[i] = -1.0 if has_min else max(-1.0, lo - slack)
    return out_lo, out_hi
