"""Tube-based robust MPC for tracking (RMPC-T, RMPC, RMPC-T+DC): one warm-started DAQP solve per step.

:class:`TubeMpcController` solves the condensed QP of :mod:`.condensed_qp` once per control
step. See docs/architecture.md, section 'One step of the loop' (the controller in the loop)
and section 'Errors and statuses' (the QP statuses and fallbacks).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..design_data import ControllerDesign
from .condensed_qp import NTHETA, NU, NX, CondensedTubeMpc
from .disturbance import DisturbanceEstimate

#: :attr:`MpcStep.status` (and the controller FMUs' ``qp_status``) of a solved QP.
STATUS_OPTIMAL = 1
#: The QP failed; the shifted previous plan was applied.
STATUS_FALLBACK_SHIFTED = -1
#: The QP failed before any plan existed; ``u = K (x_hat - [r(0); 0])`` was applied.
STATUS_FALLBACK_LQR = -2

#: DAQP's exit flag of a solved QP (2, "soft optimal", and the negative flags count as failures).
DAQP_OPTIMAL = 1


@dataclass
class MpcStep:
    """Result of one control step (vectors as tuples of floats).

    Attributes
    ----------
    u : tuple of float
        Applied virtual input u* (2,).
    x_bar0 : tuple of float
        Nominal initial state x*(0) (4,).
    u_bar0 : tuple of float
        Nominal first input u*(0) (2,).
    theta0 : tuple of float
        First artificial reference theta*(0) (2,).
    status : int
        :data:`STATUS_OPTIMAL`, or the fallback used (:data:`STATUS_FALLBACK_SHIFTED`,
        :data:`STATUS_FALLBACK_LQR`).
    solver_exitflag : int
        DAQP's exit flag (:data:`DAQP_OPTIMAL` if solved).
    iterations : int
        DAQP's active-set iterations.
    solve_time : float
        Seconds spent in the QP solver call.
    cost : float
        Optimal cost including the constant term (nan on fallback).
    disturbance : tuple of float
        The disturbance estimate d̂ subtracted from ``u`` (zeros for the paper's controllers
        and on a fallback).
    """

    u: tuple[float, ...]
    x_bar0: tuple[float, ...]
    u_bar0: tuple[float, ...]
    theta0: tuple[float, ...]
    status: int
    solver_exitflag: int
    iterations: int
    solve_time: float
    cost: float
    disturbance: tuple[float, ...] = (0.0, 0.0)


class TubeMpcController:
    """Run-time RMPC-T / RMPC: one warm-started DAQP solve per :meth:`make_step`.

    The control is ``u = u(0) + K (x_hat - x(0))`` (paper eq. 4). Only ``f = G p`` and the
    tube rows of the right-hand side change between steps, so the QP is set up once in DAQP
    (a dense dual active-set solver) and warm-started from the previous working set. If a
    solve fails, the shifted previous plan is applied (``x(0) = A x_prev(0) + B u_prev(0)``,
    ``u(0) = u_prev(1)``; admissible by the tube theory while the disturbance stays in W),
    or, before any plan exists, ``u = K (x_hat - [r(0); 0])``; every fallback is counted in
    :attr:`fallback_count`.

    A solve is a function of the QP data and of the working set it starts from (DAQP's
    ``sense`` flags), so the controller keeps that working set itself (the constraints with
    a non-zero multiplier after the last successful solve, none after a failure).
    :meth:`get_state` / :meth:`set_state` save and restore the whole dynamic state; a
    restored controller continues bit for bit as the saved one would have.

    With a design of the compensated variant (``design.disturbance_bound`` set,
    :func:`~fmus.runtime.design_data.compensated`) the control is
    ``u = u(0) + K (x_hat - x(0)) - d`` with the bounded disturbance estimate ``d``
    (:mod:`.disturbance`); a fallback step applies no estimate.

    Parameters
    ----------
    design : ControllerDesign
        Offline design.
    preview : bool
        RMPC-T (True) or RMPC (False).
    feedforward : bool
        RMPC-T stage feedforward of the previewed velocity and acceleration.
    primal_tol : float
        DAQP primal feasibility tolerance.
    """

    def __init__(self, design: ControllerDesign, preview: bool, feedforward: bool = True,
                 primal_tol: float = 1e-12) -> None:
        import daqp  # imported here: the FMU builder instantiates slaves without solving

        self.qp = CondensedTubeMpc(design, preview, feedforward)
        self.design = design
        self.K = design.K
        self._K_rows = tuple(tuple(row) for row in np.asarray(design.K, dtype=float).tolist())
        self._model = daqp.Model()
        self._blower = np.full(self.qp.A_c.shape[0], -1e30)
        self._ready = False
        self._primal_tol = primal_tol
        self._previous: tuple[np.ndarray, np.ndarray] | None = None  # (x(0), u(0..N-1))
        self._sense = np.zeros(self.qp.A_c.shape[0], dtype=np.intc)  # DAQP working set (warm start)
        self.fallback_count = 0
        self.disturbance = None if design.disturbance_bound is None else \
            DisturbanceEstimate(design.A, design.B, design.disturbance_bound)

    def _setup(self, f: np.ndarray, b: np.ndarray) -> None:
        self._model.setup(self.qp.H, f, self.qp.A_c, b, self._blower, sense=self._sense.copy())
        settings = self._model.settings
        settings.update(primal_tol=self._primal_tol, iter_limit=2000)
        self._model.settings = settings
        self._ready = True

    @property
    def feedforward(self) -> bool:
        """Whether the stage targets use the previewed velocity/acceleration."""
        return self.qp.feedforward

    def get_state(self) -> dict:
        """The dynamic state, as JSON types.

        Returns
        -------
        dict
            ``previous`` (the last plan ``[x(0), u(0..N-1)]`` or None), ``active_set`` (the
            working set's row indices), ``solved`` (whether DAQP holds a set-up problem) and
            ``fallback_count``; for the compensated variant also ``disturbance`` (the last
            step's estimated state and input).
        """
        previous = None
        if self._previous is not None:
            previous = [self._previous[0].tolist(), self._previous[1].tolist()]
        state = {"previous": previous, "active_set": np.flatnonzero(self._sense).tolist(),
                 "solved": self._ready, "fallback_count": int(self.fallback_count)}
        if self.disturbance is not None:
            state["disturbance"] = self.disturbance.get_state()
        return state

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s output; DAQP is set up afresh at the next step.

        Parameters
        ----------
        state : dict
            A state of a controller of the same design and variant.

        Raises
        ------
        ValueError
            If the stored working set names rows this QP does not have.
        """
        previous = state["previous"]
        if previous is None:
            self._previous = None
        else:
            self._previous = (np.array(previous[0], dtype=float),
                              np.array(previous[1], dtype=float).reshape(-1, NU))
        sense = np.zeros(self.qp.A_c.shape[0], dtype=np.intc)
        active = np.asarray(state["active_set"], dtype=int)
        if active.size and (active.min() < 0 or active.max() >= sense.size):
            raise ValueError("the stored working set does not fit this QP")
        sense[active] = 1
        self._sense = sense
        self.fallback_count = int(state["fallback_count"])
        if self.disturbance is not None:
            self.disturbance.set_state(state["disturbance"])
        # a solve depends only on the data and the working set it starts from, so a fresh
        # setup with the stored working set continues exactly as the saved controller would
        self._ready = False

    def make_step(self, x_hat: Sequence[float], preview: np.ndarray) -> MpcStep:
        """Solve the QP and return the control.

        Parameters
        ----------
        x_hat : sequence of float
            Estimated state ``(x, y, vx, vy)``.
        preview : np.ndarray
            Reference preview, shape ``(6, N+1)``, rows x, y, vx, vy, ax, ay.

        Returns
        -------
        MpcStep
            The applied control, the plan's first moves and the solver's figures; ``status``
            says whether the QP was solved or which fallback was used.
        """
        qp = self.qp
        x_hat = np.asarray(x_hat, dtype=float)
        p = qp.preview_vector(preview)
        f = qp.G @ p
        b = qp.upper_bounds(x_hat)
        start = time.perf_counter()
        if not self._ready:
            self._setup(f, b)
        else:
            self._model.update(f=f, bupper=b, sense=self._sense.copy())
        z, _, exitflag, info = self._model.solve()
        elapsed = time.perf_counter() - start
        iterations = int(info.get("iterations", 0))
        cost = float("nan")
        if exitflag == DAQP_OPTIMAL:
            z = np.array(z, dtype=float)  # the plan outlives the solver's buffers
            cost = qp.cost(z, p, f)  # not finite if any entry of z is not
        disturbance = self.disturbance
        if math.isfinite(cost):
            N = qp.horizon
            self._previous = (z[:NX], z[NX:NX + NU * N].reshape(N, NU))
            self._sense = (info["lam"] != 0).astype(np.intc)
            zl = z.tolist()
            x0, u0 = zl[:NX], zl[NX:NX + NU]
            theta0 = zl[NX + NU * N:NX + NU * N + NTHETA]
            dx = [a - c for a, c in zip(x_hat.tolist(), x0)]
            u = tuple(u0[i] + sum(k * d for k, d in zip(row, dx)) for i, row in enumerate(self._K_rows))
            if disturbance is None:
                return MpcStep(u, tuple(x0), tuple(u0), tuple(theta0), STATUS_OPTIMAL, int(exitflag),
                               iterations, elapsed, cost)
            d_hat = disturbance.estimate(x_hat)
            u = tuple(ui - di for ui, di in zip(u, d_hat))
            disturbance.record(x_hat, u)
            return MpcStep(u, tuple(x0), tuple(u0), tuple(theta0), STATUS_OPTIMAL, int(exitflag),
                           iterations, elapsed, cost, d_hat)
        self.fallback_count += 1
        if disturbance is not None:
            disturbance.reset()
        self._ready = False  # re-setup next time: the active set of a failed solve is no warm start
        self._sense = np.zeros_like(self._sense)
        reference = np.asarray(preview, dtype=float)[:2, 0]
        if self._previous is not None:
            x_prev, u_prev = self._previous
            x0 = self.design.A @ x_prev + self.design.B @ u_prev[0]
            u_next = np.vstack([u_prev[1:], u_prev[-1:]])
            self._previous = (x0, u_next)
            u = u_next[0] + self.K @ (x_hat - x0)
            return MpcStep(tuple(u.tolist()), tuple(x0.tolist()), tuple(u_next[0].tolist()),
                           tuple(reference.tolist()), STATUS_FALLBACK_SHIFTED, int(exitflag),
                           iterations, elapsed, float("nan"))
        x_s = np.concatenate([reference, np.zeros(2)])
        u = self.K @ (x_hat - x_s)
        return MpcStep(tuple(u.tolist()), tuple(x_s.tolist()), (0.0, 0.0), tuple(reference.tolist()),
                       STATUS_FALLBACK_LQR, int(exitflag), iterations, elapsed, float("nan"))
