"""The offline robust design of the 5R RMPC-T (DESIGN.md §4) and its ``design.json``.

:func:`run_design` computes, in order: A, B (checked against python-control ``c2d``); the
gain K and the terminal weight P; the sets X, V, U, W (:mod:`.robot_sets`); Φ_K (outer
ε-approximation of the minimal RPI set of A + BK under W); X̄ = X ⊖ Φ_K, Ū = U ⊖ KΦ_K; and
Ω, the invariant set for tracking over z = (x, θ). Sign convention, used everywhere:
**u = K x** (so K = −K_dlqr); state x = [x, y, vx, vy], input u = [ax, ay], θ = [x_ref, y_ref]
with x_s = M_x θ = [θ; 0], u_s = M_u θ = 0.

:func:`design_document` is the content of ``design.json`` (the builder writes it,
:mod:`fmus.runtime.control.design_data` reads it); :func:`format_summary` the summary that
``python -m fmus design`` prints.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ..runtime.control.design_data import MATRIX_NAMES, SCHEMA, SET_NAMES
from .config import DesignConfig, DesignError, load_design_config
from .invariant_sets import (
    RpiResult,
    TrackingSetResult,
    decoupled_zonotope_halfspaces,
    invariant_set_for_tracking,
    is_robust_positively_invariant,
    minimal_rpi_outer_approximation,
)
from .polytope import Polytope, Zonotope
from .robot_sets import (
    DisturbanceSetResult,
    EstimationErrorResult,
    InputSetResult,
    StateSetResult,
    disturbance_set,
    double_integrator_matrices,
    estimation_error_set,
    input_set,
    state_set,
)

CONVENTION = "u = K x; state [x, y, vx, vy]; Omega over [x, y, vx, vy, theta_x, theta_y]"
AXIS_GROUPS = [(0, 2), (1, 3)]
STATE_NAMES = ("x", "y", "vx", "vy")


@dataclass(frozen=True, eq=False)
class Design:
    """Everything the offline design produced (see the module docstring for conventions)."""

    config: DesignConfig
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    T: np.ndarray
    M_x: np.ndarray
    M_u: np.ndarray
    X: Polytope
    V: Polytope
    W: Polytope
    U: Polytope
    Phi: Polytope
    Xbar: Polytope
    Ubar: Polytope
    Omega: Polytope
    Phi_zonotope: Zonotope
    state: StateSetResult
    estimation: EstimationErrorResult
    inputs: InputSetResult
    disturbance: DisturbanceSetResult
    rpi: RpiResult
    omega: TrackingSetResult
    info: dict

    @property
    def sets(self) -> dict[str, Polytope]:
        """The eight sets by their design-file names."""
        return {name: getattr(self, name) for name in SET_NAMES}


def _plain(value: Any) -> Any:
    """Numpy scalars and arrays (also nested in dicts, lists, tuples) as plain JSON data."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def _check_discretisation(A: np.ndarray, B: np.ndarray, Ts: float) -> float:
    """Compare A, B with ``control.c2d`` (zoh) of the continuous double integrators."""
    I, Z = np.eye(2), np.zeros((2, 2))
    continuous = control.ss(np.block([[Z, I], [Z, Z]]), np.vstack([Z, I]), np.eye(4), np.zeros((4, 2)))
    discrete = control.c2d(continuous, Ts, method="zoh")
    mismatch = max(float(np.max(np.abs(discrete.A - A))), float(np.max(np.abs(discrete.B - B))))
    if mismatch > 1e-12:
        raise DesignError(f"A, B of DESIGN §2 differ from control.c2d (zoh) by {mismatch:.3g} > 1e-12")
    return mismatch


def _gains(A: np.ndarray, B: np.ndarray, c: DesignConfig) -> tuple[np.ndarray, np.ndarray, float]:
    """K = −dlqr(A, B, Q_K, R_K) (u = K x), P = DARE(A, B, Q, R), and ρ(A + BK)."""
    K_lqr, _, _ = control.dlqr(A, B, np.diag(c.Q_K), np.diag(c.R_K))
    K = -np.asarray(K_lqr, dtype=float)
    rho = float(np.max(np.abs(np.linalg.eigvals(A + B @ K))))
    if rho >= 1.0:
        raise DesignError(f"A + BK is not Schur stable (spectral radius {rho:.6g})")
    coupling = max(abs(K[0, 1]), abs(K[0, 3]), abs(K[1, 0]), abs(K[1, 2]))
    if coupling > 1e-9 * float(np.max(np.abs(K))):
        raise DesignError(f"K couples the axes (|K_xy| = {coupling:.3g}): Phi_K needs a decoupled K")
    P, _, _ = control.dare(A, B, np.diag(c.Q), np.diag(c.R))
    return K, np.asarray(P, dtype=float), rho


def _verify_rpi(A_K: np.ndarray, w: np.ndarray, Phi: Polytope, zonotope: Zonotope) -> dict[str, float]:
    """Check A_K Φ ⊕ W ⊆ Φ twice; DesignError if either check fails.

    Closed form (Φ's rows against the zonotope A_K Φ, exact up to rounding): the worst margin
    must be >= −1e-12 · max(1, max|h|). LP (:func:`is_robust_positively_invariant`, one LP per
    row over the H-representation, the check that does not trust the zonotope): >= −1e-9 ·
    max(1, max|h|), HiGHS's relative accuracy. The outer approximation's true margin is 0 in
    the rows where α is attained, so a zero tolerance would fail on rounding alone.
    """
    scale = max(1.0, float(np.max(np.abs(Phi.h))))
    image = zonotope.linear_map(A_K)
    closed = float(np.min([h - image.support(row) - np.abs(row) @ w for row, h in zip(Phi.H, Phi.h)]))
    _, lp = is_robust_positively_invariant(A_K, w, Phi, tol=1e-12)
    if closed < -1e-12 * scale or lp < -1e-9 * scale:
        raise DesignError(f"Phi_K is not robust positively invariant (worst margin: closed form {closed:.3g}, "
                          f"LP {lp:.3g})")
    return {"closed_form": closed, "lp": lp}


def _tightened_state_set(X: Polytope, phi: Zonotope, c: DesignConfig) -> Polytope:
    """X̄ = X ⊖ Φ_K, or DesignError saying which extent of Φ does not fit into X."""
    Xbar = X.pontryagin_difference(phi.support)
    if not Xbar.is_empty():
        return Xbar.without_redundant_rows(tol=1e-12)
    hull = phi.interval_hull_half_widths()
    problems = []
    for j, name in enumerate(STATE_NAMES):
        half_range = 0.5 * (X.support(np.eye(4)[j]) + X.support(-np.eye(4)[j]))
        if hull[j] >= half_range:
            what = "speed_max" if j >= 2 else "the workspace's half-extent"
            unit = "m/s" if j >= 2 else "m"
            problems.append(f"Phi_K's {name} half-width {hull[j]:.4g} {unit} exceeds {what} "
                            f"{half_range:.4g} {unit} by {hull[j] - half_range:.3g}")
    detail = "; ".join(problems) or "no single extent is too large, but the polygon is too thin for Phi_K"
    raise DesignError(f"Phi_K does not fit in X: Xbar = X - Phi_K is empty ({detail}); W is too large "
                      "(lower tau_max or speed_max, or tune Q_K, R_K)")


def _tightened_input_set(U: Polytope, KPhi: Zonotope, U_box: np.ndarray) -> Polytope:
    """Ū = U ⊖ KΦ_K; DesignError if it is empty or excludes u = 0 (the steady-state input)."""
    Ubar = U.pontryagin_difference(KPhi.support)
    need = KPhi.interval_hull_half_widths()
    message = (f"K Phi_K needs ({need[0]:.4g}, {need[1]:.4g}) m/s^2 but U's inner box is only "
               f"({U_box[0]:.4g}, {U_box[1]:.4g}) m/s^2; W is too large (lower tau_max or speed_max)")
    if Ubar.is_empty():
        raise DesignError(f"Ubar = U - K Phi_K is empty: {message}")
    if not Ubar.contains(np.zeros(2), tol=0.0):
        raise DesignError(f"Ubar = U - K Phi_K does not contain u = 0 (the steady-state input): {message}")
    return Ubar.without_redundant_rows(tol=1e-12)


def _tracking_set(A: np.ndarray, B: np.ndarray, K: np.ndarray, M_x: np.ndarray, M_u: np.ndarray,
                  Xbar: Polytope, Ubar: Polytope, lam: float, centre: np.ndarray) -> TrackingSetResult:
    """Ω with the λ-contraction taken about the workspace centre, not about the origin.

    X̄ does not contain x = 0 (the workspace is at y ≈ 1 m), and λ·h would relax its rows
    with h < 0 instead of shrinking them. The point x_c = (centre, 0, 0) with u = 0 is an
    equilibrium of the double integrators, so the design is done exactly in the shifted
    coordinates (x − x_c, θ − centre) and the result shifted back.
    """
    x_c = M_x @ centre
    X_shifted = Polytope(Xbar.H, Xbar.h - Xbar.H @ x_c)
    try:
        result = invariant_set_for_tracking(A, B, K, M_x, M_u, X_shifted, Ubar, lam)
    except ValueError as exc:
        raise DesignError(f"Omega: {exc}") from None
    H, h = result.polytope.H, result.polytope.h
    omega = Polytope(H, h + H @ np.concatenate([x_c, centre]))
    return TrackingSetResult(omega, result.iterations, result.rows_before_pruning)


def run_design(config: DesignConfig | None = None,
               progress: Callable[[str], None] | None = None) -> Design:
    """Run the whole offline design.

    Parameters
    ----------
    config : DesignConfig, optional
        Default: :func:`~fmus.design.config.load_design_config` ().
    progress : callable, optional
        Called with a one-line message before each long step.

    Returns
    -------
    Design

    Raises
    ------
    DesignError
        If any step is infeasible, with the set, the reason and the figures.
    """
    c = load_design_config() if config is None else config
    say = progress or (lambda message: None)
    timings: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[name] = now - clock
        clock = now

    A, B = double_integrator_matrices(c.Ts)
    c2d_mismatch = _check_discretisation(A, B, c.Ts)
    K, P, rho = _gains(A, B, c)
    A_K = A + B @ K
    lap("gains")
    say("checking the workspace polygon against both singularity types")
    X_res = state_set(c)
    lap("X")
    say("sampling the estimation error V")
    V_res = estimation_error_set(c)
    lap("V")
    say("intersecting the admissible input sets U")
    U_res = input_set(c)
    lap("U")
    say("sampling the one-step disturbance W on the real plant")
    W_res = disturbance_set(c, U_res.U)
    lap("W")

    say("computing Phi_K, Xbar, Ubar")
    try:
        rpi = minimal_rpi_outer_approximation(A_K, W_res.half_widths, c.epsilon)
        Phi = decoupled_zonotope_halfspaces(rpi.zonotope, AXIS_GROUPS)
    except ValueError as exc:
        raise DesignError(f"Phi_K: {exc}") from None
    KPhi = rpi.zonotope.linear_map(K)
    Xbar = _tightened_state_set(X_res.X, rpi.zonotope, c)
    Ubar = _tightened_input_set(U_res.U, KPhi, U_res.inner_box_half_widths)
    rpi_margins = _verify_rpi(A_K, W_res.half_widths, Phi, rpi.zonotope)
    lap("Phi")

    say("computing Omega (Gilbert-Tan iteration, one LP per row)")
    M_x, M_u = np.vstack([np.eye(2), np.zeros((2, 2))]), np.zeros((2, 2))
    centre = np.mean(np.asarray(c.polygon), axis=0)
    omega = _tracking_set(A, B, K, M_x, M_u, Xbar, Ubar, c.lam, centre)
    lap("Omega")

    phi_hull = rpi.zonotope.interval_hull_half_widths()
    ubar_box = Ubar.largest_inner_box_half_widths(np.ones(2), center=np.zeros(2))
    info = _plain({
        "c2d_mismatch": c2d_mismatch,
        "spectral_radius_A_BK": rho,
        "mRPI": {"s": rpi.s, "alpha": rpi.alpha, "epsilon": rpi.epsilon, "rpi_worst_margin": rpi_margins,
                 "inflated_components": list(rpi.inflated_components)},
        "Omega": {"iterations": omega.iterations, "rows_before_pruning": omega.rows_before_pruning,
                  "rows_after_pruning": omega.polytope.n_rows, "contraction_centre": centre},
        "singularity_margins": X_res.margins,
        "singularity_points": X_res.n_points,
        "U_inner_box": U_res.inner_box_half_widths,
        "U_rows_before_pruning": U_res.rows_before_pruning,
        "U_tau_for_nonempty": U_res.tau_for_nonempty,
        "U_velocity_torque": {"tau": U_res.velocity_torque, "state": U_res.velocity_torque_state},
        "U_quadratic_fit_residual": U_res.quadratic_fit_residual,
        "Ubar_inner_box": ubar_box,
        "W_half_widths": W_res.half_widths,
        "W_raw_max": W_res.raw_max,
        "W_model_part": W_res.model_part,
        "W_estimation_part": W_res.estimation_part,
        "W_worst_samples": W_res.worst_samples,
        "W_max_torque": W_res.max_torque,
        "V_half_widths": V_res.half_widths,
        "V_range": {"lower": V_res.lower, "upper": V_res.upper},
        "Phi_half_widths": phi_hull,
        "KPhi_half_widths": KPhi.interval_hull_half_widths(),
        "tightening": {"X_rows": [rpi.zonotope.support(row) for row in X_res.X.H],
                       "U_rows": [KPhi.support(row) for row in U_res.U.H]},
        "Xbar_speed_bounds": [c.speed_max - phi_hull[2], c.speed_max - phi_hull[3]],
        "samples": {"singularity": X_res.n_points, "V": V_res.n_samples, "U_positions": U_res.n_positions,
                    "W": W_res.n_samples, "W_skipped": W_res.n_skipped, "W_input_vertices": W_res.n_inputs},
        "rows": {name: s.n_rows for name, s in (("X", X_res.X), ("V", V_res.V), ("W", W_res.W),
                                                 ("U", U_res.U), ("Phi", Phi), ("Xbar", Xbar),
                                                 ("Ubar", Ubar), ("Omega", omega.polytope))},
        "timings_s": timings,
        "config": c.to_dict(),
    })
    return Design(c, A, B, K, P, np.diag(c.Q), np.diag(c.R), np.diag(c.T), M_x, M_u,
                  X_res.X, V_res.V, W_res.W, U_res.U, Phi, Xbar, Ubar, omega.polytope, rpi.zonotope,
                  X_res, V_res, U_res, W_res, rpi, omega, info)


def design_document(design: Design) -> dict[str, Any]:
    """The ``design.json`` content (schema ``rmpct-5r.design/1``) as plain JSON data."""
    c = design.config
    return _plain({
        "schema": SCHEMA,
        "convention": CONVENTION,
        "Ts": c.Ts,
        "horizon": c.horizon,
        **{key: getattr(design, key) for key in MATRIX_NAMES},
        "lambda": c.lam,
        "tau_max": c.tau_max,
        "sets": {name: s.to_dict() for name, s in design.sets.items()},
        "identified": c.identified.as_dict(),
        "real": c.real.as_dict(),
        "workspace": {"polygon": [list(v) for v in c.polygon], "speed_max": c.speed_max},
        "working_mode": list(c.working_mode_signs),
        "assembly_mode": c.assembly_mode_sign,
        "info": design.info,
    })


def _vector(values, digits: int = 4) -> str:
    return "(" + ", ".join(f"{float(v):.{digits}g}" for v in values) + ")"


def format_summary(design: Design) -> str:
    """A readable multi-line summary of the design (sets, margins, iterations, timings)."""
    c, info = design.config, design.info
    margins = info["singularity_margins"]
    lines = [
        f"RMPC-T design: Ts = {c.Ts:g} s, horizon {c.horizon}, tau_max = {c.tau_max:g} N.m, "
        f"speed_max = {c.speed_max:g} m/s, lambda = {c.lam:g}, epsilon = {c.epsilon:g}",
        f"  workspace polygon {[tuple(v) for v in c.polygon]} m ({c.working_mode}, {c.assembly_mode})",
    ]
    for geometry in ("real", "identified"):
        serial, parallel = margins[geometry]["serial"], margins[geometry]["parallel"]
        lines.append(f"  singularity margins ({geometry}): serial {serial[0]:.3f} at ({serial[1]:.3g}, "
                     f"{serial[2]:.3g}), parallel {parallel[0]:.3f} at ({parallel[1]:.3g}, {parallel[2]:.3g})"
                     f" [min {c.min_singularity_margin:g}]")
    lines += [
        f"  K (u = K x) = {np.array2string(design.K, precision=4, suppress_small=True)}".replace("\n", ""),
        f"  spectral radius of A + BK = {info['spectral_radius_A_BK']:.6f}",
        f"  V half-widths [x, y, vx, vy] = {_vector(info['V_half_widths'])}",
        f"  W half-widths = {_vector(info['W_half_widths'])} (x {c.w_margin:g} of the sampled max; "
        f"model part {_vector(info['W_model_part'], 3)}, estimation part {_vector(info['W_estimation_part'], 3)})",
        f"  U: {design.U.n_rows} rows, inner box |u| <= {_vector(info['U_inner_box'])} m/s^2; "
        f"nonempty above {info['U_tau_for_nonempty']:.1f} N.m, coasting needs {info['U_velocity_torque']['tau']:.1f} N.m",
        f"  Phi_K: s = {info['mRPI']['s']}, alpha = {info['mRPI']['alpha']:.3g}, {design.Phi.n_rows} rows, "
        f"half-widths {_vector(info['Phi_half_widths'])}; K Phi_K {_vector(info['KPhi_half_widths'])} m/s^2",
        f"  Xbar: {design.Xbar.n_rows} rows, speed bounds {_vector(info['Xbar_speed_bounds'])} m/s, position "
        f"tightening up to {max(info['tightening']['X_rows'][:-4]):.4g} m",
        f"  Ubar: {design.Ubar.n_rows} rows, inner box |u| <= {_vector(info['Ubar_inner_box'])} m/s^2 "
        f"(tightening {min(info['tightening']['U_rows']):.4g}..{max(info['tightening']['U_rows']):.4g} m/s^2)",
        f"  Omega: {design.Omega.n_rows} rows over (x, theta) after pruning "
        f"({info['Omega']['rows_before_pruning']} before), Gilbert-Tan t* = {info['Omega']['iterations']}",
        f"  samples: {info['samples']['singularity']} singularity points, {info['samples']['V']} V, "
        f"{info['samples']['U_positions']} U positions, {info['samples']['W']} W "
        f"({info['samples']['W_skipped']} skipped)",
        "  timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in info["timings_s"].items())
        + f" (total {sum(info['timings_s'].values()):.1f} s)",
    ]
    return "\n".join(lines)
