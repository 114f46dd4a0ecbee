"""The ellipsoidal set-valued filter of Calafiore 2005 (Theorems 1-2, Sec. III-C, Appendix C).

The state is one ellipsoid E(x, P) that contains the true state if every noise is inside
its bound and every linearization error inside its bound. ``predict`` solves the SDP of
Theorem 1 (eq. 6-7), ``update`` the SDP of Theorem 2 (eq. 12-14), each minimising tr P,
with cvxpy and Clarabel (SCS as fallback) on a parametrized problem compiled once per size.

Linearization errors (Appendix C). The remainder of the first-order expansion about the
centre is written R(x) = L p with ||p|| <= ||W (x - x_hat)||; the paper's form is W = I and
L = sqrt(r)/2 ||E|| diag(m_i), m_i bounding the Hessian norms over the ellipsoid
(``appendix_c_remainder``). A model may give a tighter (L, W) it can prove; the
S-procedure and both theorems carry over unchanged with E^T E replaced by E^T W^T W E in
Omega. Default: the remainder is bounded (a guarantee). ``paper_mode`` sets L_a = L_c = 0
as Sec. IV does; such steps are marked not guaranteed unless the model is linear.

Every solve is checked a posteriori: with the solver's multipliers tau the LMI holds iff
the Schur complement P - X S(tau)^{-1} X^T is PSD and S(tau) > 0. A deficit is covered by
inflating P (counted); a non-optimal status is never taken as is (the same check, counted);
multipliers that admit no verified P fall back to a sound outer bound (prediction: the
Minkowski sum of the three terms; update: the prediction is carried). Where the remainder
is zero the optimum has a closed form (``hilloc.estimators.ellipsoids``), used by default.

Fault detection (remark after Theorem 2): an update whose feasible set is empty (proved
by the data, or an SDP answering infeasible or with tr P numerically 0) is a measurement
fault: the datum is dropped, the prediction carried over, and the status says so.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from functools import cache
from typing import Protocol

import numpy as np
import scipy.linalg

from hilloc.estimators.ellipsoids import Ellipsoid, intersect_slab, minkowski_outer
from hilloc.estimators.lmi import assemble_symmetric, solve_lmi, symmetric_basis

# P is always grown by (deficit + VERIFY_MARGIN tr P) I, deficit = max(0, -lambda_min(Schur complement)),
# so the reported ellipsoid holds with margin; a deficit above VERIFY_TOLERANCE tr P (beyond the
# solvers' ~1e-8 accuracy) is counted as an inflation.
VERIFY_TOLERANCE = 1e-6
VERIFY_MARGIN = 1e-9
# tr P below this fraction of the predicted trace is "numerically zero" (the paper's fault rule).
FAULT_TRACE_FRACTION = 1e-9
# "CLARABEL": Clarabel on the conic form built here; "CVXPY-CLARABEL", "CVXPY-SCS": through cvxpy.
SOLVERS = ("CLARABEL", "CVXPY-CLARABEL", "CVXPY-SCS")


@dataclass(frozen=True)
class Remainder:
    """The linearization error bound: R(x) = L p for some ||p|| <= ||W (x - x_hat)||."""

    L: np.ndarray  # (outputs, m)
    W: np.ndarray  # (k, n)


def appendix_c_remainder(hessian_bounds: np.ndarray, ellipsoid: Ellipsoid) -> Remainder:
    """Appendix C: L = sqrt(r)/2 ||E|| diag(m_1..m_r), W = I, where m_i >= ||Hessian of f_i||
    over the ellipsoid (r outputs; the paper's sqrt(n) for r = n)."""
    m = np.asarray(hessian_bounds, dtype=float).reshape(-1)
    if np.any(m < 0) or not np.all(np.isfinite(m)):
        raise ValueError(f"appendix_c_remainder: Hessian bounds must be finite and >= 0, got {m}")
    scale = math.sqrt(m.size) / 2.0 * ellipsoid.spectral_radius
    return Remainder(np.diag(scale * m), np.eye(ellipsoid.dim))


class ProcessModel(Protocol):
    """x+ = f(x, u) + B w, ||w|| <= 1 (eq. 1)."""

    def linearize(self, x: np.ndarray, dt_s: float, control) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f(x, u), A = df/dx, B) at x."""
        ...

    def remainder(self, ellipsoid: Ellipsoid, dt_s: float, control) -> Remainder | None:
        """The bound on f's linearization error over ``ellipsoid``; None: f is affine in x."""
        ...


class MeasurementModel(Protocol):
    """y = h(x) + D v, ||v|| <= 1 (eq. 2)."""

    def linearize(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(h(x), C = dh/dx) at x."""
        ...

    def noise(self) -> np.ndarray:
        """D."""
        ...

    def residual(self, y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
        """y - y_hat (wrapped, for angles)."""
        ...

    def remainder(self, ellipsoid: Ellipsoid) -> Remainder | None:
        """The bound on h's linearization error over ``ellipsoid``; None: h is affine."""
        ...


@dataclass(frozen=True)
class EllipsoidalConfig:
    """``method``: "auto" (closed form where the remainder is zero, SDP otherwise), "sdp"
    (always the SDP), or "closed-form" (always; a nonzero remainder is then covered by a
    looser but sound bound: a third Minkowski term, or the slab widened by L max||W dx||).
    ``paper_mode``: L_a = L_c = 0 as in Sec. IV (not guaranteed for nonlinear models).
    ``solver`` then ``fallback_solver`` (empty: none) from ``SOLVERS``."""

    method: str = "auto"
    paper_mode: bool = False
    solver: str = "CLARABEL"
    fallback_solver: str = "CVXPY-SCS"

    def __post_init__(self) -> None:
        if self.method not in ("auto", "sdp", "closed-form"):
            raise ValueError(f"EllipsoidalConfig.method must be auto, sdp or closed-form, got {self.method!r}")
        for name in self.solvers:
            if name not in SOLVERS:
                raise ValueError(f"EllipsoidalConfig: unknown solver {name!r}; known: {', '.join(SOLVERS)}")

    @property
    def solvers(self) -> tuple[str, ...]:
        return (self.solver, self.fallback_solver) if self.fallback_solver else (self.solver,)


@dataclass(frozen=True)
class EllipsoidalState:
    """The current set; ``guaranteed`` is False once a step used an unbounded remainder."""

    ellipsoid: Ellipsoid
    guaranteed: bool = True


@dataclass(frozen=True)
class EllipsoidStepStatus:
    """The outcome of one predict or update.

    ``ok`` is False for a measurement fault (the datum was dropped, the prediction kept);
    ``method`` names the path ("closed-form", "sdp:CLARABEL", "sdp:SCS", "fallback",
    "carried"); ``inflated`` is True when the a-posteriori check had to grow the solver's P.
    """

    ok: bool
    method: str
    guaranteed: bool
    verified: bool = True
    inflated: bool = False
    fault: str | None = None


EVENTS_KEPT = 1000


@dataclass
class FilterCounters:
    """Counts of the events the issue asks to be counted."""

    solves: int = 0
    inflated: int = 0
    non_optimal: int = 0
    solver_fallbacks: int = 0
    unverified: int = 0
    faults: int = 0
    not_guaranteed_steps: int = 0
    events: deque[str] = field(default_factory=lambda: deque(maxlen=EVENTS_KEPT))  # the newest (a live run is long)


class EllipsoidalFilter:
    """Calafiore's robust set-valued nonlinear filter, as a plain estimator object::

    filt = EllipsoidalFilter(process, Ellipsoid(x0, P0))
    filt.predict(dt_s, control)
    status = filt.update(y, measurement_model)
    filt.state.ellipsoid  # contains the truth while the bounds hold
    """

    def __init__(self, process: ProcessModel, initial: Ellipsoid, config: EllipsoidalConfig | None = None) -> None:
        self.process = process
        self.config = config or EllipsoidalConfig()
        self.counters = FilterCounters()
        self._state = EllipsoidalState(initial, True)

    @property
    def state(self) -> EllipsoidalState:
        return self._state

    def reinitialize(self, ellipsoid: Ellipsoid) -> None:
        """Start over from a set known to contain the state (guarantee restored)."""
        self._state = EllipsoidalState(ellipsoid, True)

    def restore(self, state: EllipsoidalState) -> None:
        self._state = state

    # ----- prediction (Theorem 1) --------------------------------------------------------
    def predict(self, dt_s: float, control=None) -> EllipsoidStepStatus:
        """E(k+1|k) from eq. (6)-(7): contains f(x, u) + B w for every x in E(k), ||w|| <= 1."""
        if not (dt_s >= 0 and math.isfinite(dt_s)):
            raise ValueError(f"predict needs a finite dt_s >= 0, got {dt_s}")
        prior = self._state.ellipsoid
        f_hat, a, b = self.process.linearize(prior.center, dt_s, control)
        remainder = self.process.remainder(prior, dt_s, control)
        guaranteed = True
        if remainder is not None and self.config.paper_mode:
            remainder, guaranteed = None, False
        e = prior.factor
        ae = a @ e
        if remainder is None and self.config.method != "sdp":
            shape = minkowski_outer([ae @ ae.T, b @ b.T])
            return self._set(Ellipsoid(f_hat, shape), EllipsoidStepStatus(True, "closed-form", guaranteed))
        if remainder is not None and self.config.method == "closed-form":
            return self._set(Ellipsoid(f_hat, _three_term_outer(ae, b, remainder, e)),
                             EllipsoidStepStatus(True, "closed-form", guaranteed))  # fmt: skip
        lmat = remainder.L if remainder is not None else np.zeros((prior.dim, 1))
        wmat = remainder.W if remainder is not None else np.zeros((1, prior.dim))
        we = wmat @ e
        sdp = _prediction_sdp(prior.dim, b.shape[1], lmat.shape[1])
        solved = sdp.solve(ae, b, lmat, we.T @ we, self.config.solvers)
        self.counters.solves += 1
        shape, status = self._verified_prediction(solved, ae, b, lmat, we.T @ we, guaranteed)
        if shape is None:
            shape = (
                _three_term_outer(ae, b, remainder, e)
                if remainder is not None
                else minkowski_outer([ae @ ae.T, b @ b.T])
            )
        return self._set(Ellipsoid(f_hat, shape), status)

    def _verified_prediction(self, solved, ae, b, lmat, g, guaranteed):
        if solved.status is None:
            self.counters.unverified += 1
            return None, EllipsoidStepStatus(True, "fallback", guaranteed, verified=False)
        self._count_solve(solved)
        tz, tw, ta = solved.taus
        total = tz + tw
        if total > 1.0:  # scaling the multipliers down keeps the LMI's structure, grows P
            tz, tw, ta = tz / total, tw / total, ta / total
        n = ae.shape[0]
        # A block whose columns of X are zero constrains nothing (S is block diagonal): leave it out.
        blocks, columns = [], [ae]
        if not np.any(lmat):
            ta = 0.0
        blocks.append(tz * np.eye(n) - ta * g)
        if np.any(b):
            blocks.append(tw * np.eye(b.shape[1]))
            columns.append(b)
        if np.any(lmat):
            blocks.append(ta * np.eye(lmat.shape[1]))
            columns.append(lmat)
        x = np.hstack(columns)
        shape, inflated = _schur_verified(solved.P, x, scipy.linalg.block_diag(*blocks))
        if shape is None:
            self.counters.unverified += 1
            return None, EllipsoidStepStatus(True, "fallback", guaranteed, verified=False)
        if inflated:
            self.counters.inflated += 1
        return shape, EllipsoidStepStatus(True, solved.method, guaranteed, inflated=inflated)

    # ----- measurement update (Theorem 2) -------------------------------------------------
    def update(self, y: np.ndarray, model: MeasurementModel) -> EllipsoidStepStatus:
        """E(k+1) from eq. (12)-(14): contains every x of E(k+1|k) compatible with y."""
        prior = self._state.ellipsoid
        y = np.atleast_1d(np.asarray(y, dtype=float))
        h_hat, c = model.linearize(prior.center)
        innovation = np.atleast_1d(model.residual(y, h_hat))
        dmat = np.atleast_2d(model.noise())
        remainder = model.remainder(prior)
        guaranteed = self._state.guaranteed
        if remainder is not None and self.config.paper_mode:
            remainder, guaranteed = None, False
        e = prior.factor
        if _provably_empty(innovation, c @ e, dmat, remainder, e):
            return self._fault("closed-form", f"innovation {_fmt(innovation)} outside every bound", guaranteed)
        scalar = y.size == 1 and dmat.size == 1
        if scalar and self.config.method != "sdp" and (remainder is None or self.config.method == "closed-form"):
            half = abs(float(dmat[0, 0]))
            if remainder is not None:
                half += float(np.linalg.norm(remainder.L, 2)) * float(np.linalg.norm(remainder.W @ e, 2))
            result = intersect_slab(prior, c[0], float(innovation[0]), half)
            if result.ellipsoid is None:
                return self._fault("closed-form", f"innovation {_fmt(innovation)} outside the slab", guaranteed)
            return self._set_update(result.ellipsoid, EllipsoidStepStatus(True, "closed-form", guaranteed))
        # No remainder: no p in xi (a free p would make S singular at the optimum).
        lmat = remainder.L if remainder is not None else np.zeros((y.size, 0))
        wmat = remainder.W if remainder is not None else np.zeros((0, prior.dim))
        phi_y = np.hstack([-innovation.reshape(-1, 1), c @ e, dmat, lmat])
        psi = scipy.linalg.null_space(phi_y)
        n, nv, m = prior.dim, dmat.shape[1], lmat.shape[1]
        we = wmat @ e
        omegas = _update_omegas(n, nv, m, we.T @ we)
        s_blocks = [psi.T @ om @ psi for om in omegas]
        x_lin = e @ psi[1 : 1 + n]
        sdp = _update_sdp(n, psi.shape[1])
        solved = sdp.solve(psi[0:1], x_lin, s_blocks, self.config.solvers)
        self.counters.solves += 1
        if solved.status == "infeasible":
            return self._fault(solved.method, "the update SDP is infeasible", guaranteed)
        if solved.status is None:
            self.counters.unverified += 1
            return self._carry(prior, "no solver answered")
        self._count_solve(solved)
        if float(np.trace(solved.P)) < FAULT_TRACE_FRACTION * prior.trace:
            return self._fault(solved.method, "tr P numerically zero", guaranteed)
        x = np.outer(solved.d, psi[0]) + x_lin
        shape, inflated = _update_verified(solved.P, x, s_blocks, solved.taus)
        if shape is None:
            self.counters.unverified += 1
            return self._carry(prior, "the solver's multipliers admit no verified ellipsoid")
        if inflated:
            self.counters.inflated += 1
        status = EllipsoidStepStatus(True, solved.method, guaranteed, inflated=inflated)
        return self._set_update(Ellipsoid(prior.center - solved.d, shape), status)

    # ----- helpers ------------------------------------------------------------------------
    def _count_solve(self, solved) -> None:
        if solved.status != "optimal":
            self.counters.non_optimal += 1
        if solved.method != f"sdp:{self.config.solver}":
            self.counters.solver_fallbacks += 1

    def _set(self, ellipsoid: Ellipsoid, status: EllipsoidStepStatus) -> EllipsoidStepStatus:
        if not status.guaranteed:
            self.counters.not_guaranteed_steps += 1
        self._state = EllipsoidalState(ellipsoid, self._state.guaranteed and status.guaranteed)
        return status

    def _set_update(self, ellipsoid: Ellipsoid, status: EllipsoidStepStatus) -> EllipsoidStepStatus:
        return self._set(ellipsoid, status)

    def _fault(self, method: str, why: str, guaranteed: bool) -> EllipsoidStepStatus:
        """The datum is dropped and the prediction (still a valid set) carried. ``guaranteed``
        False: the fault itself may be an artefact of a neglected remainder (paper mode)."""
        self.counters.faults += 1
        message = f"measurement fault: {why}; datum dropped, prediction carried"
        self.counters.events.append(message)
        return EllipsoidStepStatus(False, method, guaranteed, fault=message)

    def _carry(self, prior: Ellipsoid, why: str) -> EllipsoidStepStatus:
        self.counters.events.append(f"update not verified ({why}); prediction carried")
        return EllipsoidStepStatus(True, "carried", self._state.guaranteed, verified=False)


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"


def _three_term_outer(ae: np.ndarray, b: np.ndarray, remainder: Remainder, e: np.ndarray) -> np.ndarray:
    """Outer bound of A E z + B w + L p, ||p|| <= ||W E z|| <= ||W E||: three independent terms."""
    reach = float(np.linalg.norm(remainder.W @ e, 2))
    lp = remainder.L * reach
    return minkowski_outer([ae @ ae.T, b @ b.T, lp @ lp.T])


def _provably_empty(innovation, ce, dmat, remainder, e) -> bool:
    """The datum is inconsistent with the prediction whatever z, v, p: ||e|| > ||CE|| + ||D|| + ||L|| ||WE||
    (row by row when D is diagonal, which is tighter)."""
    extra = 0.0
    if remainder is not None:
        extra = float(np.linalg.norm(remainder.L, 2)) * float(np.linalg.norm(remainder.W @ e, 2))
    if dmat.shape[0] == dmat.shape[1] and np.allclose(dmat, np.diag(np.diag(dmat)), atol=0.0):
        reach = np.linalg.norm(ce, axis=1) + np.abs(np.diag(dmat)) + extra
        return bool(np.any(np.abs(innovation) > reach * (1 + 1e-12)))
    reach = float(np.linalg.norm(ce, 2)) + float(np.linalg.norm(dmat, 2)) + extra
    return float(np.linalg.norm(innovation)) > reach * (1 + 1e-12)


def _update_omegas(n: int, nv: int, m: int, g: np.ndarray) -> list[np.ndarray]:
    """Omega_m of eq. (14) split as O0 + tau_z Oz + tau_v Ov + tau_c Oc over xi = [1, z, v, p]."""
    size = 1 + n + nv + m
    o0, oz, ov, oc = (np.zeros((size, size)) for _ in range(4))
    o0[0, 0] = 1.0
    oz[0, 0] = -1.0
    oz[1 : 1 + n, 1 : 1 + n] = np.eye(n)
    ov[0, 0] = -1.0
    ov[1 + n : 1 + n + nv, 1 + n : 1 + n + nv] = np.eye(nv)
    oc[1 : 1 + n, 1 : 1 + n] = -g
    oc[1 + n + nv :, 1 + n + nv :] = np.eye(m)
    return [o0, oz, ov, oc]


def _schur_verified(p: np.ndarray, x: np.ndarray, s: np.ndarray) -> tuple[np.ndarray | None, bool]:
    """A P' >= P with [[P', X], [X^T, S]] >= 0 verified by its Schur complement, or None.

    S must be positive definite (by Cholesky, with margin); then P' = P + (deficit + margin) I
    where deficit = max(0, -lambda_min(P - X S^-1 X^T)). ``inflated`` is True when the
    deficit exceeded the tolerance (the solver's P was materially short).
    """
    s = 0.5 * (s + s.T)
    scale = max(float(np.max(np.abs(s))), 1e-300)
    if not np.all(np.isfinite(s)) or float(np.linalg.eigvalsh(s)[0]) <= VERIFY_MARGIN * scale:
        return None, False
    try:
        chol = np.linalg.cholesky(s)
    except np.linalg.LinAlgError:
        return None, False
    y = np.linalg.solve(chol, x.T)
    needed = y.T @ y
    p = 0.5 * (p + p.T)
    residual = p - needed
    trace = max(float(np.trace(p)), float(np.trace(needed)), 1e-300)
    deficit = max(0.0, -float(np.linalg.eigvalsh(residual)[0]))
    inflated = deficit > VERIFY_TOLERANCE * trace
    grown = p + (deficit + VERIFY_MARGIN * trace) * np.eye(p.shape[0])
    return grown, inflated


_SHRINKS = (1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3)
_MAX_GROWTH = 1e-2


def _update_verified(p, x, s_blocks, taus) -> tuple[np.ndarray | None, bool]:
    """A P' = (1 + alpha) P (plus a margin) for which eq. (13) holds with perturbed multipliers.

    At the optimum S(tau) is singular: along the centre's direction of eta (where also
    X eta = 0), and along (v, p) when a multiplier is 0 (a datum that cuts nothing). So the
    multipliers are moved inside: tau_z (1 - delta), tau_v (1 - delta) + delta / 4,
    tau_c (1 - delta) + delta / 4, which gives S' = (1 - delta) S + delta psi_0 psi_0^T
    + delta / 4 (S_v + S_c), positive along those directions. The LMI then holds iff
    (1 + alpha) S' >= X^T P^{-1} X (Schur on P' > 0): the least alpha is the largest
    generalized eigenvalue minus 1. The delta with the least alpha (<= 1 %) is taken.
    """
    p = 0.5 * (p + p.T)
    trace = float(np.trace(p))
    if not (np.all(np.isfinite(p)) and trace > 0):
        return None, False
    p = p + VERIFY_MARGIN * trace * np.eye(p.shape[0])
    try:
        chol = np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        return None, False
    y = np.linalg.solve(chol, x)
    xpx = y.T @ y
    s0, sz, sv, sc = s_blocks
    tz, tv, tc = taus
    best = None
    for delta in _SHRINKS:
        s_new = s0 + (1 - delta) * tz * sz + ((1 - delta) * tv + delta / 4) * sv + ((1 - delta) * tc + delta / 4) * sc
        s_new = 0.5 * (s_new + s_new.T)
        scale = max(float(np.max(np.abs(s_new))), 1.0)
        s_check = s_new - VERIFY_MARGIN * scale * np.eye(s_new.shape[0])
        try:
            top = float(scipy.linalg.eigh(xpx, s_check, eigvals_only=True)[-1])
        except (np.linalg.LinAlgError, ValueError):
            continue
        alpha = max(0.0, top * (1 + VERIFY_MARGIN) - 1.0)
        if best is None or alpha < best:
            best = alpha
    if best is None or best > _MAX_GROWTH:
        return None, False
    return p * (1.0 + best), best > VERIFY_TOLERANCE


# ----- the SDPs, compiled once per size ---------------------------------------------------
@dataclass
class _Solved:
    status: str | None  # "optimal", "optimal_inaccurate", "infeasible", None (no solver answered)
    method: str
    P: np.ndarray | None = None
    d: np.ndarray | None = None
    taus: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _solve_cvxpy(problem, name: str) -> str:
    import cvxpy as cp

    try:
        if name == "CVXPY-SCS":
            problem.solve(solver=cp.SCS, eps=1e-8, max_iters=20000)
        else:
            problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return "failed"
    status = problem.status
    if status == cp.OPTIMAL:
        return "optimal"
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return "infeasible"
    if status == cp.OPTIMAL_INACCURATE:
        return "optimal_inaccurate"
    return "failed"


def _first_answer(attempts) -> _Solved:
    """The first solver that answers (optimal, inaccurate or infeasible); None if none does."""
    last = "sdp:none"
    for name, attempt in attempts:
        last = f"sdp:{name}"
        solved = attempt()
        if solved.status is not None:
            return solved
    return _Solved(None, last)


class _PredictionSDP:
    """Theorem 1 with the centre at f(x_hat, u): for Phi's first column zero the optimum
    is there (the LMI is invariant under z, w, p -> -z, -w, -p), leaving
        min tr P  s.t. [[P, AE, B, L], [., tz I - ta G, 0, 0], [., 0, tw I, 0], [., 0, 0, ta I]] >= 0,
        tz + tw <= 1, tau >= 0,   G = E^T W^T W E.
    Solved directly by Clarabel (``hilloc.estimators.lmi``) or through cvxpy (a DPP problem
    built on first use and compiled once)."""

    def __init__(self, n: int, nw: int, m: int) -> None:
        self.n, self.nw, self.m = n, nw, m
        self._cvxpy: dict[str, _Namespace] = {}  # one per solver: cvxpy recompiles on a solver change
        basis, self._trace = symmetric_basis(n)
        size = 2 * n + nw + m
        q = len(basis)
        fs = np.zeros((q + 3, size, size))
        fs[:q, :n, :n] = basis
        fs[q, n : 2 * n, n : 2 * n] = np.eye(n)
        fs[q + 1, 2 * n : 2 * n + nw, 2 * n : 2 * n + nw] = np.eye(nw)
        fs[q + 2, 2 * n + nw :, 2 * n + nw :] = np.eye(m)
        self._fs = fs
        g = np.zeros((4, q + 3))
        g[0, q], g[1, q + 1], g[2, q + 2] = -1.0, -1.0, -1.0
        g[3, q], g[3, q + 1] = 1.0, 1.0
        self._g, self._h = g, np.array([0.0, 0.0, 0.0, 1.0])

    def solve(self, ae, b, lmat, g, solvers: tuple[str, ...]) -> _Solved:
        g = 0.5 * (g + g.T)
        attempts = [(name, lambda name=name: self._solve_one(name, ae, b, lmat, g)) for name in solvers]
        return _first_answer(attempts)

    def _solve_one(self, name, ae, b, lmat, g) -> _Solved:
        method = f"sdp:{name}"
        if name == "CLARABEL":
            n = self.n
            f0 = np.zeros(self._fs.shape[1:])
            f0[:n, n:] = np.hstack([ae, b, lmat])
            f0[n:, :n] = f0[:n, n:].T
            fs = self._fs.copy()
            fs[-1, n : 2 * n, n : 2 * n] = -g
            c = np.concatenate([self._trace, np.zeros(3)])
            status, x = solve_lmi(c, f0, fs, self._g, self._h)
            if x is None:
                return _Solved("infeasible" if status == "infeasible" else None, method)
            q = len(self._trace)
            return _Solved(status, method, assemble_symmetric(n, x[:q]), None, tuple(float(t) for t in x[q:]))
        prob = self._cvxpy_problem(name)
        prob.ae.value, prob.b.value, prob.lmat.value, prob.g.value = ae, b, lmat, g
        status = _solve_cvxpy(prob.problem, name)
        if status not in ("optimal", "optimal_inaccurate") or prob.p.value is None:
            return _Solved("infeasible" if status == "infeasible" else None, method)
        taus = (float(prob.tz.value), float(prob.tw.value), float(prob.ta.value))
        return _Solved(status, method, np.array(prob.p.value), None, taus)

    def _cvxpy_problem(self, name: str):
        if name not in self._cvxpy:
            import cvxpy as cp

            n, nw, m = self.n, self.nw, self.m
            v = _Namespace()
            v.ae, v.b, v.lmat = cp.Parameter((n, n)), cp.Parameter((n, nw)), cp.Parameter((n, m))
            v.g = cp.Parameter((n, n), symmetric=True)
            v.p = cp.Variable((n, n), symmetric=True)
            v.tz, v.tw, v.ta = cp.Variable(nonneg=True), cp.Variable(nonneg=True), cp.Variable(nonneg=True)
            zero = cp.Constant
            mat = cp.bmat([
                [v.p, v.ae, v.b, v.lmat],
                [v.ae.T, v.tz * np.eye(n) - v.ta * v.g, zero(np.zeros((n, nw))), zero(np.zeros((n, m)))],
                [v.b.T, zero(np.zeros((nw, n))), v.tw * np.eye(nw), zero(np.zeros((nw, m)))],
                [v.lmat.T, zero(np.zeros((m, n))), zero(np.zeros((m, nw))), v.ta * np.eye(m)],
            ])  # fmt: skip
            v.problem = cp.Problem(cp.Minimize(cp.trace(v.p)), [0.5 * (mat + mat.T) >> 0, v.tz + v.tw <= 1])
            self._cvxpy[name] = v
        return self._cvxpy[name]


class _UpdateSDP:
    """Theorem 2 over eta (xi = Psi eta): with d = x_hat(k+1|k) - x_hat(k+1),
        min tr P  s.t. [[P, d Psi_0 + E Psi_z], [., S0 + tz Sz + tv Sv + tc Sc]] >= 0, tau >= 0,
    where S_i = Psi^T Omega_i Psi (eq. 13-14). Solved as ``_PredictionSDP``."""

    def __init__(self, n: int, k: int) -> None:
        self.n, self.k = n, k
        self._cvxpy: dict[str, _Namespace] = {}  # one per solver: cvxpy recompiles on a solver change
        basis, self._trace = symmetric_basis(n)
        q = len(basis)
        fs = np.zeros((q + n + 3, n + k, n + k))
        fs[:q, :n, :n] = basis
        self._fs = fs
        g = np.zeros((3, q + n + 3))
        g[0, q + n], g[1, q + n + 1], g[2, q + n + 2] = -1.0, -1.0, -1.0
        self._g, self._h = g, np.zeros(3)

    def solve(self, psi0, x_lin, s_blocks, solvers: tuple[str, ...]) -> _Solved:
        s_blocks = [0.5 * (b + b.T) for b in s_blocks]
        attempts = [(name, lambda name=name: self._solve_one(name, psi0, x_lin, s_blocks)) for name in solvers]
        return _first_answer(attempts)

    def _solve_one(self, name, psi0, x_lin, s_blocks) -> _Solved:
        method = f"sdp:{name}"
        n = self.n
        if name == "CLARABEL":
            q = len(self._trace)
            f0 = np.zeros(self._fs.shape[1:])
            f0[:n, n:], f0[n:, :n], f0[n:, n:] = x_lin, x_lin.T, s_blocks[0]
            fs = self._fs.copy()
            for i in range(n):
                fs[q + i, i, n:] = psi0[0]
                fs[q + i, n:, i] = psi0[0]
            for j in range(3):
                fs[q + n + j, n:, n:] = s_blocks[j + 1]
            c = np.concatenate([self._trace, np.zeros(n + 3)])
            status, x = solve_lmi(c, f0, fs, self._g, self._h)
            if x is None:
                return _Solved("infeasible" if status == "infeasible" else None, method)
            taus = tuple(float(t) for t in x[q + n :])
            return _Solved(status, method, assemble_symmetric(n, x[:q]), np.array(x[q : q + n]), taus)
        prob = self._cvxpy_problem(name)
        prob.psi0.value, prob.x_lin.value = psi0, x_lin
        for par, val in zip(prob.s, s_blocks, strict=True):
            par.value = val
        status = _solve_cvxpy(prob.problem, name)
        if status not in ("optimal", "optimal_inaccurate") or prob.p.value is None:
            return _Solved("infeasible" if status == "infeasible" else None, method)
        taus = tuple(float(t.value) for t in prob.t)
        return _Solved(status, method, np.array(prob.p.value), np.array(prob.d.value), taus)

    def _cvxpy_problem(self, name: str):
        if name not in self._cvxpy:
            import cvxpy as cp

            n, k = self.n, self.k
            v = _Namespace()
            v.psi0, v.x_lin = cp.Parameter((1, k)), cp.Parameter((n, k))
            v.s = [cp.Parameter((k, k), symmetric=True) for _ in range(4)]
            v.p = cp.Variable((n, n), symmetric=True)
            v.d = cp.Variable(n)
            v.t = [cp.Variable(nonneg=True) for _ in range(3)]
            x = cp.reshape(v.d, (n, 1), order="F") @ v.psi0 + v.x_lin
            s = v.s[0] + v.t[0] * v.s[1] + v.t[1] * v.s[2] + v.t[2] * v.s[3]
            mat = cp.bmat([[v.p, x], [x.T, s]])
            v.problem = cp.Problem(cp.Minimize(cp.trace(v.p)), [0.5 * (mat + mat.T) >> 0])
            self._cvxpy[name] = v
        return self._cvxpy[name]


class _Namespace:
    """The cvxpy parameters, variables and problem of one SDP."""


@cache
def _prediction_sdp(n: int, nw: int, m: int) -> _PredictionSDP:
    return _PredictionSDP(n, nw, m)


@cache
def _update_sdp(n: int, k: int) -> _UpdateSDP:
    return _UpdateSDP(n, k)
