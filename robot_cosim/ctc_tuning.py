"""The documented tuning search of the CTC baseline: best tracking that respects the limits.

CTC has no constraint handling, so "tuned to achieve maximum performance within the defined
physical constraints" (the paper) is a search: for each natural frequency ``omega_n`` of a
grid (critically damped, ``Kp = omega_n^2``, ``Kd = 2 omega_n``), co-simulate the scenario's
CTC variant and keep the gains with the lowest true-TCP MSE among the runs that respect
every limit — the true state inside X at every step and no torque clipped at tau_max. It is
run for the CTC with and without reference-acceleration feedforward.

``python -m orchestrator tune-ctc [SCENARIO] [--fmu-dir DIR] [--omega W ...]`` prints the
table and the chosen gains; the shipped scenario records them with the table's figures.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from analysis.metrics import summarise_run
from fmus.runtime.design_data import ControllerDesign

DEFAULT_OMEGAS: tuple[float, ...] = (10, 15, 20, 25, 30, 35, 40, 50, 60, 70, 80, 90, 100, 110, 120, 150)


@dataclass(frozen=True)
class TuningRow:
    """One candidate of the search."""

    variant: str
    omega_n: float
    kp: float
    kd: float
    mse: float
    mse_estimated: float
    max_abs_tau: float
    saturation_steps: int
    state_outside_X: int

    @property
    def admissible(self) -> bool:
        """True if the run respected every limit."""
        return self.saturation_steps == 0 and self.state_outside_X == 0


def _with_gains(scenario, variant: str, kp: float, kd: float):
    """``scenario`` with ``variant`` applied and the controller gains replaced."""
    from orchestrator.scenario import scenario_from_dict

    data = copy.deepcopy(dict(scenario.with_variant(variant).raw))
    data.pop("variants", None)
    data["components"]["controller"].setdefault("parameters", {}).update(kp=kp, kd=kd)
    return scenario_from_dict(data, base_dir=scenario.base_dir, path=scenario.path)


def tune_ctc(scenario, design: ControllerDesign, variants: Iterable[str] = ("ctc", "ctc-nff"),
             omegas: Iterable[float] = DEFAULT_OMEGAS,
             log: Callable[[str], object] = print) -> dict[str, tuple[TuningRow | None, list[TuningRow]]]:
    """Run the gain search.

    Parameters
    ----------
    scenario : Scenario
        A scenario with the CTC variants.
    design : ControllerDesign
        For the limits each run is checked against.
    variants : iterable of str
        The CTC variants searched.
    omegas : iterable of float
        Natural frequencies ω_n [1/s]; Kp = ω_n², Kd = 2 ω_n.
    log : callable
        Receives one line per run.

    Returns
    -------
    dict
        Per variant ``(best admissible row or None, all rows)``.
    """
    from orchestrator.master import simulate

    out = {}
    for variant in variants:
        rows = []
        for omega in omegas:
            kp, kd = float(omega) ** 2, 2.0 * float(omega)
            result = simulate(_with_gains(scenario, variant, kp, kd))
            s = summarise_run(result, design, controller=variant, settings={"kp": kp, "kd": kd})
            row = TuningRow(variant, float(omega), kp, kd, s["mse"], s["mse_estimated"], s["max_abs_tau"],
                            int(s["saturation_steps"]), int(s["violations"]["state_outside_X"]))
            rows.append(row)
            log(f"  {variant:<8} omega_n = {omega:6.1f} 1/s   mse = {row.mse:.4e} m²   "
                f"max |tau| = {row.max_abs_tau:6.1f} N.m   {'ok' if row.admissible else 'violates limits'}")
        admissible = [r for r in rows if r.admissible]
        out[variant] = (min(admissible, key=lambda r: r.mse) if admissible else None, rows)
    return out


def format_tuning(results: dict[str, tuple[TuningRow | None, list[TuningRow]]]) -> str:
    """Markdown table of the search with the chosen gains marked."""
    lines = ["| variant | ω_n [1/s] | Kp [1/s²] | Kd [1/s] | MSE true [m²] | MSE estimated [m²] | max abs tau [N·m] "
             "| clipped steps | steps outside X | chosen |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for variant, (best, rows) in results.items():
        for r in rows:
            lines.append(f"| {variant} | {r.omega_n:g} | {r.kp:g} | {r.kd:g} | {r.mse:.3e} | {r.mse_estimated:.3e} "
                         f"| {r.max_abs_tau:.1f} | {r.saturation_steps} | {r.state_outside_X} "
                         f"| {'**yes**' if r is best else ''} |")
    return "\n".join(lines)
