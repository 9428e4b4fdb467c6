"""Tests of the analysis package, and the synthetic data they share.

:func:`synthetic_design_dict` is a small design file with box sets (schema
``rmpct-5r.design/4``); :func:`synthetic_result` a recorded run with every column of
:mod:`analysis.signals`, tracking a sine with a chosen constant position offset.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from analysis import signals as sig
from orchestrator.results import SimulationResult

TS = 0.01
TAU_MAX = 20.0
SPEED_MAX = 2.0
X_LOW, X_HIGH = np.array([-0.3, 0.7, -SPEED_MAX, -SPEED_MAX]), np.array([0.3, 1.2, SPEED_MAX, SPEED_MAX])
PHI_HALF = np.array([0.01, 0.01, 0.3, 0.3])


def _box(low, high) -> dict:
    low, high = np.asarray(low, float), np.asarray(high, float)
    n = low.size
    return {"H": np.vstack([np.eye(n), -np.eye(n)]).tolist(), "h": np.concatenate([high, -low]).tolist()}


def synthetic_design_dict() -> dict:
    """A design file with box sets: X = [−0.3, 0.3] × [0.7, 1.2] × |v| ≤ 2, |tau| ≤ 20 N.m."""
    A = np.block([[np.eye(2), TS * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    B = np.vstack([TS ** 2 / 2 * np.eye(2), TS * np.eye(2)])
    K = np.hstack([-800.0 * np.eye(2), -40.0 * np.eye(2)])
    xbar_low, xbar_high = X_LOW + PHI_HALF, X_HIGH - PHI_HALF
    # Omega over (x, y, vx, vy, theta_x, theta_y): x in Xbar, |v| <= 1, theta in 0.99 Xbar's
    # position box, and |p - theta| <= 0.05 per axis.
    om = _box(np.concatenate([xbar_low[:2], [-1, -1], 0.99 * xbar_low[:2] + 0.01 * xbar_high[:2]]),
              np.concatenate([xbar_high[:2], [1, 1], 0.99 * xbar_high[:2] + 0.01 * xbar_low[:2]]))
    coupling = np.zeros((4, 6))
    for i in range(2):
        coupling[2 * i, i], coupling[2 * i, 4 + i] = 1.0, -1.0
        coupling[2 * i + 1, i], coupling[2 * i + 1, 4 + i] = -1.0, 1.0
    om["H"] += coupling.tolist()
    om["h"] += [0.05] * 4
    polygon = [[-0.3, 0.7], [0.3, 0.7], [0.3, 1.2], [-0.3, 1.2]]
    return {
        "schema": "rmpct-5r.design/4", "config_sha256": "0" * 64, "config_source": "default", "loop_delay": 0.0,
        "Ts": TS, "horizon": 3, "lambda": 0.99, "tau_max": TAU_MAX,
        "A": A.tolist(), "B": B.tolist(), "K": K.tolist(),
        "Q": np.diag([1e4, 1e4, 1, 1]).tolist(), "R": (1e-2 * np.eye(2)).tolist(),
        "P": np.eye(4).tolist(), "T": (100 * np.eye(2)).tolist(),
        "M_x": np.vstack([np.eye(2), np.zeros((2, 2))]).tolist(), "M_u": np.zeros((2, 2)).tolist(),
        "sets": {
            "X": _box(X_LOW, X_HIGH),
            "V": _box(-np.array([2e-3, 1e-2, 0.04, 0.09]), [2e-3, 1e-2, 0.04, 0.09]),
            "W": _box(-np.array([1e-5, 1e-5, 2e-3, 2e-3]), [1e-5, 1e-5, 2e-3, 2e-3]),
            "U": _box([-50, -50], [50, 50]),
            "Phi": _box(-PHI_HALF, PHI_HALF),
            "Xbar": _box(xbar_low, xbar_high),
            "Ubar": _box([-40, -40], [40, 40]),
            "Omega": om,
        },
        "identified": {"L1": 0.8},
        "workspace": {"polygon": polygon, "speed_max": SPEED_MAX},
        "info": {"note": "synthetic design for the analysis tests"},
        "monitor": {"joint_jerk_bound": 4.0e4, "stop_deceleration": 30.0, "hold_kp": 100.0, "hold_after": 0.1},
    }


def write_synthetic_design(path: Path) -> Path:
    """Write :func:`synthetic_design_dict` to ``path``."""
    path.write_text(json.dumps(synthetic_design_dict()))
    return path


def synthetic_result(n: int = 201, offset=(0.003, 0.0), est_offset=(0.0, 0.0), mpc: bool = True,
                     amplitude: float = 0.1) -> SimulationResult:
    """A run of ``n`` rows tracking ``r = (A sin 2πt, 0.95 + A cos 2πt)``.

    The true TCP is ``r + offset`` (velocity = the reference's), the estimate
    ``r + est_offset``; torques are 5 sin, well inside ±20 N.m; x̄* = x̂ (inside Φ); QPs solved.
    """
    t = TS * np.arange(n)
    w = 2 * np.pi
    cols: dict[str, np.ndarray] = {}
    ref = {"x": amplitude * np.sin(w * t), "y": 0.95 + amplitude * np.cos(w * t),
           "vx": amplitude * w * np.cos(w * t), "vy": -amplitude * w * np.sin(w * t),
           "ax": -amplitude * w ** 2 * np.sin(w * t), "ay": -amplitude * w ** 2 * np.cos(w * t)}
    for j in range(sig.PREVIEW_STEPS + 1):
        for q, values in ref.items():
            cols[sig.reference(q, j)] = np.interp(t + j * TS, t, values)
    true = [ref["x"] + offset[0], ref["y"] + offset[1], ref["vx"], ref["vy"]]
    est = [ref["x"] + est_offset[0], ref["y"] + est_offset[1], ref["vx"], ref["vy"]]
    cols.update(zip(sig.TRUE_STATE, true))
    cols.update(zip(sig.EST_STATE, est))
    cols.update({sig.Q1: np.full(n, 1.0), sig.Q2: np.full(n, 2.0), sig.DQ1: np.zeros(n), sig.DQ2: np.zeros(n)})
    cols.update({sig.TAU1: 5 * np.sin(w * t), sig.TAU2: 5 * np.cos(w * t), sig.U_X: ref["ax"], sig.U_Y: ref["ay"],
                 sig.SATURATION_COUNT: np.zeros(n), sig.COMPUTE_TIME: np.full(n, 40e-6)})
    if mpc:
        cols.update(zip(sig.XBAR_STATE, est))
        cols.update({sig.UBAR_X: ref["ax"], sig.UBAR_Y: ref["ay"], sig.THETA_X: ref["x"], sig.THETA_Y: ref["y"],
                     sig.QP_COST: np.ones(n), sig.SOLVE_TIME: np.full(n, 10e-6), sig.QP_STATUS: np.ones(n),
                     sig.QP_ITERATIONS: np.full(n, 3.0), sig.INFEASIBLE_STEPS: np.zeros(n)})
    names = list(cols)
    return SimulationResult(t, names, np.column_stack([cols[k] for k in names]))


def replace_column(result: SimulationResult, name: str, values) -> SimulationResult:
    """A copy of ``result`` with column ``name`` replaced by ``values``."""
    data = result.values.copy()
    data[:, result.names.index(name)] = values
    return SimulationResult(result.time.copy(), list(result.names), data)
