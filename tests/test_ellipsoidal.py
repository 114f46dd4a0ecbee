"""The ellipsoidal set-valued filter (Calafiore 2005) and its EKF baseline.

Containment is decided soundly (``Ellipsoid.contains``: exact rational arithmetic near the
boundary). Worst cases are built on purpose: true states on the prior's boundary and noise at
its bound, which is where an outer bound that is not one fails.
"""

from __future__ import annotations

import json
import math
from fractions import Fraction

import numpy as np
import pytest

import hilloc.estimators.ellipsoidal as el
from hilloc.cli import main
from hilloc.estimators.ekf import ExtendedKalmanFilter, confidence_radius
from hilloc.estimators.ellipsoidal import SOLVERS, EllipsoidalConfig, EllipsoidalFilter, EllipsoidalState
from hilloc.estimators.ellipsoids import Ellipsoid, exact_quadratic_form, intersect_slab, minkowski_outer
from hilloc.simulation import calafiore as cal


class Linear:
    """x+ = A x + B w."""

    def __init__(self, a, b):
        self.a, self.b = np.asarray(a, float), np.asarray(b, float)

    def linearize(self, x, dt_s, control):
        return self.a @ x, self.a, self.b

    def remainder(self, ellipsoid, dt_s, control):
        return None


class Scalar:
    """y = c . x + d v, |v| <= 1."""

    def __init__(self, c, d):
        self.c, self.d = np.atleast_2d(np.asarray(c, float)), float(d)

    def linearize(self, x):
        return self.c @ x, self.c

    def noise(self):
        return np.array([[self.d]])

    def residual(self, y, y_hat):
        return np.atleast_1d(y) - np.atleast_1d(y_hat)

    def remainder(self, ellipsoid):
        return None


def random_ellipsoid(rng, n=3):
    m = rng.normal(size=(n, n))
    return Ellipsoid(rng.normal(size=n), m @ m.T + 0.05 * np.eye(n))


def boundary_points(ellipsoid, rng, count):
    z = rng.normal(size=(count, ellipsoid.dim))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    return ellipsoid.center + z @ ellipsoid.factor.T


# ----- the value type ---------------------------------------------------------------------
def test_contains_decides_the_boundary_exactly():
    unit = Ellipsoid(np.zeros(3), np.eye(3))
    assert unit.contains(np.array([1.0, 0.0, 0.0]))
    assert not unit.contains(np.array([math.nextafter(1.0, 2.0), 0.0, 0.0]))
    point = np.array([0.6, 0.8, 0.0])  # 0.6^2 + 0.8^2 is not 1 in binary
    exact = Fraction(0.6) ** 2 + Fraction(0.8) ** 2
    assert unit.contains(point) == (exact <= 1)
    shape = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.1], [0.0, 0.1, 0.5]])
    d = np.array([0.1, -0.2, 0.3])
    assert exact_quadratic_form(shape, d) == pytest.approx(d @ np.linalg.solve(shape, d), rel=1e-12)


def test_minkowski_closed_form_contains_every_sum():
    rng = np.random.default_rng(0)
    a, b = random_ellipsoid(rng), random_ellipsoid(rng)
    s = a.minkowski_sum(b)
    for p, q in zip(boundary_points(a, rng, 300), boundary_points(b, rng, 300), strict=True):
        assert s.contains(p + q)


# ----- closed forms against the SDPs ------------------------------------------------------
SOLVER_TOLERANCE = {"CLARABEL": 1e-6, "CVXPY-CLARABEL": 1e-6, "CVXPY-SCS": 1e-4}


def sdp_config(solver):
    return EllipsoidalConfig(method="sdp", solver=solver, fallback_solver="")


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("seed", range(3))
def test_prediction_closed_form_is_the_sdp_optimum(seed, solver):
    rng = np.random.default_rng(seed)
    prior = random_ellipsoid(rng)
    model = Linear(rng.normal(size=(3, 3)), 0.3 * rng.normal(size=(3, 3)))
    fast = EllipsoidalFilter(model, prior)
    sdp = EllipsoidalFilter(model, prior, sdp_config(solver))
    assert fast.predict(1.0).method == "closed-form"
    status = sdp.predict(1.0)
    assert status.method == f"sdp:{solver}" and status.verified
    assert sdp.state.ellipsoid.trace == pytest.approx(fast.state.ellipsoid.trace, rel=SOLVER_TOLERANCE[solver])
    np.testing.assert_allclose(sdp.state.ellipsoid.center, fast.state.ellipsoid.center, atol=1e-12)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("seed", range(3))
def test_slab_closed_form_is_the_update_sdp_optimum(seed, solver):
    rng = np.random.default_rng(10 + seed)
    prior = random_ellipsoid(rng)
    row, d = rng.normal(size=3), 0.4
    y = row @ prior.center + rng.uniform(-1, 1) * (prior.half_width(row) + d)
    fast = EllipsoidalFilter(Linear(np.eye(3), np.zeros((3, 1))), prior)
    sdp = EllipsoidalFilter(Linear(np.eye(3), np.zeros((3, 1))), prior, sdp_config(solver))
    assert fast.update(np.array([y]), Scalar(row, d)).method == "closed-form"
    status = sdp.update(np.array([y]), Scalar(row, d))
    assert status.ok and status.verified and status.method == f"sdp:{solver}"
    a, b = fast.state.ellipsoid, sdp.state.ellipsoid
    assert b.trace == pytest.approx(a.trace, rel=10 * SOLVER_TOLERANCE[solver])
    np.testing.assert_allclose(b.center, a.center, atol=100 * SOLVER_TOLERANCE[solver] * math.sqrt(a.trace))


# ----- soundness: worst cases -------------------------------------------------------------
def worst_case_data(prior, row, d, rng, count):
    """True states on the prior's boundary with measurements at the noise bound."""
    for x in boundary_points(prior, rng, count):
        yield x, float(row @ x) + d * rng.choice([-1.0, 1.0])


@pytest.mark.parametrize("method", ["auto", "sdp"])
def test_update_keeps_every_consistent_state(method):
    rng = np.random.default_rng(3)
    prior = random_ellipsoid(rng)
    row, d = rng.normal(size=3), 0.2
    for x, y in worst_case_data(prior, row, d, rng, 12):
        filt = EllipsoidalFilter(Linear(np.eye(3), np.zeros((3, 1))), prior, EllipsoidalConfig(method=method))
        assert filt.update(np.array([y]), Scalar(row, d)).ok
        assert filt.state.ellipsoid.contains(x)
        assert filt.state.ellipsoid.trace <= prior.trace * (1 + 1e-6)


def sonar_case(seed):
    """A prior far from the origin with a wide heading: the sonar map is strongly nonlinear there."""
    rng = np.random.default_rng(seed)
    center = cal.to_chained(np.array([18.0, 6.0, 0.3]))
    prior = Ellipsoid(center, np.diag([0.15**2, 0.1**2, 0.1**2]))
    return rng, prior


@pytest.mark.parametrize("remainder", ["structured", "appendix-c"])
def test_bounded_remainder_keeps_the_truth_where_lc0_loses_it(remainder):
    rng, prior = sonar_case(1)
    process = cal.ChainedUnicycle()
    kept, lost_by_paper, false_faults = 0, 0, 0
    for xi in boundary_points(prior, rng, 30):
        for wall in (1, 2):
            y = cal.true_range(cal.from_chained(xi), wall) + cal.D_BOUND_M * rng.choice([-1.0, 1.0])
            guaranteed = EllipsoidalFilter(process, prior)
            assert guaranteed.update(np.array([y]), cal.SonarWallReading(wall, remainder)).ok
            kept += guaranteed.state.ellipsoid.contains(xi)
            paper = EllipsoidalFilter(process, prior, EllipsoidalConfig(paper_mode=True))
            status = paper.update(np.array([y]), cal.SonarWallReading(wall, remainder))
            assert not status.guaranteed
            assert paper.state.guaranteed == (not status.ok)  # a dropped datum leaves the prior, still valid
            lost_by_paper += status.ok and not paper.state.ellipsoid.contains(xi)
            false_faults += not status.ok
    assert kept == 60
    # The check discriminates: with L_c = 0 true states are lost and consistent data called faults.
    assert lost_by_paper > 0 and false_faults > 0


def test_closed_form_relaxation_of_a_remainder_is_sound():
    rng, prior = sonar_case(2)
    for xi in boundary_points(prior, rng, 20):
        y = cal.true_range(cal.from_chained(xi), 2) + cal.D_BOUND_M
        filt = EllipsoidalFilter(cal.ChainedUnicycle(), prior, EllipsoidalConfig(method="closed-form"))
        assert filt.update(np.array([y]), cal.SonarWallReading(2)).method == "closed-form"
        assert filt.state.ellipsoid.contains(xi)


# ----- fault detection and the a-posteriori check -----------------------------------------
@pytest.mark.parametrize("method", ["auto", "sdp"])
def test_inconsistent_datum_is_a_fault_and_the_prediction_is_carried(method):
    prior = Ellipsoid(np.zeros(3), np.eye(3))
    filt = EllipsoidalFilter(Linear(np.eye(3), np.zeros((3, 1))), prior, EllipsoidalConfig(method=method))
    status = filt.update(np.array([5.0]), Scalar([1.0, 0.0, 0.0], 0.5))  # |x_1| <= 1 cannot give 5 +- 0.5
    assert not status.ok and "measurement fault" in status.fault
    assert filt.state.ellipsoid is prior and filt.counters.faults == 1
    assert filt.update(np.array([1.4]), Scalar([1.0, 0.0, 0.0], 0.5)).ok  # consistent: used


def test_short_solver_answer_is_inflated_and_counted(monkeypatch):
    rng = np.random.default_rng(5)
    prior = random_ellipsoid(rng)
    row, d = rng.normal(size=3), 0.3
    solve = el._UpdateSDP.solve

    def short(self, *args):
        solved = solve(self, *args)
        solved.P = solved.P * 0.995
        return solved

    monkeypatch.setattr(el._UpdateSDP, "solve", short)
    for x, y in worst_case_data(prior, row, d, rng, 6):
        filt = EllipsoidalFilter(Linear(np.eye(3), np.zeros((3, 1))), prior, EllipsoidalConfig(method="sdp"))
        status = filt.update(np.array([y]), Scalar(row, d))
        assert status.inflated and filt.counters.inflated == 1
        assert filt.state.ellipsoid.contains(x)


def test_non_optimal_status_is_counted_and_checked(monkeypatch):
    solve_lmi = el.solve_lmi
    monkeypatch.setattr(el, "solve_lmi", lambda *args: ("optimal_inaccurate", solve_lmi(*args)[1]))
    rng = np.random.default_rng(6)
    prior = random_ellipsoid(rng)
    filt = EllipsoidalFilter(Linear(np.eye(3), 0.2 * np.eye(3)), prior, EllipsoidalConfig(method="sdp"))
    assert filt.predict(1.0).verified
    assert filt.counters.non_optimal == 1


def test_unverifiable_multipliers_fall_back_soundly(monkeypatch):
    monkeypatch.setattr(el, "_update_verified", lambda *args: (None, False))
    prior = Ellipsoid(np.zeros(3), np.eye(3))
    filt = EllipsoidalFilter(Linear(np.eye(3), np.zeros((3, 1))), prior, EllipsoidalConfig(method="sdp"))
    status = filt.update(np.array([0.5]), Scalar([1.0, 0.0, 0.0], 0.2))
    assert status.method == "carried" and not status.verified and filt.counters.unverified == 1
    assert filt.state.ellipsoid is prior


# ----- EKF --------------------------------------------------------------------------------
def test_confidence_radius_is_the_chi_square_inverse():
    assert confidence_radius(0.99, 3) == pytest.approx(3.3682, abs=1e-4)
    assert confidence_radius(0.99, 3) < 3.5  # the paper's 3.5 holds more than 99 %


def test_ekf_is_the_papers_recursion_on_a_linear_model():
    rng = np.random.default_rng(7)
    a, b = rng.normal(size=(3, 3)), 0.1 * np.eye(3)
    x0, p0 = rng.normal(size=3), np.eye(3) * 0.3
    row, d, y = rng.normal(size=3), 0.2, 0.7
    ekf = ExtendedKalmanFilter(Linear(a, b), x0, p0, radius=3.5)
    ekf.predict(1.0)
    ekf.update(np.array([y]), Scalar(row, d))
    q, r = b @ b.T / 3.5**2, d * d / 3.5**2
    xp, pp = a @ x0, a @ p0 @ a.T + q
    s = row @ pp @ row + r
    k = pp @ row / s
    np.testing.assert_allclose(ekf.mean, xp + k * (y - row @ xp), rtol=1e-12)
    np.testing.assert_allclose(ekf.covariance, pp - np.outer(k, k) * s, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(ekf.state.shape, 3.5**2 * ekf.covariance)


# ----- Sec. IV ----------------------------------------------------------------------------
def test_chained_form_step_is_the_exact_unicycle_step():
    x = np.array([1.0, -2.0, 0.4])
    nu, omega = 0.17, 0.05
    a, u = cal._chained_step(nu, omega, 1.0)
    # The unicycle integrated exactly: an arc of radius nu / omega.
    theta = x[2] + omega
    expected = np.array(
        [
            x[0] + nu / omega * (math.sin(theta) - math.sin(x[2])),
            x[1] - nu / omega * (math.cos(theta) - math.cos(x[2])),
            theta,
        ]
    )
    np.testing.assert_allclose(cal.from_chained(a @ cal.to_chained(x) + u), expected, atol=1e-12)


def test_simulation_2_robust_always_contains_and_ekf_rarely():
    results, _trace = cal.run_once(2, 0, ("robust", "ekf"))
    assert results["robust"].contained == 1.0 and results["robust"].guaranteed
    assert results["ekf"].contained < 0.2  # the paper: never


def test_cli_json_has_exactly_the_issues_keys(tmp_path, capsys):
    out, rrd = tmp_path / "e.json", tmp_path / "e.rrd"
    assert main(["ellipsoid", "--sim", "2", "--runs", "1", "--json", str(out), "--rrd", str(rrd)]) == 0
    assert rrd.stat().st_size > 10_000
    data = json.loads(out.read_text())
    assert set(data) == {"sim", "runs", "robust", "ekf"}
    assert data["sim"] == 2 and data["runs"] == 1
    for method in ("robust", "ekf"):
        assert set(data[method]) == {"rms_m", "contained", "step_ms"}
    assert data["robust"]["contained"] == 1.0
    assert "EKF" in capsys.readouterr().out


def test_state_interface_is_a_value():
    filt = EllipsoidalFilter(Linear(np.eye(2), np.eye(2)), Ellipsoid(np.zeros(2), np.eye(2)))
    before = filt.state
    filt.predict(1.0)
    assert isinstance(filt.state, EllipsoidalState) and filt.state is not before
    assert before.ellipsoid.trace == 2.0
    assert minkowski_outer([np.eye(2), np.eye(2)]).trace() == pytest.approx(8.0)
    assert intersect_slab(before.ellipsoid, np.array([1.0, 0.0]), 0.0, 10.0).weight == 0.0


def test_joint_readings_are_one_datum_with_a_stacked_remainder():
    prior = Ellipsoid(cal.to_chained(np.array([4.0, 1.0, 0.1])), np.diag([0.05**2, 0.2**2, 0.2**2]))
    joint = cal.SonarReadings((1, 2, 3))
    parts = [cal.SonarWallReading(w) for w in (1, 2, 3)]
    h, c = joint.linearize(prior.center)
    assert h.shape == (3,) and c.shape == (3, 3) and np.allclose(joint.noise(), np.eye(3) * cal.D_BOUND_M)
    rem = joint.remainder(prior)
    np.testing.assert_allclose(np.diag(rem.L), [p.remainder(prior).L[0, 0] for p in parts])
    np.testing.assert_allclose(rem.W, math.sqrt(3) * parts[0].remainder(prior).W, rtol=1e-9)
    assert cal.SonarReadings((1, 2), "none").remainder(prior) is None


def test_joint_readings_in_simulation_2_keep_the_guarantee():
    results, _trace = cal.run_once(2, 0, ("robust", "robust_paper_lc0", "ekf"), joint_readings=True)
    assert results["robust"].contained == 1.0 and results["robust"].guaranteed and results["robust"].faults == 0
    assert results["ekf"].contained < 0.2
    with pytest.raises(ValueError, match="ekf_matched"):
        cal.run_once(2, 0, ("ekf_matched",), joint_readings=True)


@pytest.mark.parametrize("remainder", ["structured", "appendix-c"])
def test_joint_readings_keep_worst_case_truths(remainder):
    """True states on the prior's boundary, the reading vector's noise on the unit sphere: the
    joint update with the stacked remainder keeps every one (the same check as above)."""
    rng, prior = sonar_case(2)
    process = cal.ChainedUnicycle()
    kept = 0
    for xi in boundary_points(prior, rng, 20):
        v = rng.normal(size=2)
        v /= np.linalg.norm(v)
        y = np.array([cal.true_range(cal.from_chained(xi), w) for w in (1, 2)]) + cal.D_BOUND_M * v * (1 - 1e-9)
        filt = EllipsoidalFilter(process, prior)
        assert filt.update(y, cal.SonarReadings((1, 2), remainder)).ok
        kept += filt.state.ellipsoid.contains(xi)
    assert kept == 20
