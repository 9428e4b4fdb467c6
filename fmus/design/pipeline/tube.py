"""The tube for one disturbance bound: Φ_K, X̄, Ū (:func:`phi_sets`) and the design of a loop delay.

:func:`phi_sets` is the part of the design that follows from W (and V, for the true-state
tightening): :mod:`.steps` runs it for the one-step disturbance without delay, and once more
for each configured loop delay (:class:`DelayDesign`, with W and V sampled by
:mod:`fmus.design.delay_sets`), then Ω and the compensated variant's sets beside it.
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
from .compensated import compensated_document
from .stages import (
    AXIS_GROUPS,
    tightened_input_set,
    tightened_speed_bounds,
    tightened_state_set,
    tightening_zonotope,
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


def phi_sets(c: DesignConfig, A: np.ndarray, B: np.ndarray, K: np.ndarray, X: Polytope,
             U_res: InputSetResult, W_half_widths: np.ndarray,
             V_half_widths: np.ndarray | None = None) -> dict[str, Any]:
    """Φ_K, K Φ_K, X̄, Ū = U ⊖ K Φ_K and Φ_K's RPI check, for the disturbance box ``W_half_widths``.

    X̄ = X ⊖ (Φ_K ⊕ V) for ``c.guarantee == "true_state"`` (``V_half_widths`` needed), else X ⊖ Φ_K.

    Parameters
    ----------
    c : DesignConfig
        The configuration (ε, the guarantee).
    A, B, K : np.ndarray
        The double integrators and the tube gain (u = K x).
    X : Polytope
        The state set.
    U_res : InputSetResult
        The input set and its inner box.
    W_half_widths : np.ndarray
        The disturbance box.
    V_half_widths : np.ndarray, optional
        The estimation error's box (needed for ``c.guarantee == "true_state"``).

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
