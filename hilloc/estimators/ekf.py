"""The EKF baseline of Calafiore 2005 (Sec. III-C1) and its chi-square confidence ellipsoid (Sec. III-C2).

The filter equations are FilterPy's ``ExtendedKalmanFilter`` (Joseph-form update); the
prediction x+ = f(x, u), P+ = A P A^T + Q is fed to it as x+ = A x + (f(x, u) - A x).
The models are the ones the ellipsoidal filter takes; a bound B (||w|| <= 1) becomes the
covariance Q = B B^T / r_b^2 with the paper's conversion factor r_b = 3.5 (footnote 2), and
likewise R = D D^T / r_b^2. ``confidence`` gives the ellipsoid {x : (x - m)^T (r^2 P)^-1 (x - m)
<= 1} that holds the state with probability gamma under the Gaussian hypotheses, r(gamma)
from the chi-square inverse (Fig. 1; r = 3.37 for n = 3 at 99 %, the paper rounds to 3.5).
It is a probability statement, never a guarantee.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter as FilterPyEKF
from scipy.stats import chi2

from hilloc.estimators.ellipsoidal import EllipsoidStepStatus, MeasurementModel, ProcessModel
from hilloc.estimators.ellipsoids import Ellipsoid

BOUND_TO_SIGMA = 3.5


def confidence_radius(probability: float, dim: int) -> float:
    """r(gamma) with Prob{chi^2_n <= r^2} = gamma (Fig. 1)."""
    if not 0 < probability < 1:
        raise ValueError(f"confidence_radius: probability must be in (0, 1), got {probability}")
    return math.sqrt(float(chi2.ppf(probability, dim)))


class ExtendedKalmanFilter:
    """The EKF in the same predict / update / state interface as the ellipsoidal filter.

    ``radius``: the confidence ellipsoid's r (default: the chi-square r for 99 %).
    ``bound_to_sigma`` converts B to Q, ``measurement_bound_to_sigma`` (default the same) D to R.
    """

    def __init__(
        self,
        process: ProcessModel,
        mean: np.ndarray,
        covariance: np.ndarray,
        radius: float | None = None,
        bound_to_sigma: float = BOUND_TO_SIGMA,
        measurement_bound_to_sigma: float | None = None,
    ) -> None:
        mean = np.asarray(mean, dtype=float).reshape(-1)
        self.process = process
        self.bound_to_sigma = bound_to_sigma
        self.measurement_bound_to_sigma = measurement_bound_to_sigma or bound_to_sigma
        self.radius = radius if radius is not None else confidence_radius(0.99, mean.size)
        self._kf = FilterPyEKF(dim_x=mean.size, dim_z=1)
        self._kf.x = mean.copy()
        self._kf.P = np.array(covariance, dtype=float)
        self._kf.B = np.eye(mean.size)

    def reset(self, mean: np.ndarray, covariance: np.ndarray) -> None:
        """Start again from this mean and covariance."""
        self._kf.x = np.asarray(mean, dtype=float).reshape(-1).copy()
        self._kf.P = np.array(covariance, dtype=float)

    @property
    def mean(self) -> np.ndarray:
        return np.array(self._kf.x, dtype=float).reshape(-1)

    @property
    def covariance(self) -> np.ndarray:
        return np.array(self._kf.P, dtype=float)

    @property
    def state(self) -> Ellipsoid:
        """The confidence ellipsoid E(x, r^2 P)."""
        return Ellipsoid(self.mean, self.radius**2 * self.covariance)

    def predict(self, dt_s: float, control=None) -> EllipsoidStepStatus:
        x = self.mean
        f_hat, a, b = self.process.linearize(x, dt_s, control)
        self._kf.F = a
        self._kf.Q = b @ b.T / self.bound_to_sigma**2
        self._kf.predict(u=f_hat - a @ x)
        return EllipsoidStepStatus(True, "ekf", guaranteed=False)

    def update(self, y: np.ndarray, model: MeasurementModel) -> EllipsoidStepStatus:
        y = np.atleast_1d(np.asarray(y, dtype=float))
        h_hat, c = model.linearize(self.mean)
        d = np.atleast_2d(model.noise())
        self._kf.dim_z = y.size
        self._kf.update(
            y,
            HJacobian=lambda _x: c,
            Hx=lambda _x: np.atleast_1d(h_hat),
            R=d @ d.T / self.measurement_bound_to_sigma**2,
            residual=model.residual,
        )
        self._kf.x = np.asarray(self._kf.x, dtype=float).reshape(-1)
        return EllipsoidStepStatus(True, "ekf", guaranteed=False)
