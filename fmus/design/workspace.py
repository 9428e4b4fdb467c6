"""The state set X of the offline design: the workspace polygon, checked for singularities, × the speed box."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..runtime.robot import KinematicsError, forward_kinematics, inverse_kinematics, singularity_margins
from .config import DesignConfig, DesignError
from .planar import polygon_polytope, sample_positions
from .sets.polytope import Polytope


@dataclass(frozen=True, eq=False)
class StateSetResult:
    """X and the singularity check of the workspace polygon.

    Attributes
    ----------
    X : Polytope
        The state set over [x, y, vx, vy].
    polygon : Polytope
        The workspace polygon over [x, y].
    margins : dict
        ``margins[geometry][kind] = (margin, x, y)``: the smallest |sin| margin of each kind
        (``"serial"``, ``"parallel"``) over the sampled points, and where it occurs.
    n_points : int
        Number of points checked.
    """

    X: Polytope
    polygon: Polytope
    margins: dict
    n_points: int


def state_set(config: DesignConfig) -> StateSetResult:
    """X = polygon × {|vx|, |vy| ≤ speed_max}, with the polygon checked for singularities.

    The polygon is sampled on ``sampling.singularity_grid`` plus
    ``sampling.singularity_edge_points`` per edge; at every point both geometries (real and
    identified) must reach it in the configured working mode, the forward kinematics must
    return it in the configured assembly mode, and both |sin| margins must be at least
    ``min_singularity_margin``.

    Parameters
    ----------
    config : DesignConfig
        The design configuration.

    Returns
    -------
    StateSetResult
        X and the margins found.

    Raises
    ------
    DesignError
        Naming the geometry, the singularity type, the worst point and its margin.
    """
    poly = polygon_polytope(config.polygon)
    P = np.asarray(config.polygon)
    t = np.linspace(0.0, 1.0, config.sampling.singularity_edge_points)
    edge_points = [P[i] + s * (P[(i + 1) % len(P)] - P[i]) for i in range(len(P)) for s in t]
    points = np.unique(np.round(np.vstack([sample_positions(P, config.sampling.singularity_grid),
                                           edge_points]), 12), axis=0)
    limit = config.min_singularity_margin
    margins, problems = {}, []
    for name, geometry in (("real", config.real), ("identified", config.identified)):
        worst = {"serial": (math.inf, 0.0, 0.0), "parallel": (math.inf, 0.0, 0.0)}
        unreachable, other_mode = [], []
        for x, y in points:
            try:
                q1, q2 = inverse_kinematics(geometry, x, y, config.working_mode_signs)
                xf, yf = forward_kinematics(geometry, q1, q2, config.assembly_mode_sign)
            except KinematicsError:
                unreachable.append((x, y))
                continue
            if math.hypot(xf - x, yf - y) > 1e-9:
                other_mode.append((x, y))
            for kind, value in zip(("serial", "parallel"), singularity_margins(geometry, x, y, q1, q2)):
                if value < worst[kind][0]:
                    worst[kind] = (value, float(x), float(y))
        margins[name] = worst
        if unreachable:
            x, y = max(unreachable, key=lambda p: abs(p[1] - P[:, 1].mean()) + abs(p[0] - P[:, 0].mean()))
            problems.append(f"{len(unreachable)} of {len(points)} sampled points are out of reach of the {name} "
                            f"geometry (beyond the serial singularity of a fully stretched or folded chain), "
                            f"e.g. (x, y) = ({x:.4g}, {y:.4g}) m")
        if other_mode:
            x, y = other_mode[0]
            problems.append(f"{len(other_mode)} sampled points lie in the other assembly mode of the {name} "
                            f"geometry (across a parallel singularity), e.g. (x, y) = ({x:.4g}, {y:.4g}) m")
        for kind, label in (("serial", "serial (type-1)"), ("parallel", "parallel (type-2)")):
            value, x, y = worst[kind]
            if value < limit:
                problems.append(f"{label} singularity margin {value:.3g} < min_singularity_margin {limit:g} "
                                f"(short by {limit - value:.3g}) at (x, y) = ({x:.4g}, {y:.4g}) m, {name} geometry")
    if problems:
        raise DesignError("the workspace polygon is not clear of singularities: " + "; ".join(problems))
    s = config.speed_max
    speed = Polytope(np.array([[1.0, 0], [0, 1.0], [-1.0, 0], [0, -1.0]]), np.full(4, s))
    return StateSetResult(poly.cartesian_product(speed), poly, margins, len(points))
