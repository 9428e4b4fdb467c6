"""What a scenario's reference publishes: its preview points, sampled from the FMU alone.

:func:`preview_sources` finds the outputs that drive a controller's preview inputs
(``x_ref_0 .. ay_ref_3``) through the scenario's connections, whatever FMU has them;
:func:`sample_reference` runs that component alone over the whole run (one step past the
stop, so the last preview's reach is in) and records every preview point it publishes
(:class:`ReferenceSamples`), or says in one line why it cannot; :func:`samples_from_result`
reads the same points from a run's recorded columns. :mod:`.preflight` holds them to a
design's sets.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fmus.runtime.design_data import ControllerDesign
from fmus.runtime.reference import PREVIEW_QUANTITIES, PREVIEW_STEPS, preview_names
from orchestrator.errors import OrchestratorError
from orchestrator.results import SimulationResult
from orchestrator.scenario import Scenario, expand_connections, model_description

__all__ = ["PREVIEW_INPUTS", "ReferenceSamples", "preview_sources", "preview_spacing", "recorded_preview",
           "sample_reference", "samples_from_result"]

#: The controllers' preview inputs, quantity by quantity (x_ref_0 .. ay_ref_3).
PREVIEW_INPUTS = tuple(preview_names())


@dataclass(frozen=True)
class ReferenceSamples:
    """The preview points a reference published over a run.

    Attributes
    ----------
    source : str
        The component that publishes them.
    times : ndarray
        (n,) the time each point is for [s], in publishing order.
    points : ndarray
        (n, 6) the points, columns ``x, y, vx, vy, ax, ay``.
    """

    source: str
    times: np.ndarray
    points: np.ndarray



def _model_descriptions(scenario: Scenario) -> tuple[dict[str, Any], str | None]:
    """The components' model descriptions, and the first one that cannot be read (one line, or None)."""
    out, problem = {}, None
    for name, component in scenario.components.items():
        try:
            out[name] = model_description(component.fmu)
        except Exception as exc:  # noqa: BLE001 - any unreadable FMU makes the preview's source unknown
            problem = problem or f"the FMU of component '{name}' cannot be read ({' '.join(str(exc).split())})"
    return out, problem


def preview_sources(scenario: Scenario) -> dict[str, tuple[str, str]] | None:
    """The outputs that drive a controller's preview inputs, by preview input name.

    Parameters
    ----------
    scenario : Scenario
        The system.

    Returns
    -------
    dict or None
        ``{"x_ref_0": (component, output), ...}`` for the first component that takes a
        preview input (``None`` if none does: the system has no reference to check). Inputs
        of that component that nothing drives are missing from the mapping.
    """
    connections = expand_connections(scenario, _model_descriptions(scenario)[0])
    targets = [target for _, _, target, name in connections if name in PREVIEW_INPUTS]
    if not targets:
        return None
    return {name: (source, output) for source, output, target, name in connections
            if target == targets[0] and name in PREVIEW_INPUTS}


def _unsampleable(scenario: Scenario, sources: dict[str, tuple[str, str]]) -> str | None:
    """Why the preview cannot be sampled from its source alone (``None``: it can)."""
    missing = [name for name in PREVIEW_INPUTS if name not in sources]
    if missing:
        return f"the controller's preview input(s) {', '.join(missing[:3])}{' ...' if len(missing) > 3 else ''} " \
               f"are driven by no output"
    components = sorted({source for source, _ in sources.values()})
    if len(components) > 1:
        return f"the preview comes from several components ({', '.join(components)})"
    feeding = sorted({conn.source for conn in scenario.connections if conn.target == components[0]})
    if feeding:
        return f"its outputs may depend on its inputs (component '{components[0]}' is driven by " \
               f"{', '.join(feeding)})"
    return None


def preview_spacing(scenario: Scenario, component: str, design: ControllerDesign | None) -> float:
    """The time between the preview's points: the component's ``preview_step``, else the sample period."""
    comp = scenario.components[component]
    if "preview_step" in comp.parameters:
        return float(comp.parameters["preview_step"])
    try:
        variables = {v.name: v for v in model_description(comp.fmu).modelVariables}
        if "preview_step" in variables and variables["preview_step"].start is not None:
            return float(variables["preview_step"].start)
    except Exception:  # noqa: BLE001 - the FMU was sampled just now; a failure leaves the default
        pass
    return design.Ts if design is not None else scenario.step_size


def samples_from_result(result: SimulationResult, sources: dict[str, tuple[str, str]], spacing: float
                        ) -> ReferenceSamples:
    """The preview points recorded in a run, every row's whole preview.

    Parameters
    ----------
    result : SimulationResult
        A run with the source's output columns (``component.output``).
    sources : dict
        From :func:`preview_sources` (complete, one component).
    spacing : float
        Time between preview points [s].

    Returns
    -------
    ReferenceSamples
        The points of rows whose preview is finite (a lead leaves the first rows without
        one), ordered row by row, point by point; their time is the row's
        ``preview_time`` output when the source has one (the time its first point is
        for), else the row's time, plus ``j * spacing``.
    """
    component = next(iter(sources.values()))[0]
    columns = {name: result.column(f"{source}.{output}") for name, (source, output) in sources.items()}
    base = result.column(f"{component}.preview_time") if f"{component}.preview_time" in result else result.time
    n, points = len(result), PREVIEW_STEPS + 1
    values = np.empty((n, points, len(PREVIEW_QUANTITIES)))
    for q, quantity in enumerate(PREVIEW_QUANTITIES):
        for j in range(points):
            values[:, j, q] = columns[f"{quantity}_ref_{j}"]
    times = base[:, None] + spacing * np.arange(points)[None, :]
    keep = np.all(np.isfinite(values), axis=(1, 2)) & np.isfinite(base)
    return ReferenceSamples(component, times[keep].ravel(), values[keep].reshape(-1, len(PREVIEW_QUANTITIES)))


#: Samples of references run by this process, by what they depend on.
_SAMPLED: dict[str, ReferenceSamples] = {}


def sample_reference(scenario: Scenario, design: ControllerDesign | None = None
                     ) -> ReferenceSamples | str | None:
    """Run the scenario's reference alone and record every preview point it publishes.

    Parameters
    ----------
    scenario : Scenario
        The system (one variant).
    design : ControllerDesign, optional
        Its sample period is the preview's spacing when the source has no ``preview_step``.

    Returns
    -------
    ReferenceSamples, str or None
        The samples; a one-line reason when the reference cannot be sampled on its own;
        ``None`` when no component takes a preview (nothing to check).
    """
    from orchestrator.master import simulate

    problem = _model_descriptions(scenario)[1]
    if problem is not None:
        return problem
    sources = preview_sources(scenario)
    if sources is None:
        return None
    reason = _unsampleable(scenario, sources)
    if reason is not None:
        return reason
    name = next(iter(sources.values()))[0]
    component = scenario.components[name]
    stat = Path(component.fmu).stat() if Path(component.fmu).is_file() else None
    key = json.dumps([str(component.fmu), stat and (stat.st_mtime_ns, stat.st_size), dict(component.parameters),
                      component.output_time, scenario.start_time, scenario.stop_time, scenario.step_size,
                      design.Ts if design is not None else None], sort_keys=True, default=str)
    cached = _SAMPLED.get(key)
    if cached is not None:
        return cached
    # the component alone, one step past the stop: the preview published at the stop is in
    alone = dataclasses.replace(scenario, components={name: component}, connections=(), order=(name,),
                                stop_time=scenario.stop_time + scenario.step_size, variant=None)
    try:
        result = simulate(alone)
    except OrchestratorError as exc:
        return f"component '{name}' could not be run alone: {' '.join(str(exc).split())}"
    samples = _SAMPLED[key] = samples_from_result(result, sources, preview_spacing(scenario, name, design))
    return samples


def recorded_preview(result: SimulationResult) -> dict[str, tuple[str, str]] | None:
    """The component whose recorded outputs are a whole preview (x_ref_0 .. ay_ref_3), as preview sources.

    The sources of :func:`samples_from_result` for a run that recorded them (``None``: none did).
    """
    for name in result.names:
        component, _, variable = name.partition(".")
        if variable == PREVIEW_INPUTS[0] and all(f"{component}.{v}" in result for v in PREVIEW_INPUTS):
            return {v: (component, v) for v in PREVIEW_INPUTS}
    return None
