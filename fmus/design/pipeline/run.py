"""The offline robust design of the 5R RMPC-T and its ``design.json``.

:func:`run_design` computes, in order: A, B (checked against python-control ``c2d``); the
gain K and the terminal weight P; the sets X (:mod:`fmus.design.workspace`), V, U, W
(:mod:`fmus.design.robot_sets`); Φ_K (outer ε-approximation of the minimal RPI set of A + BK under W);
X̄ = X ⊖ Φ_K, Ū = U ⊖ KΦ_K; and Ω, the invariant set for tracking over z = (x, θ) (the
steps: :mod:`.stages`); then the disturbance-compensated variant's sets, the monitor's
bounds and the designs for the loop delays. The independent parts run side by side on
worker processes (:mod:`.steps`, :mod:`.parallel`), with the serial design's
results bit for bit. Sign convention, used everywhere (docs/architecture.md, 'Conventions'):
**u = K x** (so K = −K_dlqr); state x = [x, y, vx, vy], input u = [ax, ay], θ = [x_ref, y_ref]
with x_s = M_x θ = [θ; 0], u_s = M_u θ = 0.

:func:`design_document` is the content of ``design.json`` (the builder writes it,
:mod:`fmus.runtime.design_data` reads it); :func:`format_summary` the summary that
``python -m fmus design`` prints. See docs/architecture.md, sections 'The offline design
pipeline' and 'design.json schema'.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...runtime.design_data import MATRIX_NAMES, SCHEMA, SET_NAMES
from ..config import DesignConfig, design_config_sha256, load_design_config
from ..input_sets import InputSetResult
from ..monitor_bounds import MonitorBounds
from ..robot_sets import DisturbanceSetResult, EstimationErrorResult
from ..sets.invariant_sets import RpiResult
from ..sets.polytope import Polytope
from ..sets.tracking_set import TrackingSetResult
from ..sets.zonotope import Zonotope
from ..workspace import StateSetResult
from .compensated import CompensatedDesign, compensated_document
from .parallel import StepRunner, default_workers
from .stages import tightened_speed_bounds
from .steps import design_steps
from .tube import DelayDesign

CONVENTION = "u = K x; state [x, y, vx, vy]; Omega over [x, y, vx, vy, theta_x, theta_y]"


@dataclass(frozen=True, eq=False)
class Design:
    """Everything the offline design produced (see the module docstring for conventions).

    Attributes
    ----------
    config : DesignConfig
        The configuration used.
    A, B, K, P, Q, R, T, M_x, M_u : np.ndarray
        Model, gain (u = K x), terminal weight, weights and steady-state parametrisation.
    X, V, W, U, Phi, Xbar, Ubar, Omega : Polytope
        The sets (:attr:`sets`).
    Phi_zonotope : Zonotope
        Φ_K as a zonotope.
    state, estimation, inputs, disturbance : StateSetResult, EstimationErrorResult, InputSetResult, DisturbanceSetResult
        What the robot-specific sets report.
    rpi, omega : RpiResult, TrackingSetResult
        What the computations of Φ_K and Ω report.
    compensated : CompensatedDesign
        The disturbance-compensated RMPC-T's gains, weights and sets (:mod:`.compensated`).
    monitor : MonitorBounds
        The sensor-fault monitor's jerk bound and the controlled stop's deceleration
        (:mod:`fmus.design.monitor_bounds`).
    info : dict
        Figures of every step, as plain JSON data (``design.json``'s ``info``).
    delays : tuple of DelayDesign
        The designs for the configured loop delays (``[delay] loop_delays``).
    """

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
    compensated: CompensatedDesign
    monitor: MonitorBounds
    info: dict
    delays: tuple = ()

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


def run_design(config: DesignConfig | None = None,
               progress: Callable[[str], None] | None = None, workers: int | None = None) -> Design:
    """Run the whole offline design.

    Its steps (:mod:`.steps`) run on ``workers`` processes (:mod:`.parallel`); the
    result is the same for any number of them.

    Parameters
    ----------
    config : DesignConfig, optional
        Default: :func:`~fmus.design.config.load_design_config` ().
    progress : callable, optional
        Called with a one-line message at each stage and per tenth of the work, each
        starting with the share of the design's estimated work done (``[ 40%]``).
    workers : int, optional
        Worker processes; default :func:`~fmus.design.pipeline.parallel.default_workers` (the usable
        cores, at most 4); 1 runs the design in this process.

    Returns
    -------
    Design

    Raises
    ------
    DesignError
        If any step is infeasible, with the set, the reason and the figures (the first in
        the order of the steps above).
    """
    c = load_design_config() if config is None else config
    report = progress or (lambda message: None)
    start = time.perf_counter()
    runner = StepRunner(default_workers() if workers is None else workers,
                        lambda share, message: report(f"[{100 * share:3.0f}%] {message}"), planned=0.0)
    r = design_steps(c, runner)
    stages = ["gains", "X", "V", "U", "W", "Phi", "Omega", "compensated", "monitor"]  # the serial design's order
    timings = {name: runner.seconds[name] for name in sorted(runner.seconds, key=lambda name: (
        stages.index(name) if name in stages else len(stages), name))}
    timings["wall"] = time.perf_counter() - start
    A, B, M_x, M_u, centre = (r[k] for k in ("A", "B", "M_x", "M_u", "centre"))
    K, P, rho = r["gains"]
    c2d_mismatch = r["c2d_mismatch"]
    X_res, V_res, U_res, W_res, tube = (r[k] for k in ("X", "V", "U", "W", "tube"))
    rpi, Phi, KPhi, Xbar, Ubar, rpi_margins, omega, compensated = (
        tube[k] for k in ("rpi", "Phi", "KPhi", "Xbar", "Ubar", "rpi_margins", "omega", "compensated"))
    phi_hull = rpi.zonotope.interval_hull_half_widths()
    ubar_box, monitor, delays = r["Ubar box"], r["monitor"], r["delays"]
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
        "guarantee": c.guarantee,
        "tightening": {"X_rows": [tube["tightening"].support(row) for row in X_res.X.H],
                       "U_rows": [KPhi.support(row) for row in U_res.U.H]},
        "Xbar_speed_bounds": tightened_speed_bounds(c.speed_max, tube["tightening"]),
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
                  X_res, V_res, U_res, W_res, rpi, omega, compensated, monitor, info, tuple(delays))


def design_document(design: Design, source: str = "default") -> dict[str, Any]:
    """The ``design.json`` content (schema ``rmpct-5r.design/4``) as plain JSON data.

    Parameters
    ----------
    design : Design
        The result of :func:`run_design`.
    source : str
        Where the configuration came from (``config_source``): the file's name, or
        ``"default"``.

    Returns
    -------
    dict
        Plain JSON data (docs/architecture.md, 'design.json schema').
    """
    c = design.config
    return _plain({
        "schema": SCHEMA,
        "config_sha256": design_config_sha256(c),
        "config_source": source,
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
        "compensated": compensated_document(design.compensated),
        "monitor": design.monitor.to_dict(),
        "loop_delay": 0.0,
        "delay_designs": [d.document(c.speed_max) for d in design.delays],
    })


def _vector(values, digits: int = 4) -> str:
    return "(" + ", ".join(f"{float(v):.{digits}g}" for v in values) + ")"


def _compensated_summary(design: Design) -> str:
    cd, ci = design.compensated, design.compensated.info
    return (f"  disturbance-compensated RMPC-T: K = {_vector(cd.K[0, ::2])}, K_Omega = {_vector(cd.K_Omega[0, ::2])} "
            f"per axis, D = {_vector(cd.disturbance_bound)} m/s^2, W + B D within {_vector(cd.W_compensated)};"
            f" Phi {cd.Phi.n_rows} rows, half-widths {_vector(ci['Phi_half_widths'])}; Xbar speed bounds "
            f"{_vector(ci['Xbar_speed_bounds'])} m/s; Ubar = U - (K Phi + D) inner box "
            f"{_vector(ci['Ubar_inner_box'])} m/s^2; Omega {cd.Omega.n_rows} rows")


def _delay_summary(delay: DelayDesign) -> str:
    info = delay.document(0.0)["info"]
    w = delay.sampled.disturbance
    return (f"  loop delay {delay.delay * 1000:g} ms: W half-widths {_vector(w.half_widths)} ({w.n_samples} samples), "
            f"V {_vector(delay.sampled.V_half_widths)}, Phi half-widths {_vector(info['Phi_half_widths'])}, "
            f"Ubar inner box {_vector(info['Ubar_inner_box'])} m/s^2, Omega {delay.sets['Omega'].n_rows} rows")


def format_summary(design: Design) -> str:
    """A readable multi-line summary of a :func:`run_design` result, without a final newline."""
    c, info = design.config, design.info
    margins = info["singularity_margins"]
    work = {name: seconds for name, seconds in info["timings_s"].items() if name != "wall"}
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
        f"nonempty above {info['U_tau_for_nonempty']:.1f} N.m, "
        f"coasting needs {info['U_velocity_torque']['tau']:.1f} N.m",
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
        _compensated_summary(design),
        *(_delay_summary(d) for d in design.delays),
        f"  monitor: joint jerk bound J = {design.monitor.joint_jerk_bound:.4g} rad/s^3 (sampled max "
        f"{design.monitor.sampled_max:.4g} x {c.monitor.jerk_margin:g}, {design.monitor.samples} samples; "
        f"allowance {c.Ts ** 3 * design.monitor.joint_jerk_bound / 12:.3g} rad per step); stop deceleration "
        f"{design.monitor.stop_deceleration:.4g} m/s^2",
        "  timings (processor time): " + ", ".join(f"{k} {v:.2f} s" for k, v in work.items())
        + f" (total {sum(work.values()):.1f} s); wall clock {info['timings_s'].get('wall', 0.0):.1f} s",
    ]
    return "\n".join(lines)
