"""Small LMI programs handed to Clarabel in its own conic form, without a modelling layer.

    minimise c^T x  subject to  F_0 + sum_i x_i F_i >= 0 (PSD),  G x <= h.

cvxpy spends about 1.5 ms per solve re-applying parameters and unpacking duals on problems
this small (n = 3); Clarabel itself needs a fraction of that. The filter's SDPs have a fixed
structure, so their F_i are built directly (the "compilation") and only the numbers change.
The tests check these solves against the same problems written in cvxpy.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import scipy.sparse


@cache
def _svec_index(size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clarabel's PSD triangle: upper triangle by columns, off-diagonals scaled by sqrt(2)."""
    rows, cols = [], []
    for j in range(size):
        for i in range(j + 1):
            rows.append(i)
            cols.append(j)
    r, c = np.array(rows), np.array(cols)
    scale = np.where(r == c, 1.0, math.sqrt(2.0))
    return r, c, scale


def solve_lmi(
    c: np.ndarray, f0: np.ndarray, fs: np.ndarray, g: np.ndarray, h: np.ndarray
) -> tuple[str, np.ndarray | None]:
    """Solve the program above; ``fs`` has shape (len(x), N, N). Returns (status, x) with status
    "optimal", "optimal_inaccurate", "infeasible" or "failed"."""
    import clarabel

    size = f0.shape[0]
    r, col, scale = _svec_index(size)
    a_psd = -(fs[:, r, col] * scale).T
    b_psd = f0[r, col] * scale
    a = scipy.sparse.csc_matrix(np.vstack([g, a_psd]))
    b = np.concatenate([h, b_psd])
    cones = [clarabel.NonnegativeConeT(g.shape[0]), clarabel.PSDTriangleConeT(size)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    n = len(c)
    solver = clarabel.DefaultSolver(scipy.sparse.csc_matrix((n, n)), np.asarray(c, float), a, b, cones, settings)
    solution = solver.solve()
    status = str(solution.status)
    if status == "Solved":
        return "optimal", np.array(solution.x)
    if status == "AlmostSolved":
        return "optimal_inaccurate", np.array(solution.x)
    if "Infeasible" in status and "Dual" not in status:
        return "infeasible", None
    return "failed", None


@cache
def symmetric_basis(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The basis of n x n symmetric matrices (E_ij + E_ji for i < j, E_ii) and its trace weights."""
    mats, weights = [], []
    for j in range(n):
        for i in range(j + 1):
            m = np.zeros((n, n))
            m[i, j] = m[j, i] = 1.0
            mats.append(m)
            weights.append(1.0 if i == j else 0.0)
    return np.array(mats), np.array(weights)


def assemble_symmetric(n: int, values: np.ndarray) -> np.ndarray:
    """The symmetric matrix with these coordinates in ``symmetric_basis(n)``."""
    basis, _ = symmetric_basis(n)
    return np.tensordot(values, basis, axes=1)
