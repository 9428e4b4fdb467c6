"""The condensed QP of RMPC-T and RMPC: dense matrices built once from the design.

See docs/architecture.md, section 'One step of the loop'; the cvxpy statement of the same
problem is :func:`fmus.design.mpc_problem.tube_mpc_problem`.
"""

from __future__ import annotations

import numpy as np

from ..design_data import ControllerDesign

NX, NU, NTHETA = 4, 2, 2
PREVIEW_ROWS = 6  # x, y, vx, vy, ax, ay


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
        #: b(x_hat) = b_c - E_x_hat x_hat: only the tube rows (the first, Phi's) depend on x_hat
        self.E_x_hat = np.zeros((self.A_c.shape[0], NX))
        self.E_x_hat[:H_phi.shape[0]] = H_phi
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
        return self.b_c - self.E_x_hat.dot(x_hat)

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
