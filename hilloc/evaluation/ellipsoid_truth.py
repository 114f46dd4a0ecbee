"""The ground-truth judge of ``hilloc.evaluation.truth`` for an ellipse (the ellipsoidal
filter's set, the EKF's confidence ellipse) instead of a polygon.

Between two truth frames the robot is in the lens D of two disks B(p_k, rho_k); a disk of D
inside the ellipse E(q, P) proves *inside*, one that misses it proves *outside*. With
a = (c - q)^T P^-1 (c - q) and P^-1 <= b I (b >= 1 / lambda_min(P)), the triangle inequality in
the P^-1 norm gives, for every x of B(c, rho), sqrt(a) - rho sqrt(b) <= |x - q|_P <=
sqrt(a) + rho sqrt(b). So sqrt(a) + sqrt(s) <= 1 proves inside and sqrt(a) - sqrt(s) > 1
proves outside, s = rho^2 b; both are decided over the rationals from the float entries
(b from a rational lower bound on lambda_min(P), verified exactly). With 120 Hz truth rho is
under a millimetre and this is the point test. The marker is the robot's centre and the body
set is the marker set grown by the robot's radius, so the body's verdict is the marker's.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from hilloc.estimators.ellipsoids import Ellipsoid, exact_quadratic_form
from hilloc.evaluation.truth import INSIDE, OUTSIDE, UNDECIDED, GroundTruth, TruthCheck


def judge_ellipse(truth: GroundTruth, t: float, ellipse: Ellipsoid, max_speed_mps: float) -> TruthCheck | None:
    """The verdict on a 2-D ellipse at time t, or None when no truth frame lies on each side of t."""
    around = truth.neighbours(t)
    if around is None:
        return None
    (t0, p0), (t1, p1) = around
    v = Fraction(max_speed_mps)
    disks = sorted([(p0, v * (Fraction(t) - Fraction(t0))), (p1, v * (Fraction(t1) - Fraction(t)))],
                   key=lambda d: d[1])  # fmt: skip
    gap = t1 - t0
    dx, dy = Fraction(p1[0]) - Fraction(p0[0]), Fraction(p1[1]) - Fraction(p0[1])
    consistent = dx * dx + dy * dy <= (disks[0][1] + disks[1][1]) ** 2
    w = (t - t0) / gap if gap > 0 else 0.0
    shown = (p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1]))
    if not consistent:
        return TruthCheck(UNDECIDED, UNDECIDED, shown, float(disks[0][1]), gap, False)
    b = _inverse_eigen_bound(ellipse.shape)
    found = [disk_verdict(ellipse, centre, reach, b) for centre, reach in disks]
    verdict = INSIDE if INSIDE in found else OUTSIDE if OUTSIDE in found else UNDECIDED
    return TruthCheck(verdict, verdict, shown, float(disks[0][1]), gap, True)


def disk_verdict(ellipse: Ellipsoid, centre, reach: Fraction, inverse_bound: Fraction | None = None) -> str:
    """INSIDE if all of B(centre, reach) is in the ellipse, OUTSIDE if none of it is, else
    UNDECIDED; exact (see the module doc)."""
    a = exact_quadratic_form(ellipse.shape, [Fraction(x) - Fraction(c) for x, c in zip(centre, ellipse.center,
                                                                                          strict=True)])
    b = inverse_bound if inverse_bound is not None else _inverse_eigen_bound(ellipse.shape)
    s = reach * reach * b
    # sqrt(a) + sqrt(s) <= 1  <=>  s <= 1, 1 + s - a >= 0 and 4 s <= (1 + s - a)^2
    m = 1 + s - a
    if s <= 1 and m >= 0 and 4 * s <= m * m:
        return INSIDE
    # sqrt(a) - sqrt(s) > 1  <=>  a - 1 - s > 0 and (a - 1 - s)^2 > 4 s
    n = a - 1 - s
    if n > 0 and n * n > 4 * s:
        return OUTSIDE
    return UNDECIDED


def _inverse_eigen_bound(shape: np.ndarray) -> Fraction:
    """A rational b >= 1 / lambda_min(P) for a 2-D shape P: 1 / l for a rational l <= lambda_min,
    verified exactly (P - l I positive semidefinite); det / tr always qualifies."""
    if shape.shape != (2, 2):
        raise ValueError(f"judge_ellipse: expected a 2-D ellipse, got {shape.shape[0]}-D")
    p, r, q = (Fraction(float(shape[0, 0])), Fraction(float(shape[0, 1])), Fraction(float(shape[1, 1])))
    det, tr = p * q - r * r, p + q
    if det <= 0:
        raise ValueError("judge_ellipse: the shape is not positive definite")
    smallest = float(np.linalg.eigvalsh(shape)[0])
    for guess in (Fraction(smallest), Fraction(smallest * (1 - 1e-9))):
        if guess > 0 and p - guess >= 0 and q - guess >= 0 and (p - guess) * (q - guess) >= r * r:
            return 1 / guess
    return tr / det
