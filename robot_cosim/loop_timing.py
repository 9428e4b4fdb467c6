"""The loop's timing for a master: communication step, the blocks' delays, the preview's lead.

The estimator and the controllers are sampled-data blocks (period Ts, the design's); the
plant and the reference step at every communication point. Under our Gauss-Seidel master
(reference, estimator, controller, plant in this order) every block sees the values of the
same communication point: the loop has no delay, whatever step divides Ts. A master that
exchanges after every FMU stepped (Jacobi, libcosim) delays every connection by one
communication step h: the estimate is h old when the controller computes, its torque acts h
later. :func:`configure_loop` sets the blocks for that: the estimator reads the encoders at
``h + k Ts`` (``sample_offset = h``: every block samples only values that crossed an
exchange, so a master that starts the connected inputs at 0 instead of exchanging the
initial outputs runs the same), the controller computes at ``2 h + k Ts`` with
``measurement_delay = actuation_delay = h`` and predicts the state over 2 h; the reference
leads its preview by 2 h; the design must have sets for the loop delay 2 h.

The components are found by their parameters (``actuation_delay``: a controller,
``preview_lead``: the reference, ``sample_offset``: the estimator and the controllers), so a
scenario may name them as it likes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from orchestrator.scenario import Scenario, model_description

from .errors import CommandError

#: The communication step of the Jacobi-ready configuration [s] (with the 10 ms design:
#: the loop delay 2 ms, designed by default).
JACOBI_STEP = 0.001
#: Parameters by which the blocks are recognised.
CONTROLLER_PARAMETER, REFERENCE_PARAMETER, SAMPLED_PARAMETER = "actuation_delay", "preview_lead", "sample_offset"


def _parameters_of(fmu: Path) -> set[str]:
    try:
        return {v.name for v in model_description(fmu).modelVariables if v.causality == "parameter"}
    except Exception:  # noqa: BLE001 - a missing or broken FMU is reported where it is loaded
        return set()


def divides(step: float, period: float) -> bool:
    """Whether ``step`` divides ``period`` (within 1e-9 of a whole number of steps)."""
    n = period / step
    return step > 0.0 and n >= 1.0 - 1e-9 and abs(n - round(n)) <= 1e-9 * max(1.0, n)


def check_step(step: float, period: float) -> None:
    """Refuse a communication step that does not divide the blocks' sample period.

    Raises
    ------
    CommandError
        Naming the step and the period, with the divisors to use.
    """
    if not divides(step, period):
        options = ", ".join(f"{period / n * 1000:g}" for n in (10, 5, 2, 1))
        raise CommandError(f"the communication step {step * 1000:g} ms does not divide the estimator's and the "
                           f"controllers' sample period {period * 1000:g} ms: use one that does ({options} ms)")


def configure_loop(data: dict[str, Any], fmu_dir: Path, base_dir: Path, period: float,
                   log: Callable[[str], Any] | None = None, force: bool = False) -> None:
    """Set a scenario's raw data for its master, in place (see the module docstring).

    Under Jacobi a scenario at the sample period (10 ms, written for Gauss-Seidel) gets the
    Jacobi-ready step :data:`JACOBI_STEP`; any step that divides the period is kept. The
    controllers' ``measurement_delay`` and ``actuation_delay``, the reference's
    ``preview_lead`` and the sampled blocks' ``sample_offset`` are set for the master (h, h,
    2h, h under Jacobi; 0 under Gauss-Seidel, their defaults): with ``force`` (the master
    was chosen on the command line) always, else unless the scenario sets them itself.

    Parameters
    ----------
    data : dict
        The scenario's parsed TOML (``[simulation]`` and ``[components]``).
    fmu_dir, base_dir : Path
        Where relative FMU paths resolve (the scenario's ``fmu_dir`` first).
    period : float
        The blocks' sample period (the design's Ts) [s].
    log : callable, optional
        Told when the step is changed.
    force : bool
        Replace the scenario's own timing parameters.

    Raises
    ------
    CommandError
        If the step does not divide the period, or the start time, a block's
        ``sample_offset`` or a controller's ``measurement_delay`` is off the grid of
        communication points.
    """
    simulation = data.get("simulation", {})
    master = simulation.get("master", "gauss-seidel")
    step = simulation.get("step_size")
    if not isinstance(step, (int, float)) or isinstance(step, bool) or not math.isfinite(step) or step <= 0:
        return  # the scenario's own validation names it
    jacobi = master == "jacobi"
    if jacobi and abs(step - period) <= 1e-12:
        step = JACOBI_STEP
        simulation["step_size"] = step
        if log is not None:
            log(f"Jacobi master: {step * 1000:g} ms communication steps, the controller predicting over "
                f"{2 * step * 1000:g} ms (the Jacobi-ready configuration; set [simulation] step_size to choose)")
    step = float(step)
    check_step(step, period)
    start = simulation.get("start_time", 0.0)
    if isinstance(start, (int, float)) and not isinstance(start, bool) and not divides(step, start) and start != 0:
        raise CommandError(f"the start time {start:g} s is not a whole number of communication steps "
                           f"({step * 1000:g} ms): the blocks sample at multiples of {period * 1000:g} ms")
    timing = {"measurement_delay": step if jacobi else 0.0, "actuation_delay": step if jacobi else 0.0,
              "preview_lead": 2.0 * step if jacobi else 0.0, "sample_offset": step if jacobi else 0.0}
    folder = Path(simulation.get("fmu_dir", fmu_dir))
    if not folder.is_absolute():
        folder = base_dir / folder
    tables = [data.get("components", {})]
    tables += [v.get("components", {}) for v in data.get("variants", {}).values() if isinstance(v, Mapping)]
    for components in tables:
        for name, table in components.items():
            if not isinstance(table, dict):
                continue
            parameters = table.setdefault("parameters", {})
            if "fmu" in table:
                fmu = Path(table["fmu"])
                names = _parameters_of(fmu if fmu.is_absolute() else folder / fmu)
                keys = (["measurement_delay", "actuation_delay"] if CONTROLLER_PARAMETER in names else []) + (
                    ["preview_lead"] if REFERENCE_PARAMETER in names else []) + (
                    ["sample_offset"] if SAMPLED_PARAMETER in names else [])
            else:  # a variant's parameters for the base component's FMU: the timing it sets itself
                keys = [key for key in timing if key in parameters]
            for key in keys:
                if force and (jacobi or key in parameters):  # Gauss-Seidel's are the defaults (0)
                    parameters[key] = timing[key]
                elif jacobi:
                    parameters.setdefault(key, timing[key])
            for key in ("sample_offset", "measurement_delay"):
                offset = parameters.get(key, 0.0)
                if (isinstance(offset, (int, float)) and not isinstance(offset, bool) and offset > 0
                        and not divides(step, offset)):
                    raise CommandError(f"component '{name}': {key} = {offset:g} s is not a whole number of "
                                       f"communication steps ({step * 1000:g} ms): the block samples at it")


def loop_delay_of(scenario: Scenario) -> float:
    """The loop delay of a scenario's controller: its ``measurement_delay + actuation_delay`` [s].

    Returns
    -------
    float
        0 when no component sets them (their defaults).

    Raises
    ------
    CommandError
        If a delay is negative or not a number, naming the component and the value.
    """
    total = 0.0
    for component in scenario.components.values():
        delay = 0.0
        for name in ("measurement_delay", "actuation_delay"):
            value = component.parameters.get(name, 0.0)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise CommandError(f"component '{component.name}': {name} = {value!r} must be a non-negative "
                                   f"time [s]")
            delay += float(value)
        total = max(total, delay)
    return total
