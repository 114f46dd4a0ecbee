"""Ellipsoids as small immutable values, and the two closed-form outer bounds the
ellipsoidal filter uses as its fast path (Calafiore 2005, Sec. III, where L_a or L_c is 0).

``Ellipsoid(center, shape)`` is {x : (x - c)^T P^{-1} (x - c) <= 1}, the paper's E(c, E)
with P = E E^T. Membership is decided soundly: a float screen, and exact rational
arithmetic (fractions.Fraction on the float entries) whenever the float value is near 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

# Relative inflation applied to every closed-form result: rounding in the few float
# operations below is ~1e-15 relative; 1e-9 leaves six orders of headroom.
CLOSED_FORM_INFLATION = 1e-9
# |q - 1| below this is decided exactly rather than in floats.
_EXACT_BAND = 1e-6


@dataclass(frozen=True, eq=False)
class Ellipsoid:
    """{x : (x - center)^T shape^{-1} (x - center) <= 1}, shape symmetric positive definite."""

    center: np.ndarray
    shape: np.ndarray

    def __post_init__(self) -> None:
        c = np.array(self.center, dtype=float).reshape(-1)
        p = np.array(self.shape, dtype=float)
        if p.shape != (c.size, c.size):
            raise ValueError(f"Ellipsoid: shape must be {c.size}x{c.size} for a centre of {c.size}, got {p.shape}")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(p))):
            raise ValueError("Ellipsoid: centre and shape must be finite")
        p = 0.5 * (p + p.T)
        c.setflags(write=False)
        p.setflags(write=False)
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "shape", p)

    @property
    def dim(self) -> int:
        return self.center.size

    @property
    def trace(self) -> float:
        """Sum of the squared semi-axes, the size the paper minimises."""
        return float(np.trace(self.shape))

    @property
    def factor(self) -> np.ndarray:
        """A matrix E with E E^T = shape (Cholesky, with a symmetric fallback for a flat shape)."""
        try:
            return np.linalg.cholesky(self.shape)
        except np.linalg.LinAlgError:
            w, v = np.linalg.eigh(self.shape)
            return v * np.sqrt(np.clip(w, 0.0, None))

    @property
    def spectral_radius(self) -> float:
        """||E||: the largest semi-axis."""
        return math.sqrt(max(float(np.linalg.eigvalsh(self.shape)[-1]), 0.0))

    def volume_2d(self, axes: tuple[int, int] = (0, 1)) -> float:
        """Area of the projection onto two coordinates (pi sqrt(det))."""
        sub = self.project(axes).shape
        return math.pi * math.sqrt(max(float(np.linalg.det(sub)), 0.0))

    def project(self, axes: tuple[int, ...]) -> Ellipsoid:
        """The shadow on some coordinates (exact: the sub-block of the shape)."""
        idx = list(axes)
        return Ellipsoid(self.center[idx], self.shape[np.ix_(idx, idx)])

    def half_width(self, direction: np.ndarray) -> float:
        """max over the ellipsoid of direction . (x - c) = sqrt(d^T P d)."""
        d = np.asarray(direction, dtype=float)
        return math.sqrt(max(float(d @ self.shape @ d), 0.0))

    def scaled(self, factor: float) -> Ellipsoid:
        """The same centre with every semi-axis times ``factor``."""
        return Ellipsoid(self.center, self.shape * factor * factor)

    def normalized_distance(self, point: np.ndarray) -> float:
        """(x - c)^T P^{-1} (x - c) in floats (<= 1 inside)."""
        d = np.asarray(point, dtype=float).reshape(-1) - self.center
        return float(d @ np.linalg.solve(self.shape, d))

    def contains(self, point: np.ndarray) -> bool:
        """Soundly decided: exact rational arithmetic when the float value is near 1."""
        q = self.normalized_distance(point)
        if math.isfinite(q) and abs(q - 1.0) > _EXACT_BAND:
            return q < 1.0
        point = np.asarray(point, dtype=float).reshape(-1)
        return exact_quadratic_form(self.shape, [Fraction(x) - Fraction(c) for x, c in zip(point, self.center,
                                                                                           strict=True)]) <= 1

    def outline(self, samples: int = 64) -> np.ndarray:
        """Points (samples + 1, 2) on the boundary of a 2-D ellipsoid, closed (for drawing)."""
        if self.dim != 2:
            raise ValueError(f"Ellipsoid.outline needs a 2-D ellipsoid, got {self.dim}-D; project it first")
        t = np.linspace(0.0, 2 * math.pi, samples + 1)
        return self.center + np.column_stack((np.cos(t), np.sin(t))) @ self.factor.T

    def minkowski_sum(self, other: Ellipsoid) -> Ellipsoid:
        """Min-trace outer ellipsoid of self (+) other (see ``minkowski_outer``)."""
        return Ellipsoid(self.center + other.center, minkowski_outer([self.shape, other.shape]))


def exact_quadratic_form(shape: np.ndarray, d) -> Fraction:
    """d^T shape^{-1} d exactly, from the float entries of the shape and d's entries (floats or
    Fractions; a difference of points should be passed exact, not rounded; Gaussian
    elimination over Q)."""
    n = len(d)
    d = [Fraction(x) for x in d]
    a = [[Fraction(float(shape[i, j])) for j in range(n)] + [d[i]] for i in range(n)]
    for col in range(n):
        pivot = next((r for r in range(col, n) if a[r][col] != 0), None)
        if pivot is None:
            raise ValueError("exact_quadratic_form: singular shape")
        a[col], a[pivot] = a[pivot], a[col]
        for r in range(col + 1, n):
            f = a[r][col] / a[col][col]
            if f:
                a[r] = [x - f * y for x, y in zip(a[r], a[col], strict=True)]
    y = [Fraction(0)] * n
    for i in reversed(range(n)):
        y[i] = (a[i][n] - sum(a[i][j] * y[j] for j in range(i + 1, n))) / a[i][i]
    return sum((d[i] * y[i] for i in range(n)), Fraction(0))


def minkowski_outer(shapes: list[np.ndarray]) -> np.ndarray:
    """Min-trace ellipsoid of the family containing E(0, P_1) (+) ... (+) E(0, P_N).

    P = (sum_i sqrt(tr P_i)) * sum_i P_i / sqrt(tr P_i). For two terms this is Theorem 1's
    optimum when L_a = 0: its S-procedure family is P_1 / tau_z + P_2 / tau_w with
    tau_z + tau_w <= 1, whose min trace is reached at tau_i proportional to sqrt(tr P_i).
    Terms of zero trace (e.g. no process noise at standstill) are left out.
    """
    roots = [math.sqrt(max(float(np.trace(p)), 0.0)) for p in shapes]
    total = sum(roots)
    if total == 0.0:
        return np.zeros_like(shapes[0])
    out = sum(p / r for p, r in zip(shapes, roots, strict=True) if r > 0)
    return out * total * (1.0 + CLOSED_FORM_INFLATION)


@dataclass(frozen=True)
class SlabResult:
    """Outcome of intersecting an ellipsoid with a slab: ``ellipsoid`` is None when empty."""

    ellipsoid: Ellipsoid | None
    weight: float  # the optimal lambda of the family (0: the slab cut nothing)


def intersect_slab(ellipsoid: Ellipsoid, row: np.ndarray, innovation: float, half_width: float) -> SlabResult:
    """Min-trace outer ellipsoid of E(c, P) and the slab {x : |innovation - row . (x - c)| <= half_width}.

    This is Theorem 2 for a scalar datum with L_c = 0. The S-procedure family is
    {x : (1 - lam) q_E(x) + lam q_S(x) <= 1}, lam in [0, 1), with q_S = ((e - g.(x-c)) / D)^2.
    With gamma^2 = g P g / D^2 and eps = e / D its members are
        P(lam) = rho / (1 - lam) [P - lam P g g^T P / (D^2 ((1 - lam) + lam gamma^2))],
        rho = 1 - lam eps^2 (1 - lam) / ((1 - lam) + lam gamma^2),
        c(lam) = c + lam e P g / (D^2 ((1 - lam) + lam gamma^2)),
    and tr P(lam) is minimised over lam by a grid and golden-section search (a 1-D problem;
    the tests check the result against the SDP). The intersection is empty exactly when
    |e| > D + sqrt(g P g): then ``ellipsoid`` is None.
    """
    g = np.asarray(row, dtype=float).reshape(-1)
    p = ellipsoid.shape
    pg = p @ g
    gpg = float(g @ pg)
    if half_width <= 0:
        raise ValueError(f"intersect_slab needs a positive half width, got {half_width}")
    if abs(innovation) > half_width + math.sqrt(max(gpg, 0.0)):
        return SlabResult(None, 1.0)
    if gpg <= 0.0:
        return SlabResult(ellipsoid, 0.0)
    d2 = half_width * half_width
    gamma2 = gpg / d2
    eps2 = innovation * innovation / d2
    t = float(np.trace(p))
    k = float(pg @ pg) / d2

    def trace_at(lam: float) -> float:
        a = 1.0 - lam
        s = a + lam * gamma2
        rho = 1.0 - lam * eps2 * a / s
        return rho * (t - lam * k / s) / a

    lam = _argmin_unit(trace_at)
    if trace_at(lam) >= t:
        return SlabResult(ellipsoid, 0.0)
    a = 1.0 - lam
    s = a + lam * gamma2
    rho = 1.0 - lam * eps2 * a / s
    if rho <= 0.0:
        # The intersection is a single point or numerically so: keep the sound lam = 0 member.
        return SlabResult(ellipsoid, 0.0)
    shape = (rho / a) * (p - (lam / (d2 * s)) * np.outer(pg, pg))
    center = ellipsoid.center + (lam * innovation / (d2 * s)) * pg
    return SlabResult(Ellipsoid(center, shape * (1.0 + CLOSED_FORM_INFLATION)), lam)


def intersect_ellipsoids(a: Ellipsoid, b: Ellipsoid) -> Ellipsoid | None:
    """Min-trace member of the family {x : (1 - lam) q_a(x) + lam q_b(x) <= 1}, lam in [0, 1],
    which contains a & b for every lam; None when the intersection is empty (rho(lam) < 0 for
    some lam) or a single point (rho = 0).

    In the basis x = a + V y that takes A to I and B to diag(1 / mu) (a generalized eigenproblem),
    with t = V^-1 (b - a) and w_i = (1 - lam) + lam mu_i, the member is centred at
    y_i = lam mu_i t_i / w_i with shape V diag(rho / w) V^T, rho = 1 - sum (1 - lam) lam mu_i t_i^2 / w_i.
    """
    import scipy.linalg

    ia, ib = np.linalg.inv(a.shape), np.linalg.inv(b.shape)
    mu, v = scipy.linalg.eigh(0.5 * (ib + ib.T), 0.5 * (ia + ia.T))
    t = np.linalg.solve(v, b.center - a.center)
    col = np.sum(v * v, axis=0)

    def rho_at(lam: float) -> float:
        w = (1 - lam) + lam * mu
        return 1.0 - float(np.sum((1 - lam) * lam * mu * t * t / w))

    def trace_at(lam: float) -> float:
        rho = rho_at(lam)
        return rho * float(np.sum(col / ((1 - lam) + lam * mu))) if rho > 0 else math.inf

    # rho(lam) = 1 - min_x [(1 - lam) q_a + lam q_b] is convex in lam: its least value decides emptiness.
    if rho_at(_argmin_unit(rho_at, upper=1.0)) <= 0.0:
        return None
    lam = _argmin_unit(trace_at, upper=1.0)
    best = min((trace_at(0.0), 0.0), (trace_at(1.0), 1.0), (trace_at(lam), lam))[1]
    if best == 0.0:
        return a
    if best == 1.0:
        return b
    w = (1 - best) + best * mu
    centre = a.center + v @ (best * mu * t / w)
    shape = (v * (rho_at(best) / w)) @ v.T
    return Ellipsoid(centre, shape * (1.0 + CLOSED_FORM_INFLATION))


def _argmin_unit(fn, grid: int = 24, iterations: int = 40, upper: float = 1.0 - 1e-9) -> float:
    """Minimiser of fn on [0, upper]: best point of a grid, refined by golden section around it."""
    hi_limit = upper
    xs = [hi_limit * i / grid for i in range(grid + 1)]
    values = [fn(x) for x in xs]
    best = min(range(len(xs)), key=values.__getitem__)
    lo, hi = xs[max(best - 1, 0)], xs[min(best + 1, grid)]
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    f1, f2 = fn(x1), fn(x2)
    for _ in range(iterations):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - ratio * (hi - lo)
            f1 = fn(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + ratio * (hi - lo)
            f2 = fn(x2)
    candidates = [(values[best], xs[best]), (f1, x1), (f2, x2)]
    return min(candidates)[1]
