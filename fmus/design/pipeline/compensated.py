"""The design of the disturbance-compensated RMPC-T (``RmpcTDC``), beyond the paper.

The paper's RMPC-T (:mod:`.run`) builds the terminal set Ω for the ancillary gain K, so
a stiffer K (a tighter tube) makes Ω bind harder; and it lets the whole one-step
disturbance w through to the tube. This variant changes both, with every guarantee kept:

- **A terminal gain of its own.** Ω is the invariant set for tracking of
  u = K_Ω (x − x_s(θ)), with K_Ω = −dlqr(A, B, Q_Ω, R_Ω) (or a given stabilising gain), and
  the terminal weight P is K_Ω's cost-to-go under the stage weights (Q, R):
  (A + BK_Ω)ᵀ P (A + BK_Ω) − P + Q + K_Ωᵀ R K_Ω = 0. Recursive feasibility holds for any
  stabilising K_Ω (the terminal ingredients only need an admissible invariant set and a
  cost decrease along it), so the tube gain K can be much stiffer (Q_pos 1e7).
- **A bounded disturbance estimate.** The controller applies
  u = ū + K(x̂ − x̄) − d̂ with d̂(k) = sat_D̄(B⁺ (x̂(k) − A x̂(k−1) − B u(k−1))), the
  previous step's realised disturbance seen as an input, clipped to the box |d̂_i| ≤ D̄_i.
  The error e = x̂ − x̄ then obeys e⁺ = (A + BK) e + (w − B d̂) with w ∈ W and d̂ ∈ D̄, so the
  tube is built for W ⊕ B·D̄ (bounded here by its interval hull, a box: rigorous and
  slightly larger), and the input tightening is Ū = U ⊖ (KΦ ⊕ D̄). Nothing is assumed about
  how w changes from step to step.

X, V, U and W are the paper design's (the plant, the estimator and the limits are the
same); :func:`compensated_design` computes K, K_Ω, P, Φ, X̄, Ū and Ω and checks them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ...runtime.design_data import COMPENSATED_SETS
from ..config import CompensatedConfig, DesignError
from ..sets.invariant_sets import RpiResult, decoupled_zonotope_halfspaces, minimal_rpi_outer_approximation
from ..sets.polytope import Polytope
from ..sets.tracking_set import TrackingSetResult
from ..sets.zonotope import Zonotope
from .stages import (
    AXIS_GROUPS,
    decoupled_lqr_gain,
    spectral_radius,
    tightened_input_set,
    tightened_state_set,
    tracking_set,
    verify_rpi,
)


@dataclass(frozen=True, eq=False)
class CompensatedDesign:
    """The variant's gains, weights and sets.

    Attributes
    ----------
    K, K_Omega : np.ndarray
        The tube gain and the terminal gain (2, 4), u = K x.
    Q, R, P, T : np.ndarray
        Stage, terminal and offset weights; P is K_Ω's cost-to-go.
    disturbance_bound : np.ndarray
        D̄ (2,) [m/s²], the box of the disturbance estimate.
    W_compensated : np.ndarray
        Half-widths (4,) of the box that bounds W ⊕ B·D̄.
    Phi, Xbar, Ubar, Omega : Polytope
        The tube, the tightened sets and the terminal set for tracking.
    rpi : RpiResult
        Φ's outer approximation.
    omega : TrackingSetResult
        Ω's iteration.
    info : dict
        Figures for the design summary and ``design.json``.
    """

    K: np.ndarray
    K_Omega: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    T: np.ndarray
    disturbance_bound: np.ndarray
    W_compensated: np.ndarray
    Phi: Polytope
    Xbar: Polytope
    Ubar: Polytope
    Omega: Polytope
    rpi: RpiResult
    omega: TrackingSetResult
    info: dict

    @property
    def sets(self) -> dict[str, Polytope]:
        """The variant's own sets by their design-file names."""
        return {name: getattr(self, name) for name in COMPENSATED_SETS}


def terminal_and_tube_gains(A: np.ndarray, B: np.ndarray,
                            c: CompensatedConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tube gain K, the terminal gain K_Ω and P, K_Ω's cost-to-go.

    Parameters
    ----------
    A, B : np.ndarray
        The double integrators.
    c : CompensatedConfig
        K from its stage weights Q, R; K_Ω given, or from Q_Omega, R_Omega.

    Returns
    -------
    K, K_Omega, P : np.ndarray

    Raises
    ------
    DesignError
        If K_Ω does not stabilise A + B K_Ω (naming ``compensated.K_Omega``).
    """
    import control  # on first use: it takes seconds to import (see :mod:`.stages`)

    Q, R = np.diag(c.Q), np.diag(c.R)
    try:
        K, _ = decoupled_lqr_gain(A, B, c.Q, c.R)
    except DesignError as exc:
        raise DesignError(f"compensated (weights compensated.Q/R): {exc}") from None
    if c.K_Omega is None:
        K_Omega = -np.asarray(control.dlqr(A, B, np.diag(c.Q_Omega), np.diag(c.R_Omega))[0], dtype=float)
    else:
        kp, kd = c.K_Omega
        K_Omega = np.array([[kp, 0.0, kd, 0.0], [0.0, kp, 0.0, kd]])
    rho = spectral_radius(A + B @ K_Omega)
    if rho >= 1.0:
        raise DesignError(f"configuration key 'compensated.K_Omega' = {list(c.K_Omega or ())}: A + B K_Omega is "
                          f"not Schur stable (spectral radius {rho:.6g}), so no terminal set Omega exists for it; "
                          "give a stabilising gain (kp < 0, kd < 0) or leave it empty for dlqr(Q_Omega, R_Omega)")
    A_Omega = A + B @ K_Omega
    stage = Q + K_Omega.T @ R @ K_Omega
    P = np.asarray(control.dlyap(A_Omega.T, 0.5 * (stage + stage.T)), dtype=float)
    return K, K_Omega, 0.5 * (P + P.T)


def compensated_design(A: np.ndarray, B: np.ndarray, c: CompensatedConfig, X: Polytope, U: Polytope,
                       W_half_widths: np.ndarray, U_box: np.ndarray, M_x: np.ndarray, M_u: np.ndarray,
                       lam: float, epsilon: float, centre: np.ndarray,
                       gains: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                       V_half_widths: np.ndarray | None = None) -> CompensatedDesign:
    """K, K_Ω, P and the sets Φ (for W ⊕ B·D̄), X̄, Ū = U ⊖ (KΦ ⊕ D̄) and Ω (for K_Ω), checked.

    Parameters
    ----------
    A, B : np.ndarray
        The double integrators.
    c : CompensatedConfig
        The variant's weights, terminal gain and D̄.
    X, U : Polytope
        The paper design's state and input sets.
    W_half_widths : np.ndarray
        Half-widths of the paper design's box W.
    U_box : np.ndarray
        Half-widths of U's largest inner box (for messages).
    M_x, M_u : np.ndarray
        Steady-state parametrisation.
    lam, epsilon : float
        Ω's contraction and Φ's approximation accuracy (the paper design's).
    centre : np.ndarray
        Workspace centre about which Ω's λ-contraction is taken.
    gains : (np.ndarray, np.ndarray, np.ndarray), optional
        K, K_Ω and P as :func:`terminal_and_tube_gains` computes them (default: computed here).
    V_half_widths : np.ndarray, optional
        V's half-widths: X̄ = X ⊖ (Φ ⊕ V), the true state in X (default: X ⊖ Φ, the estimate in X).

    Returns
    -------
    CompensatedDesign

    Raises
    ------
    DesignError
        Naming the configuration key and the set when a set is empty or a check fails.
    """
    K, K_Omega, P = terminal_and_tube_gains(A, B, c) if gains is None else gains
    D = np.asarray(c.disturbance_bound, dtype=float)
    W_dc = np.asarray(W_half_widths, dtype=float) + np.abs(B) @ D  # interval hull of W ⊕ B·D̄
    A_K = A + B @ K
    try:
        rpi = minimal_rpi_outer_approximation(A_K, W_dc, epsilon)
        Phi = decoupled_zonotope_halfspaces(rpi.zonotope, AXIS_GROUPS)
    except ValueError as exc:
        raise DesignError(f"compensated (weights compensated.Q/R, bound compensated.disturbance_bound): "
                          f"Phi, the tube for W + B D: {exc}") from None
    KPhi = rpi.zonotope.linear_map(K)
    KPhi_D = Zonotope(KPhi.center, np.hstack([KPhi.generators, np.diag(D)]))  # K Φ ⊕ D̄
    hint = "lower compensated.Q (a softer K) or compensated.disturbance_bound"
    try:
        Xbar = tightened_state_set(X, rpi.zonotope, V_half_widths)
        Ubar = tightened_input_set(U, KPhi_D, U_box)
    except DesignError as exc:
        message = str(exc).replace("U - K Phi_K", "U - (K Phi + D)").replace("K Phi_K", "K Phi + D")
        message = message.replace("Phi_K", "Phi")
        message = message.split("; W is too large")[0]  # here the variant's own weights and bound decide
        raise DesignError(f"compensated (weights compensated.Q/R, bound compensated.disturbance_bound): {message}; "
                          f"{hint}") from None
    try:
        margins = verify_rpi(A_K, W_dc, Phi, rpi.zonotope)
    except DesignError as exc:
        detail = str(exc).replace("Phi_K", "Phi")
        raise DesignError(f"compensated (weights compensated.Q/R): {detail}; {hint}") from None
    try:
        omega = tracking_set(A, B, K_Omega, M_x, M_u, Xbar, Ubar, lam, centre)
    except DesignError as exc:
        raise DesignError(f"compensated (terminal gain compensated.K_Omega / Q_Omega, R_Omega): {exc}") from None
    hull = rpi.zonotope.interval_hull_half_widths()
    info = {
        "K": K, "K_Omega": K_Omega, "disturbance_bound": D, "W_compensated_half_widths": W_dc,
        "spectral_radius_A_BK": spectral_radius(A_K), "spectral_radius_A_BK_Omega": spectral_radius(A + B @ K_Omega),
        "mRPI": {"s": rpi.s, "alpha": rpi.alpha, "epsilon": rpi.epsilon, "rpi_worst_margin": margins},
        "Phi_half_widths": hull, "KPhi_plus_D_half_widths": KPhi_D.interval_hull_half_widths(),
        "Xbar_speed_bounds": [Xbar.support(np.eye(4)[2]), Xbar.support(np.eye(4)[3])],
        "Ubar_inner_box": Ubar.largest_inner_box_half_widths(np.ones(2), center=np.zeros(2)),
        "Omega": {"iterations": omega.iterations, "rows_before_pruning": omega.rows_before_pruning,
                  "rows_after_pruning": omega.polytope.n_rows},
        "rows": {"Phi": Phi.n_rows, "Xbar": Xbar.n_rows, "Ubar": Ubar.n_rows, "Omega": omega.polytope.n_rows},
    }
    return CompensatedDesign(K, K_Omega, np.diag(c.Q), np.diag(c.R), P, np.diag(c.T), D, W_dc,
                             Phi, Xbar, Ubar, omega.polytope, rpi, omega, info)


def compensated_document(design: CompensatedDesign) -> dict[str, Any]:
    """The variant's ``compensated`` entry of ``design.json`` (numpy arrays still to be made plain).

    Parameters
    ----------
    design : CompensatedDesign
        The variant's design.

    Returns
    -------
    dict
        ``K, K_Omega, Q, R, P, T, disturbance_bound, W_compensated, sets, info``.
    """
    return {"K": design.K, "K_Omega": design.K_Omega, "Q": design.Q, "R": design.R, "P": design.P,
            "T": design.T, "disturbance_bound": design.disturbance_bound, "W_compensated": design.W_compensated,
            "sets": {name: s.to_dict() for name, s in design.sets.items()}, "info": design.info}
