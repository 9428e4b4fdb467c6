"""Tube-based robust MPC for tracking (RMPC-T and RMPC), condensed into one small dense QP per step.

:class:`CondensedTubeMpc` holds the QP's matrices, :class:`TubeMpcController` solves it with
DAQP once per control step. See docs/architecture.md, section 'One step of the loop' (the
controller in the loop) and section 'Errors and statuses' (the QP statuses and fallbacks).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .design_data import ControllerDesign

NX, NU, NTHETA = 4, 2, 2
PREVIEW_ROWS = 6  # x, y, vx, vy, ax, ay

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
    """Result of one control step (vectors as tuples of floats)."""

    u: tuple[float, ...]       # applied virtual input u* (2,)
    x_bar0: tuple[float, ...]  # nominal initial state x*(0) (4,)
    u_bar0: tuple[float, ...]  # nominal first input u*(0) (2,)
    theta0: tuple[float, ...]  # first artificial reference theta*(0) (2,)
    status: int            # STATUS_OPTIMAL, or STATUS_FALLBACK_SHIFTED / STATUS_FALLBACK_LQR
    solver_exitflag: int
    iterations: int
    solve_time: float      # seconds spent in the QP solver call
    cost: float            # optimal cost including the constant term (nan on fallback)


class CondensedTubeMpc:
    """Condensed QP matrices of RMPC-T (``preview=True``) or RMPC (``preview=False``).

    Both variants share Q, R, P, T, the sets and the horizon N. RMPC-T (the paper) has a
    sequence of artificial references ``theta(j), j = 0..N``, each penalised against the
    previewed reference ``r(k+j)`` with T; stage j is penalised against
    ``x_s(j) = [theta(j); v_ff(j)]`` and ``u_s(j) = a_ff(j)``, the feedforward ``v_ff, a_ff``
    being the previewed reference velocity and acceleration (``feedforward=True``) or zero.
    The terminal cost is ``|x(N) - [theta(N); v_ff(N)]|_P``; the terminal constraint stays
    steady-state based, ``(x(N), theta(N)) in Omega``, which recursive feasibility rests on.
    RMPC (Limon/Alvarado) has one ``theta`` for the whole horizon, penalised against ``r(k)``
    only, with stage targets ``[theta; 0]`` and ``u_s = 0``.

    Constraints (paper eq. 3): ``x_hat - x(0) in Phi``, ``x(j) in Xbar``, ``u(j) in Ubar``,
    ``(x(N), theta(N)) in Omega``, the nominal dynamics ``x(j+1) = A x(j) + B u(j)``
    eliminated. Decision vector ``z = [x(0), u(0..N-1), theta(...)]``; the cost is
    ``z'Hz/2 + (G p)'z + p'C p`` and the constraints ``A_c z <= b_c - E x_hat``, where ``p``
    (:meth:`preview_vector`) stacks the preview ``[r, v_r, a_r](j)``.

    Parameters
    ----------
    design : ControllerDesign
        Offline design (matrices, sets, horizon).
    preview : bool
        RMPC-T (a theta per preview step) or RMPC (one theta).
    feedforward : bool
        RMPC-T only: use the previewed reference velocity/acceleration as stage targets.
    """

    def __init__(self, design: ControllerDesign, preview: bool, feedforward: bool = True) -> None:
        self.preview = bool(preview)
        self.feedforward = bool(feedforward) and self.preview
        N = self.horizon = design.horizon
        A, B = design.A, design.B
        n_theta_blocks = N + 1 if self.preview else 1
        nz = NX + NU * N + NTHETA * n_theta_blocks
        n_preview = PREVIEW_ROWS * (N + 1)
        eye = np.eye(nz)
        S_x0 = eye[:NX]
        S_u = [eye[NX + NU * j: NX + NU * (j + 1)] for j in range(N)]
        theta0 = NX + NU * N
        S_theta = [eye[theta0 + NTHETA * (j if self.preview else 0): theta0 + NTHETA * ((j if self.preview else 0) + 1)]
                   for j in range(N + 1)]
        # nominal predictions x(j) = P_x[j] z
        P_x = [S_x0]
        for j in range(N):
            P_x.append(A @ P_x[-1] + B @ S_u[j])

        def pick(j, rows):  # rows of the preview vector p for step j
            F = np.zeros((len(rows), n_preview))
            for i, r in enumerate(rows):
                F[i, PREVIEW_ROWS * j + r] = 1.0
            return F

        M_x = design.M_x
        terms = []  # (E, F, W): residual E z - F p weighted by W
        for j in range(N):
            F_v = pick(j, [2, 3]) if self.feedforward else np.zeros((2, n_preview))
            F_x = np.vstack([np.zeros((2, n_preview)), F_v])
            terms.append((P_x[j] - M_x @ S_theta[j], F_x, design.Q))
            F_a = pick(j, [4, 5]) if self.feedforward else np.zeros((2, n_preview))
            terms.append((S_u[j], F_a, design.R))
        F_vN = pick(N, [2, 3]) if self.feedforward else np.zeros((2, n_preview))
        terms.append((P_x[N] - M_x @ S_theta[N], np.vstack([np.zeros((2, n_preview)), F_vN]), design.P))
        for j in range(n_theta_blocks):
            terms.append((S_theta[j], pick(j, [0, 1]), design.T))
        self.H = 2.0 * sum(E.T @ W @ E for E, _, W in terms)
        self.H = 0.5 * (self.H + self.H.T)
        self.G = -2.0 * sum(E.T @ W @ F for E, F, W in terms)
        self.C = sum(F.T @ W @ F for _, F, W in terms)  # constant term p' C p

        sets = design.sets
        rows, rhs = [], []
        H_phi, h_phi = sets["Phi"].H, sets["Phi"].h
        rows.append(-H_phi @ S_x0)
        rhs.append(h_phi)
        for j in range(N):
            rows.append(sets["Xbar"].H @ P_x[j])
            rhs.append(sets["Xbar"].h)
        for j in range(N):
            rows.append(sets["Ubar"].H @ S_u[j])
            rhs.append(sets["Ubar"].h)
        rows.append(sets["Omega"].H @ np.vstack([P_x[N], S_theta[N]]))
        rhs.append(sets["Omega"].h)
        self.A_c = np.vstack(rows)
        self.b_c = np.concatenate(rhs)
        self._E_x_hat = np.zeros((self.A_c.shape[0], NX))  # b(x_hat) = b_c - E x_hat: the tube rows
        self._E_x_hat[:H_phi.shape[0]] = H_phi
        self._half_H = 0.5 * self.H

    def preview_vector(self, preview: np.ndarray) -> np.ndarray:
        """Stack a ``(6, N+1)`` preview into the QP's parameter vector ``p``.

        Parameters
        ----------
        preview : np.ndarray
            Rows x, y, vx, vy, ax, ay of the reference at ``k, k+1, .., k+N``.

        Returns
        -------
        np.ndarray
            ``p``, shape ``(6 (N+1),)``, the six quantities of each step together.
        """
        return np.asarray(preview, dtype=float).T.reshape(-1)

    def linear_cost(self, p: np.ndarray) -> np.ndarray:
        """The linear term ``f = G p`` of the QP.

        Parameters
        ----------
        p : np.ndarray
            Preview vector (:meth:`preview_vector`).

        Returns
        -------
        np.ndarray
            ``f``, shape ``(nz,)``.
        """
        return self.G @ p

    def upper_bounds(self, x_hat: np.ndarray) -> np.ndarray:
        """Right-hand side ``b_c - E x_hat`` of ``A_c z <= b`` for the measured state.

        Parameters
        ----------
        x_hat : np.ndarray
            Estimated state ``(x, y, vx, vy)``.

        Returns
        -------
        np.ndarray
            ``b``, one entry per row of ``A_c``.
        """
        return self.b_c - self._E_x_hat.dot(x_hat)

    def cost(self, z: np.ndarray, p: np.ndarray, f: np.ndarray | None = None) -> float:
        """Value of the MPC cost (paper eq. 3) at decision ``z``.

        Parameters
        ----------
        z : np.ndarray
            Decision vector.
        p : np.ndarray
            Preview vector (:meth:`preview_vector`).
        f : np.ndarray, optional
            ``G p``, if already known.

        Returns
        -------
        float
            ``z'Hz/2 + f'z + p'C p`` (not finite if any entry of ``z`` is not).
        """
        if f is None:
            f = self.G @ p
        return float(z.dot(self._half_H.dot(z) + f) + p.dot(self.C.dot(p)))

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The parts of a decision vector.

        Parameters
        ----------
        z : np.ndarray
            Decision vector.

        Returns
        -------
        x0 : np.ndarray
            ``x(0)``, shape (4,).
        u : np.ndarray
            ``u(0..N-1)``, shape (N, 2).
        theta : np.ndarray
            The theta blocks, shape (N+1, 2) for RMPC-T, (1, 2) for RMPC.
        """
        N = self.horizon
        return z[:NX], z[NX:NX + NU * N].reshape(N, NU), z[NX + NU * N:].reshape(-1, NTHETA)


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
            ``fallback_count``.
        """
        previous = None
        if self._previous is not None:
            previous = [self._previous[0].tolist(), self._previous[1].tolist()]
        return {"previous": previous, "active_set": np.flatnonzero(self._sense).tolist(),
                "solved": self._ready, "fallback_count": int(self.fallback_count)}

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
        if math.isfinite(cost):
            N = qp.horizon
            self._previous = (z[:NX], z[NX:NX + NU * N].reshape(N, NU))
            self._sense = (info["lam"] != 0).astype(np.intc)
            zl = z.tolist()
            x0, u0 = zl[:NX], zl[NX:NX + NU]
            theta0 = zl[NX + NU * N:NX + NU * N + NTHETA]
            dx = [a - c for a, c in zip(x_hat.tolist(), x0)]
            u = tuple(u0[i] + sum(k * d for k, d in zip(row, dx)) for i, row in enumerate(self._K_rows))
            return MpcStep(u, tuple(x0), tuple(u0), tuple(theta0), STATUS_OPTIMAL, int(exitflag),
                           iterations, elapsed, cost)
        self.fallback_count += 1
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
