"""How far the calibration's uncertainty moves the state estimate: the widening of V.

With the identified geometry θ̂ known up to its covariance C, the estimate
``x̂ = (FK(q; θ̂), tcp_velocity(θ̂, ...))`` (:class:`~fmus.runtime.estimator.TcpStateEstimator`)
is off the truth by ``v ≈ −S (θ̂ − θ)``, ``S = ∂x̂/∂θ`` (central differences of the estimator,
4 × 8), whose standard deviation per component is ``√(S_j C S_jᵀ)``. The widening is
``k`` times its largest value over the design's V samples: the positions of
``[sampling] estimation_grid`` in the polygon (joints by the inverse kinematics of θ̂, what
the calibrated model knows) and the corners of the speed box at ``speed_max`` (``S``'s
velocity rows are linear in the velocity, so their standard deviation is convex in it and
largest at a corner of the box; they are taken, per position, from the differences at the
two unit velocities). :func:`position_errors` gives the TCP error the estimate is truly left
with over the same positions (the real geometry against the calibrated one, as
:func:`fmus.design.robot_sets.estimation_error_set` samples V).
"""

from __future__ import annotations

import numpy as np

from ..design.config import DesignConfig, DesignError
from ..design.planar import sample_positions, speed_grid
from ..runtime.estimator import TcpStateEstimator
from ..runtime.robot import GEOMETRY_NAMES, KinematicsError, RobotParameters, inverse_kinematics, joint_rates

__all__ = ["DIFFERENCE_STEP", "estimate_std", "position_errors", "v_widening"]

#: Step of the central differences of the estimator by the geometry [m].
DIFFERENCE_STEP = 1e-6


def _estimators(geometry: RobotParameters, assembly_mode: int) -> list[tuple[TcpStateEstimator, TcpStateEstimator]]:
    h = DIFFERENCE_STEP
    return [(TcpStateEstimator(geometry.with_values(**{n: getattr(geometry, n) + h}), assembly_mode=assembly_mode),
             TcpStateEstimator(geometry.with_values(**{n: getattr(geometry, n) - h}), assembly_mode=assembly_mode))
            for n in GEOMETRY_NAMES]


def estimate_std(config: DesignConfig, covariance: np.ndarray) -> np.ndarray:
    """Standard deviation of each estimate component over the V samples of ``config``.

    Parameters
    ----------
    config : DesignConfig
        Its identified geometry is θ̂; the polygon, ``speed_max``, the working and assembly
        modes and ``sampling.estimation_grid`` say where to look.
    covariance : np.ndarray
        Shape (8, 8): of θ̂ [m²], in ``GEOMETRY_NAMES``' order.

    Returns
    -------
    np.ndarray
        Shape (k, 4): ``√(S_j C S_jᵀ)`` for [x, y, vx, vy] per sample ([m, m, m/s, m/s]).
    """
    C = np.asarray(covariance, dtype=float)
    pairs = _estimators(config.identified, config.assembly_mode_sign)
    corners = speed_grid(config.speed_max, 2)
    rows = []
    for x, y in sample_positions(config.polygon, config.sampling.estimation_grid).tolist():
        q1, q2 = inverse_kinematics(config.identified, x, y, config.working_mode_signs)
        units = [joint_rates(config.identified, x, y, vx, vy, q1, q2) for vx, vy in ((1.0, 0.0), (0.0, 1.0))]
        S_x, S_y = (np.array([np.subtract(up.state_from_joints(q1, q2, *dq), down.state_from_joints(q1, q2, *dq))
                              for up, down in pairs]).T / (2.0 * DIFFERENCE_STEP) for dq in units)
        for vx, vy in corners:  # S's velocity rows are linear in the velocity: vx S(e_x) + vy S(e_y)
            S = np.vstack([S_x[:2], vx * S_x[2:] + vy * S_y[2:]])
            rows.append(np.sqrt(np.maximum(np.einsum("jk,kl,jl->j", S, C, S), 0.0)))
    return np.array(rows)


def v_widening(config: DesignConfig, covariance: np.ndarray, k_sigma: float = 3.0) -> np.ndarray:
    """The widening of V: ``k_sigma`` × the largest standard deviation of each component.

    Parameters
    ----------
    config : DesignConfig
        As for :func:`estimate_std` (the identified geometry is the calibrated one).
    covariance : np.ndarray
        Shape (8, 8): of the calibrated geometry [m²].
    k_sigma : float
        Standard deviations to widen by (> 0).

    Returns
    -------
    np.ndarray
        Shape (4,): [x, y, vx, vy] ([m, m, m/s, m/s]), the ``[sets] V_widening`` value.
    """
    return float(k_sigma) * estimate_std(config, covariance).max(axis=0)


def position_errors(config: DesignConfig) -> np.ndarray:
    """The estimate's TCP position error over X: the true position minus the one the estimator computes.

    At the positions of ``[sampling] estimation_grid`` in the polygon (those V is sampled at,
    :func:`fmus.design.robot_sets.estimation_error_set`), the true joints by the inverse
    kinematics of the REAL geometry, the estimate by
    :class:`~fmus.runtime.estimator.TcpStateEstimator` with the IDENTIFIED one (at rest: the
    position error does not depend on the velocity).

    Parameters
    ----------
    config : DesignConfig
        Its real geometry is the truth, its identified one (a calibrated one) the estimator's.

    Returns
    -------
    np.ndarray
        Shape (k, 2): (x − x̂, y − ŷ) per position [m]; V's sampled position half-widths are
        the largest absolute values of its columns.

    Raises
    ------
    DesignError
        If the estimator fails at a sampled position.
    """
    estimator = TcpStateEstimator(config.identified, assembly_mode=config.assembly_mode_sign)
    errors = []
    for x, y in sample_positions(config.polygon, config.sampling.estimation_grid).tolist():
        q1, q2 = inverse_kinematics(config.real, x, y, config.working_mode_signs)
        try:
            xe, ye = estimator.estimate(q1, q2, 0.0, 0.0)[:2]
        except KinematicsError as exc:
            raise DesignError(f"the estimator fails at (x, y) = ({x:.4g}, {y:.4g}) m: {exc}") from None
        errors.append((x - xe, y - ye))
    return np.array(errors)
