"""Contractors on batches of boxes, composable like codac's (``&``, ``|``, q-relaxed intersection).

A contractor maps boxes (n, d) to sub-boxes that keep every solution point (a box with
lo > hi in some dimension is empty). The paver applies one before testing each box, so boxes
shrink without bisection.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class Contractor:
    """Base: ``contract(lo, hi) -> (lo, hi)``, never losing a solution."""

    def contract(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def __and__(self, other: Contractor) -> Contractor:
        return _Sequence([self, other])

    def __or__(self, other: Contractor) -> Contractor:
        return _Union([self, other])


def is_empty(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.any(~(lo <= hi), axis=1)


def _on_nonempty(part: Contractor, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Apply ``part`` to the non-empty boxes only (empty ones stay empty, as (+inf, -inf))."""
    alive = ~is_empty(lo, hi)
    out_lo, out_hi = np.full_like(lo, np.inf), np.full_like(hi, -np.inf)
    if alive.any():
        out_lo[alive], out_hi[alive] = part.contract(lo[alive], hi[alive])
    return out_lo, out_hi


class _Sequence(Contractor):
    """Intersection of the constraints: apply each contractor in turn."""

    def __init__(self, parts: Sequence[Contractor]) -> None:
        self.parts = list(parts)

    def __and__(self, other: Contractor) -> Contractor:
        return _Sequence([*self.parts, other])

    def contract(self, lo, hi):
        for part in self.parts:
            lo, hi = _on_nonempty(part, lo, hi)
        return lo, hi


class _Union(Contractor):
    """Union of the constraints: the hull of what each contractor keeps."""

    def __init__(self, parts: Sequence[Contractor]) -> None:
        self.parts = list(parts)

    def contract(self, lo, hi):
        out_lo, out_hi = np.full_like(lo, np.inf), np.full_like(hi, -np.inf)
        for part in self.parts:
            c_lo, c_hi = _on_nonempty(part, lo, hi)
            alive = ~is_empty(c_lo, c_hi)
            out_lo[alive] = np.minimum(out_lo[alive], c_lo[alive])
            out_hi[alive] = np.maximum(out_hi[alive], c_hi[alive])
        return out_lo, out_hi


class _QInter(Contractor):
    """q-relaxed intersection: points kept by at least m - q of the m contractors.

    Outer approximation by projection (as codac's CtcQInter with projections): in each dimension
    a kept point lies in at least m - q of the contracted intervals, so it lies between the
    (m - q)-th smallest lower end and the (m - q)-th largest upper end.
    """

    def __init__(self, parts: Sequence[Contractor], q: int) -> None:
        if not 0 <= q < len(parts):
            raise ValueError(f"q must be in [0, {len(parts)}), got {q}")
        self.parts, self.q = list(parts), q

    def contract(self, lo, hi):
        m = len(self.parts)
        k = m - self.q
        los, his = [], []
        for part in self.parts:
            c_lo, c_hi = _on_nonempty(part, lo, hi)
            empty = is_empty(c_lo, c_hi)[:, None]
            los.append(np.where(empty, np.inf, c_lo))
            his.append(np.where(empty, -np.inf, c_hi))
        los_a, his_a = np.stack(los), np.stack(his)  # (m, n, d)
        new_lo = np.partition(los_a, k - 1, axis=0)[k - 1]
        new_hi = -np.partition(-his_a, k - 1, axis=0)[k - 1]
        return np.maximum(lo, new_lo), np.minimum(hi, new_hi)


def qinter(parts: Sequence[Contractor], q: int) -> Contractor:
    """The q-relaxed intersection of contractors (points kept by all but at most q of them)."""
    return _QInter(parts, q)

