"""The input set U of the offline design: what the torque limit leaves of the accelerations.

U = ∩ over sampled admissible estimated states x̂ of {u : |D̂(x̂) u + Ĥ(x̂)| ≤ τ_max}
(identified model), a :class:`~fmus.design.sets.polytope.Polytope` over u = [ax, ay]; one of
the robot-specific sets of :mod:`.robot_sets` (which also exports it).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..runtime.robot import KinematicsError, RobotParameters, dynamics_matrices, inverse_kinematics
from .config import DesignConfig, DesignError
from .planar import prune_2d, quadratic_extremes, sample_positions, speed_grid
from .sets.lp import maximize_linear
from .sets.polytope import Polytope


def _velocity_terms(p: RobotParameters, x: float, y: float, q1: float, q2: float,
                    vx: float, vy: float) -> np.ndarray:
    """``H(c, c')`` of ``tau = D c'' + H`` (velocity and gravity terms) of ``p`` at a known joint pose."""
    return np.array(dynamics_matrices(p, x, y, vx, vy, q1, q2)[4:])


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
    for x, y in positions.tolist():  # plain floats: the robot functions are written for them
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
