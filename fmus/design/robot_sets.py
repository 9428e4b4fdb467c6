"""The constraint and disturbance sets that need the 5R robot model.

All sets are :class:`~fmus.design.polytope.Polytope` objects in the state order
x = [x, y, vx, vy] and the input order u = [ax, ay] (X, the workspace polygon × the
speed box, is :func:`fmus.design.workspace.state_set`):

- :func:`estimation_error_set`: V, the box bound of v = x − x̂ (real IK, identified FK);
- :func:`input_set`: U = ∩ {u : |D̂(x̂) u + Ĥ(x̂)| ≤ τ_max} over sampled admissible x̂;
- :func:`disturbance_set`: W, the box bound of the one-step residual of the estimated
  state, x̂⁺ − A x̂ − B u, with the real plant integrated over Ts.

Each function takes the design configuration ``config``
(:class:`~fmus.design.config.DesignConfig`) and returns a result object (the set, and where
its bound comes from); it raises :class:`~fmus.design.config.DesignError` if the set cannot
be built. Every bound is sampled; the densities are in the configuration (``[sampling]``).
See docs/architecture.md, section 'The offline design pipeline'.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from ..runtime.estimator import TcpStateEstimator
from ..runtime.plant import RobotPlant
from ..runtime.robot import (
    KinematicsError,
    RobotParameters,
    dynamics_matrices,
    forward_kinematics,
    inverse_kinematics,
    joint_rates,
    tcp_velocity,
)
from .config import DesignConfig, DesignError
from .lp import maximize_linear
from .planar import (
    clip_polygon,
    polygon_polytope,
    prune_2d,
    pull_inside,
    quadratic_extremes,
    sample_positions,
    speed_grid,
    vertex_samples,
)
from .polytope import Polytope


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


def _velocity_terms(p: RobotParameters, x: float, y: float, q1: float, q2: float,
                    vx: float, vy: float) -> np.ndarray:
    """``H(c, c')`` of ``tau = D c'' + H`` (velocity and gravity terms) of ``p`` at a known joint pose."""
    return np.array(dynamics_matrices(p, x, y, vx, vy, q1, q2)[4:])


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
        Its half-widths, max |v_i| over the samples.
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
    :class:`~fmus.runtime.estimator.TcpStateEstimator` with the IDENTIFIED geometry.

    Raises
    ------
    DesignError
        If the estimator fails at a sampled position.
    """
    estimator = TcpStateEstimator(config.identified, assembly_mode=config.assembly_mode_sign)
    velocities = speed_grid(config.speed_max, config.sampling.estimation_velocity_grid)
    errors = []
    for x, y in sample_positions(config.polygon, config.sampling.estimation_grid):
        q1, q2 = inverse_kinematics(config.real, x, y, config.working_mode_signs)
        for vx, vy in velocities:
            dq1, dq2 = joint_rates(config.real, x, y, vx, vy, q1, q2)
            try:
                xe, ye, vxe, vye = estimator.estimate(q1, q2, dq1, dq2)
            except KinematicsError as exc:
                raise DesignError(f"the estimator fails at (x, y) = ({x:.4g}, {y:.4g}) m: {exc}") from None
            errors.append((x - xe, y - ye, vx - vxe, vy - vye))
    errors = np.array(errors)
    half = np.max(np.abs(errors), axis=0)
    return EstimationErrorResult(_box(half), half, errors.min(axis=0), errors.max(axis=0), len(errors))


@dataclass(frozen=True, eq=False)
class InputSetResult:
    """U and what limits it.

    Attributes
    ----------
    U : Polytope
        Pruned H-representation over u = [ax, ay].
    inner_box_half_widths : np.ndarray
        Largest box about u = 0 inside U [m/s²].
    tau_for_nonempty : float
        Smallest τ_max for which the sampled U is non-empty [N·m].
    velocity_torque : float
        Largest |Ĥ_i| over the samples (the torque coasting needs) [N·m] ...
    velocity_torque_state : tuple
        ... and the state (x, y, vx, vy) where it occurs.
    rows_before_pruning, n_positions : int
    quadratic_fit_residual : float
        Largest misfit of Ĥ to a quadratic in v on the velocity grid [N·m] (≈ 1e-13).
    """

    U: Polytope
    inner_box_half_widths: np.ndarray
    tau_for_nonempty: float
    velocity_torque: float
    velocity_torque_state: tuple
    rows_before_pruning: int
    n_positions: int
    quadratic_fit_residual: float


def input_set(config: DesignConfig) -> InputSetResult:
    """U = ∩ over sampled x̂ ∈ X of {u : |D̂(x̂) u + Ĥ(x̂)| ≤ τ_max} (identified model).

    D̂ depends on the position only and Ĥ is a quadratic form in the velocity (plus gravity),
    so per position the bound over the speed box is the larger of the n × n grid
    (``sampling.input_velocity_grid``, corners included) and the closed-form extremum of the
    fitted quadratic; 4 rows per sampled position (``sampling.input_grid`` plus the vertices).

    Raises
    ------
    DesignError
        If U is empty, or does not contain u = 0 (then coasting at speed is impossible).
    """
    p, mode, s, tau = config.identified, config.working_mode_signs, config.speed_max, config.tau_max
    velocities = speed_grid(s, config.sampling.input_velocity_grid)
    rows, offsets, residual = [], [], 0.0
    worst = (0.0, (0.0, 0.0, 0.0, 0.0))
    positions = sample_positions(config.polygon, config.sampling.input_grid)
    for x, y in positions:
        try:
            q1, q2 = inverse_kinematics(p, x, y, mode)
        except KinematicsError as exc:
            raise DesignError(f"identified model: {exc}") from None

        h_at = functools.partial(_velocity_terms, p, x, y, q1, q2)  # Ĥ at this position, by (vx, vy)
        d11, d12, d21, d22, h01, h02 = dynamics_matrices(p, x, y, 0.0, 0.0, q1, q2)
        h0 = np.array([h01, h02])
        a = (h_at(s, 0.0) - h0) / s**2
        c = (h_at(0.0, s) - h0) / s**2
        b = (h_at(s, s) - h0) / s**2 - a - c
        grid = np.array([h_at(vx, vy) for vx, vy in velocities])
        V = np.array(velocities)
        fit = h0 + np.outer(V[:, 0] ** 2, a) + np.outer(V[:, 0] * V[:, 1], b) + np.outer(V[:, 1] ** 2, c)
        residual = max(residual, float(np.max(np.abs(fit - grid))))
        for i, D_row in enumerate(([d11, d12], [d21, d22])):
            low, high = quadratic_extremes(h0[i], a[i], b[i], c[i], s)
            low, high = min(low, grid[:, i].min()), max(high, grid[:, i].max())
            rows += [D_row, [-D_row[0], -D_row[1]]]
            offsets += [tau - high, tau + low]
            k = int(np.argmax(np.abs(grid[:, i])))
            if max(abs(low), abs(high)) > worst[0]:
                worst = (max(abs(low), abs(high)), (float(x), float(y)) + velocities[k])
    H, h = np.array(rows), np.array(offsets)
    # The smallest tau_max with a non-empty U: min t s.t. H u <= (h - tau) + t, over (u, t).
    status, value, _ = maximize_linear(np.array([0.0, 0.0, -1.0]),
                                       np.hstack([H, -np.ones((len(h), 1))]), h - tau)
    tau_needed = -value if status == "optimal" else math.inf
    where = ", ".join(f"{v:.3g}" for v in worst[1])
    advice = f"at (x, y, vx, vy) = ({where}); raise tau_max above {{:.1f}} N.m or lower speed_max"
    if tau <= tau_needed * (1.0 + 1e-9):
        raise DesignError(f"U is empty for tau_max = {tau:g} N.m: the velocity terms alone need "
                          f"{worst[0]:.1f} N.m " + advice.format(max(tau_needed, worst[0])))
    if tau < worst[0]:
        raise DesignError(f"U does not contain u = 0 for tau_max = {tau:g} N.m (the robot cannot coast): "
                          f"the velocity terms alone need {worst[0]:.1f} N.m " + advice.format(worst[0]))
    U = prune_2d(H, h)
    box = U.largest_inner_box_half_widths(np.ones(2), center=np.zeros(2))
    return InputSetResult(U, box, tau_needed, worst[0], worst[1], len(h), len(positions), residual)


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
    sampled: estimated states x̂ with positions on ``sampling.disturbance_grid`` and
    velocities on an n × n speed grid (n = ``sampling.disturbance_velocity_grid``); inputs
    u ∈ {0} ∪ vertices of U ∩ {u : |v̂ + Ts u| ≤ speed_max} (U's vertices thinned to the
    maximisers of ``sampling.disturbance_input_directions`` directions; 0 keeps them all); a
    position whose successor would leave the polygon is moved towards the polygon's centre
    (the vertex mean) until the successor is on its boundary. For each sample: q = IK_identified(x̂) and the joint rates
    by the identified Jacobian (what the encoders must read for the estimator to say x̂); the
    true state x from the REAL forward kinematics; τ = D̂(x̂) u + Ĥ(x̂) (identified model at x̂,
    as the controllers apply it); the REAL plant integrates one Ts with τ held;
    x̂⁺ = estimate(q(x⁺)); w = x̂⁺ − A x̂ − B u. This is the paper's w′ + (I − A) v as the
    controller sees it. Samples whose x⁺ leaves the reachable workspace are skipped, counted.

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
    Ts, real, ident, mode = config.Ts, config.real, config.identified, config.working_mode_signs
    assembly = config.assembly_mode_sign
    A, B = double_integrator_matrices(Ts)
    estimator = TcpStateEstimator(ident, assembly_mode=assembly)
    centre = np.mean(np.asarray(config.polygon), axis=0)
    plant = RobotPlant(real, float(centre[0]), float(centre[1]), substeps=config.sampling.plant_substeps,
                       working_mode=mode)
    placed, n_skipped, n_inputs = disturbance_samples(config, U)
    residuals, true_residuals, samples, max_torque = [], [], [], 0.0
    for x_hat, u in placed:
        x, y, vx, vy = x_hat
        try:
            q1, q2 = inverse_kinematics(ident, x, y, mode)
            dq1, dq2 = joint_rates(ident, x, y, vx, vy, q1, q2)
            xt, yt = forward_kinematics(real, q1, q2, assembly)
            x_true = np.array([xt, yt, *tcp_velocity(real, xt, yt, q1, q2, dq1, dq2)])
            tau1, tau2 = identified_torque(ident, x_hat, (q1, q2), u)
            plant.state = tuple(float(v) for v in x_true)
            x_next = np.array(plant.step(tau1, tau2, Ts))
            xh_next = np.array(estimator.estimate(*plant.joint_measurements()))
        except (KinematicsError, FloatingPointError):
            n_skipped += 1
            continue
        max_torque = max(max_torque, abs(tau1), abs(tau2))
        residuals.append(xh_next - A @ x_hat - B @ u)
        true_residuals.append(x_next - A @ x_true - B @ u)
        samples.append((x_hat, u))
    if not residuals:
        raise DesignError("no W sample stayed in the reachable workspace over one step")
    return disturbance_result(config, residuals, true_residuals, samples, n_skipped, n_inputs, max_torque)


def identified_torque(params: RobotParameters, state, joints: tuple[float, float], u) -> tuple[float, float]:
    """τ = D̂(x) u + Ĥ(x) of the model ``params`` at ``state`` (joint angles ``joints``), as the controllers apply it."""
    x, y, vx, vy = state
    d11, d12, d21, d22, h1, h2 = dynamics_matrices(params, x, y, vx, vy, *joints)
    return d11 * u[0] + d12 * u[1] + h1, d21 * u[0] + d22 * u[1] + h2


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


def disturbance_result(config: DesignConfig, residuals: list, true_residuals: list, samples: list, n_skipped: int,
                       n_inputs: int, max_torque: float, state_key: str = "x_hat") -> DisturbanceSetResult:
    """The box W (× ``w_margin``) of sampled residuals, with where each component's maximum occurs.

    Parameters
    ----------
    config : DesignConfig
        Supplies ``w_margin``.
    residuals, true_residuals : list of np.ndarray
        The residuals of the controller's state and of the true state, one per sample.
    samples : list of (np.ndarray, np.ndarray)
        The (state, input) of each sample.
    n_skipped, n_inputs : int
        Samples skipped; U's vertices used as inputs.
    max_torque : float
        The largest |τ_i| applied [N.m].
    state_key : str
        The name of the sample's state in ``worst_samples``.

    Returns
    -------
    DisturbanceSetResult
    """
    w, w_true = np.array(residuals), np.array(true_residuals)
    raw = np.max(np.abs(w), axis=0)
    worst = []
    for i, name in enumerate(("x", "y", "vx", "vy")):
        k = int(np.argmax(np.abs(w[:, i])))
        worst.append({"component": name, "w": float(w[k, i]), state_key: np.asarray(samples[k][0]).tolist(),
                      "u": np.asarray(samples[k][1]).tolist()})
    half = config.w_margin * raw
    return DisturbanceSetResult(_box(half), half, raw, np.max(np.abs(w_true), axis=0),
                                np.max(np.abs(w - w_true), axis=0), worst, len(w), n_skipped,
                                n_inputs, max_torque)
