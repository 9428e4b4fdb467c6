"""The sets of a loop with delay: W and the predicted state's error V, sampled on the real plant.

A controller with the loop delay ``d`` (``0 < d <= Ts``) acts at ``t_k + d`` on the state
ẑ_k predicted from the estimate x̂_k at ``t_k`` with the torque it sent before
(:class:`fmus.runtime.control.delay.DelayPrediction`), and its torque acts from ``t_k + d``
to ``t_{k+1} + d``. The double integrators then run on the application instants, and the
disturbance the tube must absorb is the residual of the predicted state,
w_k = ẑ_{k+1} − A ẑ_k − B u_k. It holds the model error over Ts, the estimation error and
the prediction's own error (model mismatch over d, the estimation error carried over d).

Sampled like W without delay (:func:`fmus.design.robot_sets.disturbance_set`): estimated
states on the position × speed grids, inputs u ∈ {0} ∪ vertices of U (speed-admissible), and
additionally the torque held over the delay, that of u_prev ∈ {0} ∪ the maximisers over U of
``delay.previous_input_directions`` directions at x̂. Per sample: the true state from the
real geometry, x(t_k + d) by the REAL plant with the held torque, ẑ_k by the controller's
prediction, the torque of u at ẑ_k (identified model), the REAL plant over Ts − d, the
estimate x̂_{k+1}, the prediction ẑ_{k+1} with the new torque. V_d bounds the predicted
state's error x(t_k + d) − ẑ_k over the samples (and the estimation error V carried over d).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..runtime.control.delay import DelayPrediction
from ..runtime.estimator import TcpStateEstimator
from ..runtime.plant import RobotPlant
from ..runtime.robot import KinematicsError, forward_kinematics, inverse_kinematics, joint_rates, tcp_velocity
from .config import DesignConfig, DesignError
from .planar import vertex_samples
from .polytope import Polytope
from .robot_sets import (
    DisturbanceSetResult,
    disturbance_result,
    disturbance_samples,
    double_integrator_matrices,
    identified_torque,
)


@dataclass(frozen=True, eq=False)
class DelayedSetsResult:
    """W and V of a loop with delay.

    Attributes
    ----------
    delay : float
        The loop delay d [s].
    disturbance : DisturbanceSetResult
        W (``model_part``: the true state's residual on the application instants;
        ``estimation_part``: the rest, the estimation and prediction errors' share).
    V : Polytope
        Box bound of the predicted state's error.
    V_half_widths : np.ndarray
        Its half-widths.
    """

    delay: float
    disturbance: DisturbanceSetResult
    V: Polytope
    V_half_widths: np.ndarray


def delayed_sets(config: DesignConfig, U: Polytope, V_half_widths: np.ndarray, delay: float) -> DelayedSetsResult:
    """W and V for the loop delay ``delay`` (see the module docstring).

    Parameters
    ----------
    config : DesignConfig
        The design configuration (grids, margin, models).
    U : Polytope
        The input set.
    V_half_widths : np.ndarray
        The estimation error's box (carried over d into V_d as a floor).
    delay : float
        d in (0, Ts] [s].

    Returns
    -------
    DelayedSetsResult

    Raises
    ------
    DesignError
        If no sample stayed in the reachable workspace.
    """
    Ts, real, ident, mode = config.Ts, config.real, config.identified, config.working_mode_signs
    assembly = config.assembly_mode_sign
    A, B = double_integrator_matrices(Ts)
    estimator = TcpStateEstimator(ident, assembly_mode=assembly)
    centre = np.mean(np.asarray(config.polygon), axis=0)
    substeps = config.sampling.plant_substeps
    plant = RobotPlant(real, float(centre[0]), float(centre[1]), substeps=substeps, working_mode=mode)
    # over the short delay one RK4 step is as exact as the plant's sub-steps over Ts (error ~ h^5)
    short = RobotPlant(real, float(centre[0]), float(centre[1]), substeps=1, working_mode=mode)
    prediction = DelayPrediction(ident, Ts, delay, 0.0)
    previous = np.vstack([np.zeros((1, 2)), vertex_samples(U, config.delay.previous_input_directions)])
    placed, n_unplaced, n_inputs = disturbance_samples(config, U)
    residuals, true_residuals, errors, samples, max_torque = [], [], [], [], 0.0
    n_skipped = n_unplaced * len(previous)
    for x_hat, u in placed:
        x, y, vx, vy = (float(v) for v in x_hat)
        for u_prev in previous:
            try:
                q1, q2 = inverse_kinematics(ident, x, y, mode)
                dq1, dq2 = joint_rates(ident, x, y, vx, vy, q1, q2)
                xt, yt = forward_kinematics(real, q1, q2, assembly)
                x_true = (xt, yt, *tcp_velocity(real, xt, yt, q1, q2, dq1, dq2))
                tau_prev = identified_torque(ident, (x, y, vx, vy), (q1, q2), u_prev)
                prediction.history = [tau_prev] * len(prediction.history)
                z = np.array(prediction.predict((x, y, vx, vy)))
                short.state = x_true
                x_apply = np.array(short.step(*tau_prev, delay))
                tau = identified_torque(ident, z, inverse_kinematics(ident, z[0], z[1], mode), u)
                plant.state = tuple(x_apply)
                if Ts - delay > 0.0:
                    plant.step(*tau, Ts - delay)
                xh_next = estimator.estimate(*plant.joint_measurements())
                prediction.history = [tau] * len(prediction.history)
                z_next = np.array(prediction.predict(xh_next))
                short.state = plant.state
                x_apply_next = np.array(short.step(*tau, delay))
            except (KinematicsError, FloatingPointError):
                n_skipped += 1
                continue
            max_torque = max(max_torque, *(abs(v) for v in (*tau, *tau_prev)))
            residuals.append(z_next - A @ z - B @ u)
            true_residuals.append(x_apply_next - A @ x_apply - B @ u)
            errors += [x_apply - z, x_apply_next - z_next]
            samples.append((z, u))
    if not residuals:
        raise DesignError(f"no W sample for the loop delay {delay:g} s stayed in the reachable workspace")
    disturbance = disturbance_result(config, residuals, true_residuals, samples, n_skipped, n_inputs, max_torque,
                                     state_key="x_pred")
    v = np.asarray(V_half_widths, dtype=float)
    carried = np.array([v[0] + delay * v[2], v[1] + delay * v[3], v[2], v[3]])
    v_half = np.maximum(config.w_margin * np.max(np.abs(np.array(errors)), axis=0), carried)
    return DelayedSetsResult(delay, disturbance, Polytope.box(-v_half, v_half), v_half)
