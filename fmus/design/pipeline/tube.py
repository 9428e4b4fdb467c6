"""The tube for one disturbance bound: Φ_K, X̄, Ū, Ω and the compensated variant's sets.

:func:`tube_sets` is the part of the design that follows from W: the paper design runs it
for the one-step disturbance without delay, and once more for each configured loop delay
(:class:`DelayDesign`, with W and V sampled by :mod:`fmus.design.delay_sets`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import DesignConfig, DesignError
from ..delay_sets import DelayedSetsResult
from ..robot_sets import InputSetResult
from ..sets.invariant_sets import decoupled_zonotope_halfspaces, minimal_rpi_outer_approximation
from ..sets.polytope import Polytope
from .compensated import compensated_design, compensated_document
from .stages import (
    AXIS_GROUPS,
    tightened_input_set,
    tightened_speed_bounds,
    tightened_state_set,
    tightening_zonotope,
    tracking_set,
    verify_rpi,
)


@dataclass(frozen=True, eq=False)
class DelayDesign:
    """The design for one loop delay: its sampled W and V and the sets that follow.

    Attributes
    ----------
    delay : float
        The loop delay d [s].
    sampled : DelayedSetsResult
        W and V_d as sampled (:mod:`fmus.design.delay_sets`).
    tube : dict
        ``rpi, Phi, KPhi, Xbar, Ubar, rpi_margins, omega, compensated`` for that W.
    """

    delay: float
    sampled: DelayedSetsResult
    tube: dict

    @property
    def sets(self) -> dict[str, Polytope]:
        """V, W, Φ, X̄, Ū, Ω of this delay."""
        t = self.tube
        return {"V": self.sampled.V, "W": self.sampled.disturbance.W, "Phi": t["Phi"], "Xbar": t["Xbar"],
                "Ubar": t["Ubar"], "Omega": t["omega"].polytope}

    def document(self, speed_max: float) -> dict[str, Any]:
        """The entry of ``design.json``'s ``delay_designs`` for this delay (numpy arrays still to be made plain)."""
        t, w = self.tube, self.sampled.disturbance
        phi_hull = t["rpi"].zonotope.interval_hull_half_widths()
        return {
            "loop_delay": self.delay,
            "sets": {name: s.to_dict() for name, s in self.sets.items()},
            "compensated": compensated_document(t["compensated"]),
            "info": {"W_half_widths": w.half_widths, "W_raw_max": w.raw_max, "W_model_part": w.model_part,
                     "W_estimation_part": w.estimation_part, "W_worst_samples": w.worst_samples,
                     "W_max_torque": w.max_torque, "V_half_widths": self.sampled.V_half_widths,
                     "Phi_half_widths": phi_hull, "KPhi_half_widths": t["KPhi"].interval_hull_half_widths(),
                     "Xbar_speed_bounds": tightened_speed_bounds(speed_max, t["tightening"]),
                     "Ubar_inner_box": t["Ubar"].largest_inner_box_half_widths(np.ones(2), center=np.zeros(2)),
                     "mRPI": {"s": t["rpi"].s, "alpha": t["rpi"].alpha, "rpi_worst_margin": t["rpi_margins"]},
                     "samples": {"W": w.n_samples, "W_skipped": w.n_skipped}},
        }


def tightening_error_box(c: DesignConfig, V_half_widths: np.ndarray | None) -> np.ndarray | None:
    """V's half-widths if X̄ is tightened by them (``c.guarantee == "true_state"``), else None.

    Raises
    ------
    DesignError
        If the true-state guarantee is asked for without V.
    """
    if c.guarantee != "true_state":
        return None
    if V_half_widths is None:
        raise DesignError("the true-state guarantee ([sets] guarantee = \"true_state\") tightens X by Phi + V: "
                          "V is needed")
    return np.asarray(V_half_widths, dtype=float)


def tube_sets(c: DesignConfig, A: np.ndarray, B: np.ndarray, K: np.ndarray, X: Polytope,
               U_res: InputSetResult, W_half_widths: np.ndarray, M_x: np.ndarray, M_u: np.ndarray,
               centre: np.ndarray, compensated_gains: tuple | None = None,
               V_half_widths: np.ndarray | None = None) -> dict[str, Any]:
    """Φ_K, X̄, Ū, Ω and the compensated variant's sets for the disturbance box ``W_half_widths``.

    :func:`paper_tube`, then :func:`~fmus.design.pipeline.compensated.compensated_design` (the two
    do not depend on each other; :func:`fmus.design.pipeline.run.run_design` runs them apart).

    Parameters
    ----------
    c : DesignConfig
        The configuration (ε, λ, the compensated variant's settings).
    A, B, K : np.ndarray
        The double integrators and the tube gain (u = K x).
    X : Polytope
        The state set.
    U_res : InputSetResult
        The input set and its inner box.
    W_half_widths : np.ndarray
        The disturbance box.
    M_x, M_u : np.ndarray
        Steady-state parametrisation.
    centre : np.ndarray
        Centre of Ω's λ-contraction.
    compensated_gains : tuple, optional
        The compensated variant's K, K_Ω, P (default: computed here).
    V_half_widths : np.ndarray, optional
        V's half-widths, the tightening's when ``c.guarantee`` is ``"true_state"``: X̄ = X ⊖ (Φ ⊕ V).

    Returns
    -------
    dict
        ``rpi, Phi, KPhi, Xbar, Ubar, rpi_margins, omega, compensated``.

    Raises
    ------
    DesignError
        If a set is empty or the RPI computation fails.
    """
    tube = paper_tube(c, A, B, K, X, U_res, W_half_widths, M_x, M_u, centre, V_half_widths)
    tube["compensated"] = compensated_design(A, B, c.compensated, X, U_res.U, W_half_widths,
                                             U_res.inner_box_half_widths, M_x, M_u, c.lam, c.epsilon, centre,
                                             compensated_gains, tightening_error_box(c, V_half_widths))
    return tube


def paper_tube(c: DesignConfig, A: np.ndarray, B: np.ndarray, K: np.ndarray, X: Polytope,
               U_res: InputSetResult, W_half_widths: np.ndarray, M_x: np.ndarray, M_u: np.ndarray,
               centre: np.ndarray, V_half_widths: np.ndarray | None = None) -> dict[str, Any]:
    """Φ_K, X̄, Ū (:func:`phi_sets`) and Ω of the paper's RMPC-T for the disturbance box ``W_half_widths``.

    The parameters are those of :func:`tube_sets`.

    Returns
    -------
    dict
        ``rpi, Phi, KPhi, Xbar, Ubar, rpi_margins, omega``.

    Raises
    ------
    DesignError
        If a set is empty or the RPI computation fails.
    """
    sets = phi_sets(c, A, B, K, X, U_res, W_half_widths, V_half_widths)
    return {**sets, "omega": tracking_set(A, B, K, M_x, M_u, sets["Xbar"], sets["Ubar"], c.lam, centre)}


def phi_sets(c: DesignConfig, A: np.ndarray, B: np.ndarray, K: np.ndarray, X: Polytope,
             U_res: InputSetResult, W_half_widths: np.ndarray,
             V_half_widths: np.ndarray | None = None) -> dict[str, Any]:
    """Φ_K, K Φ_K, X̄, Ū = U ⊖ K Φ_K and Φ_K's RPI check, for the disturbance box ``W_half_widths``.

    X̄ = X ⊖ (Φ_K ⊕ V) for ``c.guarantee == "true_state"`` (``V_half_widths`` needed), else X ⊖ Φ_K.

    The parameters are those of :func:`tube_sets`.

    Returns
    -------
    dict
        ``rpi, Phi, KPhi, Xbar, Ubar, rpi_margins`` and ``tightening`` (what X̄ is X less: Φ_K or Φ_K ⊕ V).

    Raises
    ------
    DesignError
        If a set is empty or the RPI computation fails.
    """
    A_K = A + B @ K
    try:
        rpi = minimal_rpi_outer_approximation(A_K, W_half_widths, c.epsilon)
        Phi = decoupled_zonotope_halfspaces(rpi.zonotope, AXIS_GROUPS)
    except ValueError as exc:
        raise DesignError(f"Phi_K: {exc}") from None
    KPhi = rpi.zonotope.linear_map(K)
    V_tightening = tightening_error_box(c, V_half_widths)
    Xbar = tightened_state_set(X, rpi.zonotope, V_tightening)
    Ubar = tightened_input_set(U_res.U, KPhi, U_res.inner_box_half_widths)
    rpi_margins = verify_rpi(A_K, W_half_widths, Phi, rpi.zonotope)
    return {"rpi": rpi, "Phi": Phi, "KPhi": KPhi, "Xbar": Xbar, "Ubar": Ubar, "rpi_margins": rpi_margins,
            "tightening": tightening_zonotope(rpi.zonotope, V_tightening)}
