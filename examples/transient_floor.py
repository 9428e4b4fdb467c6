"""The smallest true-TCP MSE any controller can reach on the transient scenario within τ_max.

    python examples/transient_floor.py [--horizon 0.4] [--step 0.001] [--results DIR]

The transient scenario's reference starts at (1.57, 2.26) m/s while the robot is at rest, so
every controller lags it at first by as much as its torques allow. This computes that floor: the
open-loop torques with |τ_i| ≤ τ_max that minimise ∫ |p − r|² over the first ``--horizon``
seconds, for the real robot's task-space dynamics (``fmus.runtime.robot.dynamics_matrices``,
linearised along the path: the problem is solved three times, each along the previous
solution's path and velocity), with perfect knowledge of the future and no estimation error.
Divided by the run's length it bounds the whole run's true MSE from below (after the horizon the
bound counts no error at all). With ``--results DIR`` (a result folder of ``python -m orchestrator
run robot_cosim/scenarios/transient.toml``) each controller's true MSE is printed beside the
floor (docs/results.md gives the calibrated robot's beside it).
"""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path

import cvxpy as cp
import numpy as np

from fmus.design.config import load_design_config
from fmus.runtime.reference import SinusoidalReference
from fmus.runtime.robot import dynamics_matrices, inverse_kinematics

SCENARIO = Path(__file__).resolve().parents[1] / "robot_cosim" / "scenarios" / "transient.toml"
DESIGN = load_design_config()  # the default design: its real robot and its τ_max [N·m]
REAL, TAU_MAX = DESIGN.real, DESIGN.tau_max
SCALE = 1e3  # the error in mm inside the problem, for the solver's tolerances


def _scenario() -> tuple[SinusoidalReference, float]:
    data = tomllib.loads(SCENARIO.read_text())
    return SinusoidalReference(**data["components"]["reference"]["parameters"]), float(data["simulation"]["stop_time"])


def catch_up_floor(horizon: float, step: float) -> tuple[float, float]:
    """The least ∫ |p − r|² [m² s] over ``horizon`` and the error left at its end [m]."""
    reference, _ = _scenario()
    n = round(horizon / step)
    r = np.array([reference.sample(k * step)[:2] for k in range(n + 1)])
    path, velocity = np.tile(r[0], (n, 1)), np.zeros((n, 2))
    for _ in range(3):
        p, v, tau = cp.Variable((n + 1, 2)), cp.Variable((n + 1, 2)), cp.Variable((n, 2))
        constraints = [p[0] == r[0], v[0] == 0.0, cp.abs(tau) <= TAU_MAX]
        for k in range(n):
            q = inverse_kinematics(REAL, *path[k])
            d11, d12, d21, d22, h1, h2 = dynamics_matrices(REAL, *path[k], *velocity[k], *q)
            a = np.linalg.inv(np.array([[d11, d12], [d21, d22]])) @ (tau[k] - np.array([h1, h2]))
            constraints += [p[k + 1] == p[k] + step * v[k] + 0.5 * step * step * a, v[k + 1] == v[k] + step * a]
        problem = cp.Problem(cp.Minimize(cp.sum_squares(SCALE * (p - r)) * step), constraints)
        problem.solve(solver=cp.CLARABEL)
        if problem.status != cp.OPTIMAL:
            raise SystemExit(f"error: the catch-up problem is {problem.status} (try another --horizon or --step)")
        path, velocity = p.value[:-1], v.value[:-1]
    return problem.value / SCALE**2, float(np.linalg.norm(p.value[-1] - r[-1]))


def main() -> None:
    """Print the floor and the controllers' figures beside it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=float, default=0.4, help="seconds of catch-up optimised")
    parser.add_argument("--step", type=float, default=0.001, help="the problem's time step [s]")
    parser.add_argument("--results", type=Path, help="a result folder of the transient scenario's run")
    args = parser.parse_args()
    integral, left = catch_up_floor(args.horizon, args.step)
    _, run = _scenario()
    floor = integral / run
    print(f"least ∫|p − r|² over the first {args.horizon:g} s within |τ| ≤ {TAU_MAX:g} N·m: {integral:.4e} m² s "
          f"(error left {left * 1e3:.3f} mm)")
    print(f"floor of the {run:g} s run's true MSE: {floor:.4e} m²")
    if args.results is not None:
        print("| controller | true MSE [m²] | / floor |\n|---|---|---|")
        for summary in sorted(args.results.glob("*/summary.json")):
            mse = json.loads(summary.read_text())["mse"]
            print(f"| {summary.parent.name} | {mse:.3e} | {mse / floor:.2f} |")

if __name__ == "__main__":
    main()
