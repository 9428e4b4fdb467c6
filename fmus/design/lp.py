"""The one LP routine of the offline design.

Linear programmes use ``scipy.optimize.linprog`` with HiGHS; every LP goes through
:func:`maximize_linear`, which normalises rows and rescales the variables so that small
sets (an mRPI set is ~1e-4 m wide) are solved with the same relative accuracy as large ones.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

_HIGHS_OPTIONS = {
    "primal_feasibility_tolerance": 1e-10,
    "dual_feasibility_tolerance": 1e-10,
}


def maximize_linear(
    objective: np.ndarray, H: np.ndarray, h: np.ndarray
) -> tuple[str, float, np.ndarray | None]:
    """Maximise ``objective @ z`` subject to ``H z <= h`` (one HiGHS LP).

    Parameters
    ----------
    objective : np.ndarray
        Cost vector, shape (n,).
    H, h : np.ndarray
        Constraint matrix (m, n) and right-hand side (m,).

    Returns
    -------
    status : str
        ``"optimal"``, ``"infeasible"`` or ``"unbounded"``.
    value : float
        The optimal value (``nan`` if infeasible, ``inf`` if unbounded).
    argmax : np.ndarray or None
        A maximiser, or None when there is none.

    Raises
    ------
    RuntimeError
        If HiGHS reports anything else (iteration limit, numerical trouble).
    """
    c = np.asarray(objective, dtype=float).ravel()
    H = np.asarray(H, dtype=float).reshape(-1, c.size)
    h = np.asarray(h, dtype=float).ravel()
    norms = np.linalg.norm(H, axis=1)
    nonzero = norms > 0.0
    if np.any(h[~nonzero] < 0.0):
        return "infeasible", float("nan"), None
    H_unit = H[nonzero] / norms[nonzero, None]
    h_unit = h[nonzero] / norms[nonzero]
    # z = scale * y keeps the right-hand side O(1); the tolerances are then relative.
    scale = float(np.max(np.abs(h_unit))) if h_unit.size else 1.0
    scale = scale if scale > 0.0 else 1.0
    result = linprog(
        -c,
        A_ub=H_unit if H_unit.size else None,
        b_ub=h_unit / scale if H_unit.size else None,
        bounds=[(None, None)] * c.size,
        method="highs",
        options=_HIGHS_OPTIONS,
    )
    if result.status == 0:
        z = scale * result.x
        return "optimal", float(c @ z), z
    if result.status == 2:
        return "infeasible", float("nan"), None
    if result.status == 3:
        return "unbounded", float("inf"), None
    raise RuntimeError(f"LP failed (HiGHS status {result.status}): {result.message}")
