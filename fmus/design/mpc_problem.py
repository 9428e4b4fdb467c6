"""The MPC problems of RMPC-T and RMPC stated in cvxpy, as written in the paper (eq. 3).

This is the readable statement of what the run-time controller
(:mod:`fmus.runtime.control.tube_mpc`) solves in condensed form with DAQP; the tests and the
benchmark solve both and compare. Variables: the nominal trajectory ``x(0..N)``, inputs
``u(0..N-1)`` and artificial references ``theta`` (``N+1`` of them for RMPC-T, one for
RMPC); parameters: the estimated state ``x_hat`` and the preview. The problem is DPP, so
cvxpy compiles it once per instance.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..runtime.design_data import ControllerDesign


def _sqrt_psd(W: np.ndarray) -> np.ndarray:
    """``L`` with ``L' L = W`` for a symmetric positive semidefinite ``W``."""
    vals, vecs = np.linalg.eigh(0.5 * (W + W.T))
    return (vecs * np.sqrt(np.clip(vals, 0.0, None))).T


@dataclass
class TubeMpcProblem:
    """A cvxpy statement with its parameters and variables.

    Attributes
    ----------
    problem : cp.Problem
        The statement.
    x_hat, preview : cp.Parameter
        The estimated state (4,) and the preview (6, N+1).
    x, u, theta : list of cp.Variable
        Nominal states ``x(0..N)``, inputs ``u(0..N-1)`` and artificial references.
    """

    problem: cp.Problem
    x_hat: cp.Parameter
    preview: cp.Parameter
    x: list
    u: list
    theta: list

    def solve(self, x_hat: np.ndarray, preview: np.ndarray, **solver_options) -> dict:
        """Solve for an estimated state and a preview.

        Parameters
        ----------
        x_hat : np.ndarray
            Estimated state (4,).
        preview : np.ndarray
            Preview (6, N+1), rows x, y, vx, vy, ax, ay.
        **solver_options
            Passed to ``cp.Problem.solve``.

        Returns
        -------
        dict
            ``status`` (cvxpy's), ``cost`` and the first moves ``x_bar0``, ``u_bar0``,
            ``theta0`` (nan and None unless solved).
        """
        self.x_hat.value = np.asarray(x_hat, dtype=float)
        self.preview.value = np.asarray(preview, dtype=float)
        self.problem.solve(**solver_options)
        ok = self.problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
        return {
            "status": self.problem.status,
            "cost": float(self.problem.value) if ok else float("nan"),
            "x_bar0": np.array(self.x[0].value) if ok else None,
            "u_bar0": np.array(self.u[0].value) if ok else None,
            "theta0": np.array(self.theta[0].value) if ok else None,
        }


def tube_mpc_problem(design: ControllerDesign, preview: bool, feedforward: bool = True) -> TubeMpcProblem:
    """State the RMPC-T (``preview=True``) or RMPC problem of the paper's eq. (3) in cvxpy.

    Parameters
    ----------
    design : ControllerDesign
        Offline design (A, B, K, Q, R, P, T, sets, horizon).
    preview : bool
        RMPC-T (a theta per preview step, penalised against ``r(k+j)``) or RMPC (one theta
        penalised against ``r(k)``).
    feedforward : bool
        RMPC-T only: stage targets use the previewed velocity and acceleration.

    Returns
    -------
    TubeMpcProblem
        The statement, compiled at its first solve.
    """
    N = design.horizon
    feedforward = feedforward and preview
    sets = design.sets
    x_hat = cp.Parameter(4, name="x_hat")
    ref = cp.Parameter((6, N + 1), name="preview")
    x = [cp.Variable(4, name=f"x_bar{j}") for j in range(N + 1)]
    u = [cp.Variable(2, name=f"u_bar{j}") for j in range(N)]
    theta = [cp.Variable(2, name=f"theta{j}") for j in range(N + 1 if preview else 1)]
    th = (lambda j: theta[j]) if preview else (lambda j: theta[0])  # noqa: E731
    Lq, Lr, Lp, Lt = (_sqrt_psd(W) for W in (design.Q, design.R, design.P, design.T))

    cost = 0
    constraints = [sets["Phi"].H @ (x_hat - x[0]) <= sets["Phi"].h]
    for j in range(N):
        v_ff = ref[2:4, j] if feedforward else np.zeros(2)
        a_ff = ref[4:6, j] if feedforward else np.zeros(2)
        x_s = cp.hstack([th(j), v_ff]) if feedforward else design.M_x @ th(j)
        cost += cp.sum_squares(Lq @ (x[j] - x_s)) + cp.sum_squares(Lr @ (u[j] - a_ff))
        constraints += [x[j + 1] == design.A @ x[j] + design.B @ u[j],
                        sets["Xbar"].H @ x[j] <= sets["Xbar"].h,
                        sets["Ubar"].H @ u[j] <= sets["Ubar"].h]
    x_sN = cp.hstack([th(N), ref[2:4, N]]) if feedforward else design.M_x @ th(N)
    cost += cp.sum_squares(Lp @ (x[N] - x_sN))
    for j in range(len(theta)):
        cost += cp.sum_squares(Lt @ (theta[j] - ref[0:2, j]))
    constraints.append(sets["Omega"].H @ cp.hstack([x[N], th(N)]) <= sets["Omega"].h)
    return TubeMpcProblem(cp.Problem(cp.Minimize(cost), constraints), x_hat, ref, x, u, theta)
