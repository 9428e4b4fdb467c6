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
from ..runtime.robot import dynamics_matrices, inverse_kinematics
from .compiled_plant import design_plant
from .config import DesignConfig
from .planar import vertex_samples
from .robot_sets import (
    SAMPLE_FAILURES,
    DisturbanceSetResult,
    ResidualSamples,
    applied_torque,
    disturbance_result,
    disturbance_samples,
    double_integrator_matrices,
    true_state,
)
from .sets.polytope import Polytope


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
    placed, n_unplaced, n_inputs = disturbance_samples(config, U)
    previous = previous_inputs(config, U)
    sampled = sample_delayed(config, previous, placed, delay)
    return delayed_result(config, sampled, n_unplaced * len(previous), n_inputs, V_half_widths, delay)


def previous_inputs(config: DesignConfig, U: Polytope) -> np.ndarray:
    """The inputs u_prev whose torque is held over the delay, shape (k, 2).

    0 and the maximisers over U of ``delay.previous_input_directions`` directions.
    """
    return np.vstack([np.zeros((1, 2)), vertex_samples(U, config.delay.previous_input_directions)])


def sample_delayed(config: DesignConfig, previous: np.ndarray, pairs: list[tuple[np.ndarray, np.ndarray]],
                   delay: float) -> ResidualSamples:
    """The residuals of the predicted state (see the module docstring) at the pairs (x̂, u), for every u_prev.

    Parameters
    ----------
    config : DesignConfig
        The models, Ts and the plant's sub-steps.
    previous : np.ndarray
        The held inputs u_prev (:func:`previous_inputs`).
    pairs : list of (np.ndarray, np.ndarray)
        The (x̂, u) pairs (:func:`~fmus.design.robot_sets.disturbance_samples`).
    delay : float
        d in (0, Ts] [s].

    Returns
    -------
    ResidualSamples
        Per pair and u_prev (in that order); ``errors`` holds x(t_k + d) − ẑ_k and
        x(t_{k+1} + d) − ẑ_{k+1} of every kept sample. What happens before u acts (the torque
        of u_prev, ẑ_k, D̂ and Ĥ at ẑ_k, and x(t_k + d)) depends on x̂ and u_prev only and is
        computed once for all inputs u of a state; everything with plain floats.
    """
    Ts, real, ident, mode = config.Ts, config.real, config.identified, config.working_mode_signs
    A, B = double_integrator_matrices(Ts)
    estimator = TcpStateEstimator(ident, assembly_mode=config.assembly_mode_sign)
    centre = np.mean(np.asarray(config.polygon), axis=0)
    plant = design_plant(real, float(centre[0]), float(centre[1]), substeps=config.sampling.plant_substeps,
                         working_mode=mode)
    # over the short delay one RK4 step is as exact as the plant's sub-steps over Ts (error ~ h^5)
    short = design_plant(real, float(centre[0]), float(centre[1]), substeps=1, working_mode=mode)
    try:  # the prediction's model plant (RobotPlant's default working mode, as the controller's own)
        model_plant = design_plant(ident, float(centre[0]), float(centre[1]))
    except SAMPLE_FAILURES:  # not at the centre: the prediction makes its own at the first sample's pose
        model_plant = None
    prediction = DelayPrediction(ident, Ts, delay, 0.0, plant=model_plant)

    def held(state: tuple, x_true: tuple, dynamics: tuple, u_prev: np.ndarray) -> tuple:
        """τ(u_prev) at x̂, ẑ_k = the prediction with it, D̂, Ĥ at ẑ_k and x(t_k + d) = the real plant with it."""
        tau_prev = applied_torque(dynamics, u_prev)
        prediction.history = [tau_prev] * len(prediction.history)
        z = prediction.predict(state)
        at_z = dynamics_matrices(ident, *z, *inverse_kinematics(ident, z[0], z[1], mode))
        short.state = x_true
        x_apply = short.step(*tau_prev, delay)
        z_array, x_apply_array = np.array(z), np.array(x_apply)  # and what the residuals take of them
        return tau_prev, z, at_z, x_apply, z_array, A @ z_array, A @ x_apply_array, x_apply_array - z_array

    residuals, true_residuals, errors, samples, max_torque, n_skipped = [], [], [], [], 0.0, 0
    state, starts = None, {}
    for x_hat, u in pairs:
        Bu = B @ u
        last, state = state, tuple(float(v) for v in x_hat)
        if state != last:  # the pairs of one state come one after the other
            starts = {}
            try:
                joints, x_true = true_state(config, *state)
                dynamics = dynamics_matrices(ident, *state, *joints)
            except SAMPLE_FAILURES:
                dynamics = None
        for index, u_prev in enumerate(previous):
            if dynamics is not None and index not in starts:
                try:
                    starts[index] = held(state, x_true, dynamics, u_prev)
                except SAMPLE_FAILURES:
                    starts[index] = None
            start = None if dynamics is None else starts[index]
            if start is None:
                n_skipped += 1
                continue
            tau_prev, z_state, at_z, x_apply_state, z, Az, Ax_apply, apply_error = start
            try:
                tau = applied_torque(at_z, u)
                plant.state = x_apply_state
                if Ts - delay > 0.0:
                    plant.step(*tau, Ts - delay)
                xh_next = estimator.estimate(*plant.joint_measurements())
                prediction.history = [tau] * len(prediction.history)
                z_next = np.array(prediction.predict(xh_next))
                short.state = plant.state
                x_apply_next = np.array(short.step(*tau, delay))
            except SAMPLE_FAILURES:
                n_skipped += 1
                continue
            max_torque = max(max_torque, *(abs(v) for v in (*tau, *tau_prev)))
            residuals.append(z_next - Az - Bu)
            true_residuals.append(x_apply_next - Ax_apply - Bu)
            errors += [apply_error, x_apply_next - z_next]
            samples.append((z, u))
    return ResidualSamples.collect(residuals, true_residuals, samples, n_skipped, max_torque, errors)


def delayed_result(config: DesignConfig, sampled: ResidualSamples, n_unplaced: int, n_inputs: int,
                   V_half_widths: np.ndarray, delay: float) -> DelayedSetsResult:
    """W and V_d of the loop delay from its samples (:func:`sample_delayed`).

    Parameters
    ----------
    config : DesignConfig
        Supplies ``w_margin``.
    sampled : ResidualSamples
        Every sample of the delay, in sampling order.
    n_unplaced : int
        Samples that could not be placed (per held input).
    n_inputs : int
        U's vertices used as inputs.
    V_half_widths : np.ndarray
        The estimation error's box (carried over d into V_d as a floor).
    delay : float
        d [s].

    Returns
    -------
    DelayedSetsResult

    Raises
    ------
    DesignError
        If no sample stayed in the reachable workspace.
    """
    disturbance = disturbance_result(config, sampled, n_unplaced, n_inputs, state_key="x_pred")
    v = np.asarray(V_half_widths, dtype=float)
    carried = np.array([v[0] + delay * v[2], v[1] + delay * v[3], v[2], v[3]])
    v_half = np.maximum(config.w_margin * np.max(np.abs(sampled.errors), axis=0), carried)
    return DelayedSetsResult(delay, disturbance, Polytope.box(-v_half, v_half), v_half)
