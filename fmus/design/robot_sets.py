"""The constraint and disturbance sets that need the 5R robot model.

All sets are :class:`~fmus.design.sets.polytope.Polytope` objects in the state order
x = [x, y, vx, vy] and the input order u = [ax, ay] (X, the workspace polygon × the
speed box, is :func:`fmus.design.workspace.state_set`):

- :func:`estimation_error_set`: V, the box bound of v = x − x̂ (real IK, identified FK), widened by
  ``[sets] V_widening``;
- :func:`input_set`: U = ∩ {u : |D̂(x̂) u + Ĥ(x̂)| ≤ τ_max} over sampled admissible x̂
  (:mod:`.input_sets`);
- :func:`disturbance_set`: W, the box bound of the one-step residual of the estimated
  state, x̂⁺ − A x̂ − B u, with the real plant integrated over Ts.

Each function takes the design configuration ``config``
(:class:`~fmus.design.config.DesignConfig`) and returns a result object (the set, and where
its bound comes from); it raises :class:`~fmus.design.config.DesignError` if the set cannot
be built. Every bound is sampled; the densities are in the configuration (``[sampling]``).
See docs/architecture.md, section 'The offline design pipeline'.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..runtime.estimator import TcpStateEstimator
from ..runtime.robot import (
    KinematicsError,
    dynamics_matrices,
    forward_kinematics,
    inverse_kinematics,
    joint_rates,
    tcp_velocity,
)
from .compiled_plant import design_plant
from .config import DesignConfig, DesignError
from .input_sets import InputSetResult, input_set
from .planar import clip_polygon, polygon_polytope, pull_inside, sample_positions, speed_grid, vertex_samples
from .sets.polytope import Polytope

__all__ = ["SAMPLE_FAILURES", "DisturbanceSetResult", "EstimationErrorResult", "InputSetResult", "ResidualSamples",
           "applied_torque", "disturbance_result", "disturbance_samples", "disturbance_set",
           "double_integrator_matrices", "estimation_error_set", "input_set", "sample_disturbances", "true_state"]


def double_integrator_matrices(Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """A = [[I, Ts I], [0, I]], B = [[Ts²/2 I], [Ts I]] of the two double integrators.

    Parameters
    ----------
    Ts : float
        Sampling time [s].

    Returns
    -------
    A, B : np.ndarray
        Shapes (4, 4) and (4, 2), state [x, y, vx, vy], input [ax, ay] (docs/architecture.md,
        'Conventions').
    """
    I, Z = np.eye(2), np.zeros((2, 2))
    return np.block([[I, Ts * I], [Z, I]]), np.vstack([0.5 * Ts**2 * I, Ts * I])


def _box(half_widths: np.ndarray) -> Polytope:
    return Polytope.box(-half_widths, half_widths)


@dataclass(frozen=True, eq=False)
class EstimationErrorResult:
    """V (a symmetric box) with the sampled range of each component of v = x − x̂.

    Attributes
    ----------
    V : Polytope
        The box.
    half_widths : np.ndarray
        Its half-widths, max |v_i| over the samples plus ``V_widening``.
    lower, upper : np.ndarray
        The smallest and largest sampled v_i.
    n_samples : int
        Number of samples.
    """

    V: Polytope
    half_widths: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    n_samples: int


def estimation_error_set(config: DesignConfig) -> EstimationErrorResult:
    """V: box bound of v = x − x̂ over the workspace.

    True joints from the REAL geometry (IK, and rates by the real Jacobian) for positions on
    ``sampling.estimation_grid`` and velocities on an n × n grid of the speed box
    (n = ``sampling.estimation_velocity_grid``, corners included: v is linear in the
    velocity at a fixed position, so the corners give the exact bound); x̂ from
    :class:`~fmus.runtime.estimator.TcpStateEstimator` with the IDENTIFIED geometry. The
    half-widths are the sampled max |v_i| plus ``V_widening`` (for an identified geometry
    known up to its uncertainty; docs/calibration.md).

    Raises
    ------
    DesignError
        If the estimator fails at a sampled position.
    """
    estimator = TcpStateEstimator(config.identified, assembly_mode=config.assembly_mode_sign)
    velocities = speed_grid(config.speed_max, config.sampling.estimation_velocity_grid)
    errors = []
    for x, y in sample_positions(config.polygon, config.sampling.estimation_grid).tolist():  # plain floats
        q1, q2 = inverse_kinematics(config.real, x, y, config.working_mode_signs)
        for vx, vy in velocities:
            dq1, dq2 = joint_rates(config.real, x, y, vx, vy, q1, q2)
            try:
                xe, ye, vxe, vye = estimator.estimate(q1, q2, dq1, dq2)
            except KinematicsError as exc:
                raise DesignError(f"the estimator fails at (x, y) = ({x:.4g}, {y:.4g}) m: {exc}") from None
            errors.append((x - xe, y - ye, vx - vxe, vy - vye))
    errors = np.array(errors)
    half = np.max(np.abs(errors), axis=0) + np.array(config.V_widening)
    return EstimationErrorResult(_box(half), half, errors.min(axis=0), errors.max(axis=0), len(errors))


@dataclass(frozen=True, eq=False)
class DisturbanceSetResult:
    """W (a symmetric box) and where its bound comes from.

    Attributes
    ----------
    W : Polytope
        The box, of half-widths ``half_widths`` = ``w_margin`` × ``raw_max``.
    half_widths, raw_max : np.ndarray
        The box's half-widths and the sampled max |w_i| (before the margin).
    model_part, estimation_part : np.ndarray
        The sampled max of |x⁺ − A x − B u| (true-state residual: model mismatch and the
        torque hold) and of |w − that| = |A v − v⁺| (the estimation error's share).
    worst_samples : list of dict
        Where each component's maximum occurs.
    n_samples, n_skipped, n_inputs : int
        Samples used, samples skipped (successor out of reach), inputs per state.
    max_torque : float
        Largest |tau_i| applied over the samples [N.m].
    """

    W: Polytope
    half_widths: np.ndarray
    raw_max: np.ndarray
    model_part: np.ndarray
    estimation_part: np.ndarray
    worst_samples: list = field(default_factory=list)
    n_samples: int = 0
    n_skipped: int = 0
    n_inputs: int = 0
    max_torque: float = 0.0


def disturbance_set(config: DesignConfig, U: Polytope) -> DisturbanceSetResult:
    """W: box bound (× ``w_margin``) of the one-step residual of the estimated state.

    The closed loop only meets pairs (x̂, u) with x̂ ∈ X, u ∈ U and A x̂ + B u ∈ X (the
    nominal successor is in X̄ and A_K Φ_K ⊕ W ⊆ Φ_K, so A x̂ + B u ∈ X ⊖ W), and those are
    sampled (:func:`disturbance_samples`, each residual by :func:`sample_disturbances`).
    Samples whose x⁺ leaves the reachable workspace are skipped, counted.

    Parameters
    ----------
    config : DesignConfig
        As in the module docstring.
    U : Polytope
        The input set (:func:`input_set`).

    Raises
    ------
    DesignError
        If no sample stayed in the reachable workspace.
    """
    placed, n_unplaced, n_inputs = disturbance_samples(config, U)
    return disturbance_result(config, sample_disturbances(config, placed), n_unplaced, n_inputs)


@dataclass(frozen=True, eq=False)
class ResidualSamples:
    """The residuals sampled at some pairs (x̂, u), in sampling order (:func:`disturbance_result` bounds them).

    Attributes
    ----------
    residuals, true_residuals : np.ndarray
        Shape (n, 4): the residual of the controller's state and of the true state per kept sample.
    states, inputs : np.ndarray
        Shapes (n, 4) and (n, 2): each kept sample's state and input.
    errors : np.ndarray
        Shape (k, 4): the predicted state's errors of a loop with delay (k = 0 without).
    n_skipped : int
        Samples skipped (a state out of reach).
    max_torque : float
        Largest |τ_i| applied [N.m].
    """

    residuals: np.ndarray
    true_residuals: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    errors: np.ndarray
    n_skipped: int
    max_torque: float

    @classmethod
    def collect(cls, residuals: list, true_residuals: list, samples: list, n_skipped: int, max_torque: float,
                errors: list = ()) -> ResidualSamples:
        """From per-sample lists (``samples``: (state, input) pairs)."""
        def rows(values: list, width: int) -> np.ndarray:
            return np.array(values, dtype=float).reshape(-1, width)

        return cls(rows(residuals, 4), rows(true_residuals, 4), rows([s for s, _ in samples], 4),
                   rows([u for _, u in samples], 2), rows(list(errors), 4), n_skipped, max_torque)

    @classmethod
    def joined(cls, parts: list[ResidualSamples]) -> ResidualSamples:
        """The samples of ``parts`` one after the other (the order of the sampling)."""
        def stack(name: str) -> np.ndarray:
            return np.concatenate([getattr(part, name) for part in parts])

        return cls(stack("residuals"), stack("true_residuals"), stack("states"), stack("inputs"), stack("errors"),
                   sum(part.n_skipped for part in parts), max([0.0, *(part.max_torque for part in parts)]))


def true_state(config: DesignConfig, x: float, y: float, vx: float, vy: float) -> tuple[tuple, tuple]:
    """The joints the encoders read for the estimate (x, y, vx, vy) and the true TCP state they mean.

    q = IK_identified(x, y) and the joint rates by the identified Jacobian (what the
    encoders must read for the estimator to say x̂); the true state from the REAL forward
    kinematics and Jacobian.

    Returns
    -------
    ((q1, q2), (x, y, vx, vy))
        As floats.

    Raises
    ------
    KinematicsError
        If (x, y) is out of reach.
    """
    ident, real = config.identified, config.real
    q1, q2 = inverse_kinematics(ident, x, y, config.working_mode_signs)
    dq1, dq2 = joint_rates(ident, x, y, vx, vy, q1, q2)
    xt, yt = forward_kinematics(real, q1, q2, config.assembly_mode_sign)
    return (q1, q2), (xt, yt, *tcp_velocity(real, xt, yt, q1, q2, dq1, dq2))


#: What a sample that leaves the reachable workspace raises: the kinematics' error, or, for
#: a non-finite state, the plant's FloatingPointError (ZeroDivisionError where plain floats divide by 0).
SAMPLE_FAILURES = (KinematicsError, FloatingPointError, ZeroDivisionError)


def sample_disturbances(config: DesignConfig, pairs: list[tuple[np.ndarray, np.ndarray]]) -> ResidualSamples:
    """The one-step residuals w = x̂⁺ − A x̂ − B u at the pairs (x̂, u) (:func:`disturbance_samples`).

    For each pair: the joints and the true state x (:func:`true_state`); τ = D̂(x̂) u + Ĥ(x̂)
    (identified model at x̂, as the controllers apply it); the REAL plant integrates one Ts
    with τ held; x̂⁺ = estimate(q(x⁺)). This is the paper's w′ + (I − A) v as the controller
    sees it. Everything per sample is computed with plain floats (the robot functions are
    written for them); pairs of one state share its kinematics.

    Parameters
    ----------
    config : DesignConfig
        The models, Ts and the plant's sub-steps.
    pairs : list of (np.ndarray, np.ndarray)
        The (x̂, u) pairs, shapes (4,) and (2,).

    Returns
    -------
    ResidualSamples
    """
    Ts, ident = config.Ts, config.identified
    A, B = double_integrator_matrices(Ts)
    estimator = TcpStateEstimator(ident, assembly_mode=config.assembly_mode_sign)
    centre = np.mean(np.asarray(config.polygon), axis=0)
    plant = design_plant(config.real, float(centre[0]), float(centre[1]), substeps=config.sampling.plant_substeps,
                         working_mode=config.working_mode_signs)
    residuals, true_residuals, samples, max_torque, n_skipped = [], [], [], 0.0, 0
    state, start = None, None
    for x_hat, u in pairs:
        previous, state = state, tuple(float(v) for v in x_hat)
        if state != previous:  # what the inputs of one state share: its kinematics, D̂, Ĥ, A x̂ and A x
            try:
                joints, x_true = true_state(config, *state)
                start = dynamics_matrices(ident, *state, *joints), x_true, A @ x_hat, A @ np.array(x_true)
            except SAMPLE_FAILURES:
                start = None
        if start is None:
            n_skipped += 1
            continue
        dynamics, x_true, A_x_hat, A_x_true = start
        try:
            tau1, tau2 = applied_torque(dynamics, u)
            plant.state = x_true
            x_next = np.array(plant.step(tau1, tau2, Ts))
            xh_next = np.array(estimator.estimate(*plant.joint_measurements()))
        except SAMPLE_FAILURES:
            n_skipped += 1
            continue
        max_torque = max(max_torque, abs(tau1), abs(tau2))
        Bu = B @ u
        residuals.append(xh_next - A_x_hat - Bu)
        true_residuals.append(x_next - A_x_true - Bu)
        samples.append((x_hat, u))
    return ResidualSamples.collect(residuals, true_residuals, samples, n_skipped, max_torque)


def applied_torque(dynamics: tuple[float, ...], u) -> tuple[float, float]:
    """τ = D u + H from ``dynamics = (d11, d12, d21, d22, h1, h2)`` (:func:`~fmus.runtime.robot.dynamics_matrices`).

    With the identified model's D̂(x̂), Ĥ(x̂) this is the torque the controllers apply for u.
    Returns plain floats whatever ``u`` is (numpy scalars would slow every later step of the plant).
    """
    d11, d12, d21, d22, h1, h2 = dynamics
    u0, u1 = float(u[0]), float(u[1])
    return d11 * u0 + d12 * u1 + h1, d21 * u0 + d22 * u1 + h2


def disturbance_samples(config: DesignConfig, U: Polytope) -> tuple[list[tuple[np.ndarray, np.ndarray]], int, int]:
    """The (x̂, u) pairs W is sampled at (see :func:`disturbance_set`), placed in the polygon.

    Parameters
    ----------
    config : DesignConfig
        The grids (``sampling.disturbance_*``), the speed bound and the polygon.
    U : Polytope
        The input set whose vertices are the inputs.

    Returns
    -------
    (list of (np.ndarray, np.ndarray), int, int)
        The pairs in sampling order, how many could not be placed (the polygon too thin for
        the step), and how many of U's vertices are used as inputs.
    """
    Ts, s = config.Ts, config.speed_max
    centre = np.mean(np.asarray(config.polygon), axis=0)
    poly = polygon_polytope(config.polygon)
    vertices = vertex_samples(U, config.sampling.disturbance_input_directions)
    placed, n_skipped = [], 0
    for px, py in sample_positions(config.polygon, config.sampling.disturbance_grid):
        for vx, vy in speed_grid(s, config.sampling.disturbance_velocity_grid):
            admissible = vertices
            for normal, offset in (((1.0, 0.0), s - vx), ((-1.0, 0.0), s + vx),
                                   ((0.0, 1.0), s - vy), ((0.0, -1.0), s + vy)):
                admissible = clip_polygon(admissible, np.array(normal), offset / Ts)
            for u in np.vstack([admissible, np.zeros((1, 2))]):
                t = pull_inside(poly, np.array([px, py]), Ts * np.array([vx, vy]) + 0.5 * Ts**2 * u, centre)
                if t > 1.0:  # the polygon is too thin for this step
                    n_skipped += 1
                    continue
                x, y = px + t * (centre[0] - px), py + t * (centre[1] - py)
                placed.append((np.array([x, y, vx, vy]), u))
    return placed, n_skipped, len(vertices)


def disturbance_result(config: DesignConfig, sampled: ResidualSamples, n_unplaced: int, n_inputs: int,
                       state_key: str = "x_hat") -> DisturbanceSetResult:
    """The box W (× ``w_margin``) of sampled residuals, with where each component's maximum occurs.

    Parameters
    ----------
    config : DesignConfig
        Supplies ``w_margin``.
    sampled : ResidualSamples
        The residuals, states and inputs of every kept sample.
    n_unplaced, n_inputs : int
        Samples that could not be placed (skipped besides ``sampled.n_skipped``); U's vertices used as inputs.
    state_key : str
        The name of the sample's state in ``worst_samples``.

    Returns
    -------
    DisturbanceSetResult

    Raises
    ------
    DesignError
        If no sample was kept.
    """
    w, w_true = sampled.residuals, sampled.true_residuals
    if not len(w):
        raise DesignError("no W sample stayed in the reachable workspace over one step"
                          if state_key == "x_hat" else
                          "no W sample for the loop delay stayed in the reachable workspace")
    raw = np.max(np.abs(w), axis=0)
    worst = []
    for i, name in enumerate(("x", "y", "vx", "vy")):
        k = int(np.argmax(np.abs(w[:, i])))
        worst.append({"component": name, "w": float(w[k, i]), state_key: sampled.states[k].tolist(),
                      "u": sampled.inputs[k].tolist()})
    half = config.w_margin * raw
    return DisturbanceSetResult(_box(half), half, raw, np.max(np.abs(w_true), axis=0),
                                np.max(np.abs(w - w_true), axis=0), worst, len(w),
                                n_unplaced + sampled.n_skipped, n_inputs, sampled.max_torque)
