"""Identification of the 8 geometric parameters from the campaign's measurements, and their uncertainty.

The model: the TCP is the forward kinematics of the encoder readings,
``c_i = FK(q_i; θ)`` with θ = (a1x, a1y, a2x, a2y, L1, L2, l1, l2) in
:data:`~fmus.runtime.robot.GEOMETRY_NAMES`' order, in the configured assembly mode. The
tracker's frame is the robot's base frame and the encoders' zeros are those of the model
(both fixed by convention: the tracker registered to the base, the zeros referenced). The
estimate minimises ``Σ_i r_iᵀ Σ_i⁻¹ r_i``, ``r_i = c_i,measured − FK(q_i; θ)``
(``scipy.optimize.least_squares``, Levenberg–Marquardt, from the configuration's identified
values), each pose weighted by the covariance of its residual,
``Σ_i = σ² I + s_q² G_q G_qᵀ`` (the tracker's noise, and the encoders' rounding error of
standard deviation s_q = δ/√12 mapped by ``G_q = ∂c/∂q``; ``Σ_i = σ² I`` for ideal
encoders, which makes the covariance the textbook ``σ² (JᵀJ)⁻¹``). The weights are taken at
the start, then once more at the first solution.

The Jacobian is exact: differentiating the loop-closure constraints
``|c − a_i − L_i e(q_i)|² = l_i²`` gives ``A_x dc = N dθ`` with ``A_x``'s rows the distal
link vectors ``r_iᵀ`` (:func:`~fmus.runtime.robot.chain_terms`) and ``N``'s rows
``[r_iᵀ da_i, r_i·e(q_i) dL_i, l_i dl_i]``; ``∂c/∂q`` is the TCP velocity of unit joint rates
(:func:`~fmus.runtime.robot.tcp_velocity`). The covariance of θ̂ is ``(J_wᵀ J_w)⁺`` of the
whitened Jacobian J_w at the solution, on the subspace its SVD finds identifiable (the
rank); a direction of a singular value below ``max(2N, 8) ε s_max`` is reported unobservable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..runtime.robot import GEOMETRY_NAMES, TCP_UP, RobotParameters, chain_terms, forward_kinematics, tcp_velocity
from .measurement import CalibrationError, Measurements

__all__ = ["Calibration", "geometry_jacobian", "identify"]


def geometry_jacobian(p: RobotParameters, q1: float, q2: float,
                      assembly_mode: int = TCP_UP) -> tuple[tuple[float, float], np.ndarray, np.ndarray]:
    """The TCP of the joints ``(q1, q2)`` [rad] and its derivatives by the geometry and by the joints.

    Parameters
    ----------
    p : RobotParameters
        The geometry θ.
    q1, q2 : float
        The joint angles [rad].
    assembly_mode : int
        Of the forward kinematics (+1: TCP above the elbows).

    Returns
    -------
    (x, y) : (float, float)
        ``FK(q; θ)`` [m].
    d_theta : np.ndarray
        Shape (2, 8): ∂c/∂θ, θ in ``GEOMETRY_NAMES``' order.
    d_q : np.ndarray
        Shape (2, 2): ∂c/∂q [m/rad].

    Raises
    ------
    KinematicsError
        If the loop does not close or sits on a parallel singularity.
    """
    x, y = forward_kinematics(p, q1, q2, assembly_mode)
    t1, t2 = chain_terms(p, x, y, q1, q2)
    N = np.array([[t1.rx, t1.ry, 0.0, 0.0, t1.rx * t1.cos_q + t1.ry * t1.sin_q, 0.0, p.l1, 0.0],
                  [0.0, 0.0, t2.rx, t2.ry, 0.0, t2.rx * t2.cos_q + t2.ry * t2.sin_q, 0.0, p.l2]])
    A_x = np.array([[t1.rx, t1.ry], [t2.rx, t2.ry]])
    d_q = np.column_stack([tcp_velocity(p, x, y, q1, q2, 1.0, 0.0), tcp_velocity(p, x, y, q1, q2, 0.0, 1.0)])
    return (x, y), np.linalg.solve(A_x, N), d_q


def _with_geometry(p: RobotParameters, theta: np.ndarray) -> RobotParameters:
    return p.with_values(**dict(zip(GEOMETRY_NAMES, (float(v) for v in theta))))


@dataclass(frozen=True, eq=False)
class Calibration:
    """The identified geometry and its uncertainty.

    Attributes
    ----------
    start, geometry : RobotParameters
        The parameters the identification started from, and the same with the identified geometry.
    covariance : np.ndarray
        Shape (8, 8) [m²]: of the estimate, on the identifiable subspace (zero for noise-free data).
    standard_errors : np.ndarray
        Shape (8,) [m]: the square roots of its diagonal.
    rank : int
        Rank of the whitened Jacobian (8: every parameter identifiable).
    singular_values : np.ndarray
        Of the whitened Jacobian, descending [1/m: whitened residual per metre of θ].
    unobservable : np.ndarray
        Shape (8 − rank, 8): unit directions of θ the data cannot see (empty at full rank).
    weakest : np.ndarray
        Shape (8,): the best-hidden identifiable direction (smallest non-zero singular value).
    residual_rms, start_residual_rms : float
        RMS of measured − FK(q; θ) over all 2N components at the solution and at the start [m].
    chi2_per_dof : float
        Σ rᵀ Σ⁻¹ r / (2N − rank) at the solution (≈ 1 when the noise model holds; nan if noise-free).
    evaluations : int
        Residual evaluations of the solver (both passes).
    """

    start: RobotParameters
    geometry: RobotParameters
    covariance: np.ndarray
    standard_errors: np.ndarray
    rank: int
    singular_values: np.ndarray
    unobservable: np.ndarray
    weakest: np.ndarray
    residual_rms: float
    start_residual_rms: float
    chi2_per_dof: float
    evaluations: int

    @property
    def values(self) -> np.ndarray:
        """The identified θ, shape (8,) [m], in ``GEOMETRY_NAMES``' order."""
        return np.array([getattr(self.geometry, n) for n in GEOMETRY_NAMES])

    @property
    def condition(self) -> float:
        """Ratio of the largest to the smallest non-zero singular value of the whitened Jacobian."""
        return float(self.singular_values[0] / self.singular_values[self.rank - 1])


class _Problem:
    """The whitened residuals and Jacobian of one pass (the weights fixed at ``weights_at``)."""

    def __init__(self, data: Measurements, base: RobotParameters, assembly_mode: int, weights_at: RobotParameters):
        self.data, self.base, self.mode = data, base, assembly_mode
        self.noise_free = data.sigma == 0.0 and data.joint_noise_std == 0.0
        self.whiten = np.array([np.eye(2) if self.noise_free else
                                np.linalg.inv(np.linalg.cholesky(self.residual_covariance(weights_at, q)))
                                for q in data.joints.tolist()])

    def residual_covariance(self, p: RobotParameters, q: list[float]) -> np.ndarray:
        """``Σ_i = σ² I + s_q² G_q G_qᵀ`` at the joints ``q`` for the geometry ``p``."""
        G_q = geometry_jacobian(p, q[0], q[1], self.mode)[2]
        return self.data.sigma ** 2 * np.eye(2) + self.data.joint_noise_std ** 2 * (G_q @ G_q.T)

    def evaluate(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The raw residuals (N, 2), the whitened residuals (2N,) and their Jacobian (2N, 8) at θ."""
        p = _with_geometry(self.base, theta)
        rows = [geometry_jacobian(p, q1, q2, self.mode) for q1, q2 in self.data.joints.tolist()]
        raw = self.data.tcp - np.array([c for c, _, _ in rows])
        jac = -np.einsum("nij,njk->nik", self.whiten, np.array([d for _, d, _ in rows]))
        return raw, np.einsum("nij,nj->ni", self.whiten, raw).ravel(), jac.reshape(-1, len(GEOMETRY_NAMES))

    def solve(self, theta0: np.ndarray) -> tuple[np.ndarray, int]:
        """Levenberg–Marquardt from θ0; returns θ̂ and the evaluations."""
        try:
            result = least_squares(lambda t: self.evaluate(t)[1], theta0, jac=lambda t: self.evaluate(t)[2],
                                   method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
        except ValueError as exc:  # the loop does not close, or a length went non-positive, on the way
            raise CalibrationError(f"the identification left the reachable geometries: {exc}") from None
        if result.status <= 0:
            raise CalibrationError(f"the identification did not converge: {result.message}")
        return result.x, int(result.nfev)


def identify(data: Measurements, start: RobotParameters, assembly_mode: int = TCP_UP) -> Calibration:
    """Identify the geometry from ``data``, starting from ``start`` (see the module docstring).

    Parameters
    ----------
    data : Measurements
        The campaign (:func:`~fmus.calibration.measurement.simulate_measurements`).
    start : RobotParameters
        The initial guess (the design's identified set); its inertial parameters are kept.
    assembly_mode : int
        Of the forward kinematics (the configuration's ``assembly_mode_sign``).

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        If the solver fails, leaves the reachable geometries, or the data fit no geometry.
    """
    theta = np.array([getattr(start, n) for n in GEOMETRY_NAMES])
    evaluations, weights_at = 0, start
    try:
        start_raw = _Problem(data, start, assembly_mode, start).evaluate(theta)[0]
        for _ in range(2):  # weights at the start, then at the first solution
            problem = _Problem(data, start, assembly_mode, weights_at)
            theta, n = problem.solve(theta)
            evaluations += n
            weights_at = _with_geometry(start, theta)
        raw, whitened, J = problem.evaluate(theta)
    except CalibrationError:
        raise
    except ValueError as exc:  # a pose whose loop does not close for the start geometry
        raise CalibrationError(f"the model cannot reproduce the measurements: {exc}") from None
    _, s, Vt = np.linalg.svd(J, full_matrices=True)
    rank = int(np.sum(s > s[0] * max(J.shape) * np.finfo(float).eps))
    dof = J.shape[0] - rank
    covariance = np.zeros((len(theta), len(theta))) if problem.noise_free else \
        (Vt[:rank].T / s[:rank] ** 2) @ Vt[:rank]
    chi2 = float("nan") if problem.noise_free else float(whitened @ whitened / dof)
    return Calibration(start=start, geometry=weights_at, covariance=covariance,
                       standard_errors=np.sqrt(np.diag(covariance)), rank=rank, singular_values=s,
                       unobservable=Vt[rank:], weakest=Vt[rank - 1], residual_rms=float(np.sqrt(np.mean(raw ** 2))),
                       start_residual_rms=float(np.sqrt(np.mean(start_raw ** 2))), chi2_per_dof=chi2,
                       evaluations=evaluations)
