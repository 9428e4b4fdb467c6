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
from ..runtime.robot import (
    KinematicsError,
    dynamics_matrices,
    forward_kinematics,
    inverse_kinematics,
    joint_rates,
    tcp_velocity,
)
from .config import DesignConfig, DesignError
from .planar import clip_polygon, polygon_polytope, pull_inside, sample_positions, speed_grid, vertex_samples
from .polytope import Polytope
from .robot_sets import DisturbanceSetResult, double_integrator_matrices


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


def _torque(params, state, u, mode):
    """τ = D̂(x) u + Ĥ(x) of the identified model ``params`` at ``state``."""
    x, y, vx, vy = state
    q1, q2 = inverse_kinematics(params, x, y, mode)
    d11, d12, d21, d22, h1, h2 = dynamics_matrices(params, x, y, vx, vy, q1, q2)
    return d11 * u[0] + d12 * u[1] + h1, d21 * u[0] + d22 * u[1] + h2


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
    s, assembly = config.speed_max, config.assembly_mode_sign
    A, B = double_integrator_matrices(Ts)
    estimator = TcpStateEstimator(ident, assembly_mode=assembly)
    centre = np.mean(np.asarray(config.polygon), axis=0)
    substeps = config.sampling.plant_substeps
    plant = RobotPlant(real, float(centre[0]), float(centre[1]), substeps=substeps, working_mode=mode)
    # over the short delay one RK4 step is as exact as the plant's sub-steps over Ts (error ~ h^5)
    short = RobotPlant(real, float(centre[0]), float(centre[1]), substeps=1, working_mode=mode)
    prediction = DelayPrediction(ident, Ts, delay, 0.0)
    poly = polygon_polytope(config.polygon)
    vertices = vertex_samples(U, config.sampling.disturbance_input_directions)
    previous = np.vstack([np.zeros((1, 2)), vertex_samples(U, config.delay.previous_input_directions)])
    residuals, true_residuals, errors, samples, n_skipped, max_torque = [], [], [], [], 0, 0.0
    for px, py in sample_positions(config.polygon, config.sampling.disturbance_grid):
        for vx, vy in speed_grid(s, config.sampling.disturbance_velocity_grid):
            admissible = vertices
            for normal, offset in (((1.0, 0.0), s - vx), ((-1.0, 0.0), s + vx),
                                   ((0.0, 1.0), s - vy), ((0.0, -1.0), s + vy)):
                admissible = clip_polygon(admissible, np.array(normal), offset / Ts)
            for u in np.vstack([admissible, np.zeros((1, 2))]):
                t = pull_inside(poly, np.array([px, py]), Ts * np.array([vx, vy]) + 0.5 * Ts**2 * u, centre)
                if t > 1.0:
                    n_skipped += len(previous)
                    continue
                x, y = px + t * (centre[0] - px), py + t * (centre[1] - py)
                x_hat = (x, y, vx, vy)
                for u_prev in previous:
                    try:
                        q1, q2 = inverse_kinematics(ident, x, y, mode)
                        dq1, dq2 = joint_rates(ident, x, y, vx, vy, q1, q2)
                        xt, yt = forward_kinematics(real, q1, q2, assembly)
                        x_true = (xt, yt, *tcp_velocity(real, xt, yt, q1, q2, dq1, dq2))
                        tau_prev = _torque(ident, x_hat, u_prev, mode)
                        prediction.history = [tau_prev] * len(prediction.history)
                        z = np.array(prediction.predict(x_hat))
                        short.state = x_true
                        x_apply = np.array(short.step(*tau_prev, delay))
                        tau = _torque(ident, z, u, mode)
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
    w, w_true = np.array(residuals), np.array(true_residuals)
    raw = np.max(np.abs(w), axis=0)
    worst = []
    for i, name in enumerate(("x", "y", "vx", "vy")):
        k = int(np.argmax(np.abs(w[:, i])))
        worst.append({"component": name, "w": float(w[k, i]), "x_pred": samples[k][0].tolist(),
                      "u": samples[k][1].tolist()})
    half = config.w_margin * raw
    W = Polytope.box(-half, half)
    disturbance = DisturbanceSetResult(W, half, raw, np.max(np.abs(w_true), axis=0),
                                       np.max(np.abs(w - w_true), axis=0), worst, len(w), n_skipped,
                                       len(vertices), max_torque)
    v = np.asarray(V_half_widths, dtype=float)
    carried = np.array([v[0] + delay * v[2], v[1] + delay * v[3], v[2], v[3]])
    v_half = np.maximum(config.w_margin * np.max(np.abs(np.array(errors)), axis=0), carried)
    return DelayedSetsResult(delay, disturbance, Polytope.box(-v_half, v_half), v_half)
