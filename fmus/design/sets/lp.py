"""The LP routines of the offline design.

Linear programmes are solved by HiGHS; every LP goes through :func:`maximize_linear`, which
normalises rows and rescales the variables so that small sets (an mRPI set is ~1e-4 m wide)
are solved with the same relative accuracy as large ones. :class:`WarmMaximizer` answers
many questions "is max c @ z > t" over one constraint set from a persistent, warm-started
solver, and as :func:`maximize_linear` would answer them (see there).

The design solves some 8000 small LPs, and ``scipy.optimize.linprog``'s own overhead per
call (input checks, sparse conversion, option validation) is three times the solve. So the
LP is handed to the HiGHS that SciPy ships (``scipy.optimize._highspy._core``) directly,
exactly as ``linprog(method="highs")`` hands it over: the same column-wise matrix, bounds
and options, a fresh solver per LP, and the same acceptance check of the solution; the
results are bit for bit those of ``linprog``. Where that private module is missing (another
SciPy release), :func:`maximize_linear` calls ``linprog`` itself.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import linprog

try:  # SciPy's own HiGHS build, the one linprog(method="highs") runs
    from scipy.optimize._highspy import _core as _highs
    from scipy.optimize._highspy._core import simplex_constants as _simplex
except ImportError:  # pragma: no cover - another SciPy layout: linprog itself
    _highs = None

_HIGHS_OPTIONS = {
    "primal_feasibility_tolerance": 1e-10,
    "dual_feasibility_tolerance": 1e-10,
}
#: linprog's acceptance tolerance of a solution's constraint residual (``_check_result``).
_RESIDUAL_TOL = float(np.sqrt(1e-9) * 10)


def _direct_options():
    """The HiGHS options ``linprog(method="highs", options=_HIGHS_OPTIONS)`` passes, built once."""
    options = _highs.HighsOptions()
    options.presolve = "on"
    options.highs_debug_level = _highs.HighsDebugLevel.kHighsDebugLevelNone
    options.log_to_console = False
    options.output_flag = False
    options.simplex_strategy = _simplex.SimplexStrategy.kSimplexStrategyDual
    for key, value in _HIGHS_OPTIONS.items():
        setattr(options, key, value)
    return options


_OPTIONS = _direct_options() if _highs is not None else None
_solved = False  # whether this process has run HiGHS (see solver_has_run)


def solver_has_run() -> bool:
    """Whether this process has run an LP (HiGHS may then hold threads; :mod:`fmus.design.pipeline.parallel` asks)."""
    return _solved
if _highs is not None:  # the warm-started solver's: the same, without a presolve (which would lose the basis)
    _WARM_OPTIONS = _direct_options()
    _WARM_OPTIONS.presolve = "off"


def _solve_direct(cost: np.ndarray, H: np.ndarray, b: np.ndarray) -> tuple[str, np.ndarray | None, str]:
    """``min cost @ y  s.t.  H y <= b`` (y free) by HiGHS, as ``linprog`` would pass it.

    Returns the status (``"optimal"``, ``"infeasible"``, ``"unbounded"`` or ``"failed"``),
    the minimiser (or None) and HiGHS's model status for a message.
    """
    global _solved
    _solved = True
    n, m = cost.size, b.size
    columns, rows = np.nonzero(H.T)  # scipy's csc_array of the dense matrix: explicit zeros dropped
    lp = _highs.HighsLp()
    lp.num_col_ = n
    lp.num_row_ = m
    lp.a_matrix_.num_col_ = n
    lp.a_matrix_.num_row_ = m
    lp.a_matrix_.format_ = _highs.MatrixFormat.kColwise
    lp.col_cost_ = cost
    lp.col_lower_ = np.full(n, -_highs.kHighsInf)
    lp.col_upper_ = np.full(n, _highs.kHighsInf)
    lp.row_lower_ = np.full(m, -_highs.kHighsInf)
    lp.row_upper_ = b
    lp.a_matrix_.start_ = np.concatenate([[0], np.cumsum(np.bincount(columns, minlength=n))]).astype(np.int32)
    lp.a_matrix_.index_ = rows.astype(np.int32)
    lp.a_matrix_.value_ = H.T[columns, rows]
    solver = _highs._Highs()
    if (solver.passOptions(_OPTIONS) == _highs.HighsStatus.kError
            or solver.passModel(lp) == _highs.HighsStatus.kError
            or solver.run() == _highs.HighsStatus.kError):
        return "failed", None, solver.modelStatusToString(solver.getModelStatus())
    status = solver.getModelStatus()
    if status == _highs.HighsModelStatus.kOptimal:
        solution = solver.getSolution()
        y = np.array(solution.col_value)
        slack = b - np.array(solution.row_value)
        if np.isnan(y).any() or np.isnan(slack).any() or (slack < -_RESIDUAL_TOL).any():
            return "failed", None, "the solution does not satisfy the constraints"
        return "optimal", y, ""
    if status == _highs.HighsModelStatus.kInfeasible:
        return "infeasible", None, ""
    if status == _highs.HighsModelStatus.kUnbounded:
        return "unbounded", None, ""
    return "failed", None, solver.modelStatusToString(status)


def _solve_linprog(cost: np.ndarray, H: np.ndarray, b: np.ndarray) -> tuple[str, np.ndarray | None, str]:
    """:func:`_solve_direct` through ``scipy.optimize.linprog``."""
    global _solved
    _solved = True
    result = linprog(cost, A_ub=H if H.size else None, b_ub=b if H.size else None,
                     bounds=[(None, None)] * cost.size, method="highs", options=_HIGHS_OPTIONS)
    status = {0: "optimal", 2: "infeasible", 3: "unbounded"}.get(result.status, "failed")
    message = "" if status != "failed" else f"HiGHS status {result.status}: {result.message}"
    return status, (result.x if status == "optimal" else None), message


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
    solve = _solve_direct if _highs is not None and H_unit.size else _solve_linprog
    status, y, message = solve(-c, H_unit, h_unit / scale)
    if status == "optimal":
        z = scale * y
        return "optimal", float(c @ z), z
    if status == "infeasible":
        return "infeasible", float("nan"), None
    if status == "unbounded":
        return "unbounded", float("inf"), None
    raise RuntimeError(f"LP failed ({message})")


#: A warm-started value this close to the threshold (relative to max(1, |threshold|)) is
#: decided again by :func:`maximize_linear`: far beyond the solvers' tolerances (1e-10,
#: relative), so both solves agree on every other decision.
DECISION_GUARD = 1e-7


class WarmMaximizer:
    """``max c @ z`` over one polytope ``{H z <= h}`` for many objectives ``c``, each solve started from the last.

    The Gilbert–Tan iteration asks thousands of such questions of one (growing) constraint
    set; a fresh solve each (:func:`maximize_linear`) repeats the presolve and the start of the
    simplex every time. This keeps one HiGHS model (rows normalised and the variables scaled
    as :func:`maximize_linear` does, no presolve) and only changes its objective. Its values
    come by another simplex path, so their last digits can differ from a fresh solve's;
    :meth:`exceeds` therefore decides by them only when they are clear of the threshold
    (:data:`DECISION_GUARD`) and asks :func:`maximize_linear` otherwise: every decision is the
    fresh solve's. Without SciPy's HiGHS module every question goes to :func:`maximize_linear`.

    Parameters
    ----------
    H, h : np.ndarray
        The constraints, shapes (m, n) and (m,); the polytope must be non-empty.
    """

    def __init__(self, H: np.ndarray, h: np.ndarray) -> None:
        self.H = np.asarray(H, dtype=float)
        self.h = np.asarray(h, dtype=float).ravel()
        self.fallbacks = 0  # questions passed on to maximize_linear
        self._solver = None
        self._solver_rows = np.zeros(0, dtype=int)  # each row's index in the solver (-1: a zero row, left out)
        if _highs is None:
            return
        global _solved
        _solved = True
        n = self.H.shape[1]
        norms = np.linalg.norm(self.H, axis=1)
        self._scale = float(np.max(np.abs(self.h[norms > 0.0] / norms[norms > 0.0]), initial=0.0)) or 1.0
        solver = _highs._Highs()
        lp = _highs.HighsLp()
        lp.num_col_ = n
        lp.a_matrix_.num_col_ = n
        lp.col_cost_ = np.zeros(n)
        lp.col_lower_ = np.full(n, -_highs.kHighsInf)
        lp.col_upper_ = np.full(n, _highs.kHighsInf)
        lp.a_matrix_.start_ = np.zeros(n + 1, dtype=np.int32)
        if (solver.passOptions(_WARM_OPTIONS) == _highs.HighsStatus.kError
                or solver.passModel(lp) == _highs.HighsStatus.kError):
            return
        self._solver = solver
        self._add_to_solver(self.H, self.h)

    def add_rows(self, H: np.ndarray, h: np.ndarray) -> None:
        """Add the constraints ``H z <= h`` (the polytope shrinks; it must stay non-empty)."""
        H, h = np.asarray(H, dtype=float).reshape(-1, self.H.shape[1]), np.asarray(h, dtype=float).ravel()
        self.H, self.h = np.vstack([self.H, H]), np.concatenate([self.h, h])
        if self._solver is not None:
            self._add_to_solver(H, h)

    def _add_to_solver(self, H: np.ndarray, h: np.ndarray) -> None:
        norms = np.linalg.norm(H, axis=1)
        nonzero = norms > 0.0
        first = int(np.max(self._solver_rows, initial=-1)) + 1
        self._solver_rows = np.concatenate([self._solver_rows,
                                            np.where(nonzero, first + np.cumsum(nonzero) - 1, -1)])
        H_unit, b = H[nonzero] / norms[nonzero, None], h[nonzero] / norms[nonzero] / self._scale
        rows, columns = np.nonzero(H_unit)
        starts = np.searchsorted(rows, np.arange(len(b))).astype(np.int32)
        if self._solver.addRows(len(b), np.full(len(b), -_highs.kHighsInf), b, len(rows), starts,
                                columns.astype(np.int32), H_unit[rows, columns]) == _highs.HighsStatus.kError:
            self._solver = None

    def set_bound(self, row: int, bound: float) -> None:
        """Change the right-hand side of constraint ``row`` (``inf``: drop it); ``self.h`` keeps the original.

        Only the warm-started solver sees the change: the callers of :meth:`exceeds` that change
        bounds pass the LP as it now stands as ``exact``.
        """
        if self._solver is not None and self._solver_rows[row] >= 0:
            norm = float(np.linalg.norm(self.H[row]))
            upper = bound / norm / self._scale if np.isfinite(bound) else _highs.kHighsInf
            if self._solver.changeRowBounds(int(self._solver_rows[row]), -_highs.kHighsInf,
                                            upper) == _highs.HighsStatus.kError:
                self._solver = None

    def maximum(self, objective: np.ndarray) -> float | None:
        """``max objective @ z`` by the warm-started solver, or None if it did not report an optimum."""
        if self._solver is None:
            return None
        c = np.asarray(objective, dtype=float).ravel()
        self._solver.changeColsCost(c.size, np.arange(c.size, dtype=np.int32), -c)
        if (self._solver.run() == _highs.HighsStatus.kError
                or self._solver.getModelStatus() != _highs.HighsModelStatus.kOptimal):
            return None
        return self._scale * float(c @ np.array(self._solver.getSolution().col_value))

    def exceeds(self, objective: np.ndarray, threshold: float,
                exact: Callable[[], tuple[str, float, np.ndarray | None]] | None = None) -> bool:
        """Whether ``max objective @ z > threshold`` (or has no optimum), as :func:`maximize_linear` decides it.

        Parameters
        ----------
        objective : np.ndarray
            ``c``.
        threshold : float
            ``t``.
        exact : callable, optional
            The fresh solve to decide by near the threshold (default: :func:`maximize_linear`
            of ``objective`` over ``(self.H, self.h)``).
        """
        value = self.maximum(objective)
        if value is not None and abs(value - threshold) > DECISION_GUARD * max(1.0, abs(threshold)):
            return value > threshold
        self.fallbacks += 1
        status, value, _ = exact() if exact is not None else maximize_linear(objective, self.H, self.h)
        return not (status == "optimal" and value <= threshold)
