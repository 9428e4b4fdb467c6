"""The worker side of a campaign (:mod:`orchestrator.campaigns.sweep`): running samples in a process.

Each worker process keeps one co-simulation per (scenario, variant) in a module-level
cache (the :data:`MAX_OPEN` most recently used): opened once (:func:`warm_up` does it
before the samples), reset between samples (``fmi2Reset`` + re-initialisation) with the
sample's overrides; a parameter an earlier sample overrode and this one does not goes back
to its scenario value (or the FMU's start value). A lock keeps one co-simulation running
per process at a time (FMUs share the interpreter). A sample whose co-simulation fails is a
row with ``status = "failed"``.

A campaign's tasks run these functions on the scenario, FMUs and files they carry by
content, made local from the worker's cache (:mod:`orchestrator.campaigns.jobs`).
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ..errors import one_line
from ..master import CoSimulation, SimulationError
from ..results import SimulationResult
from ..scenario import Scenario, ScenarioError
from .result_file import CampaignError, label

__all__ = ["Evaluate", "MAX_OPEN", "Perturb", "SAMPLE_IMPORTS", "check_overrides", "rerun_sample", "run_sample",
           "run_samples", "warm_up"]

#: ``perturb(sample_id, seed) -> {component: {parameter: value}}``.
Perturb = Callable[[int, int], Mapping[str, Mapping[str, Any]]]
#: ``evaluate(result, context) -> {name: value}``.
Evaluate = Callable[[SimulationResult | None, Mapping[str, Any]], Mapping[str, Any]]

#: The most co-simulations a worker process keeps open (the least recently used is closed).
MAX_OPEN = 8
#: What running a sample imports where it first needs it (the FMI layer): a local cluster's
#: worker processes have it imported before they start (:mod:`orchestrator.campaigns.worker_server`).
SAMPLE_IMPORTS = ("fmpy.fmi2", "fmpy.validation", "lxml.etree")

_LOCK = threading.Lock()
_CACHE: dict[tuple[str, str | None], CoSimulation] = {}
_APPLIED: dict[tuple[str, str | None], set[tuple[str, str]]] = {}


def _scenario_key(scenario: Scenario) -> str:
    raw = json.dumps(scenario.raw, sort_keys=True, default=str)
    return hashlib.sha256(f"{scenario.base_dir}\0{raw}".encode()).hexdigest()


def _close_all() -> None:
    for cs in list(_CACHE.values()):
        with contextlib.suppress(Exception):
            cs.close()
    _CACHE.clear()
    _APPLIED.clear()


atexit.register(_close_all)


def _workdir() -> str | None:
    """The Dask worker's local directory (cleaned by Dask even if the worker is killed)."""
    try:
        from distributed import get_worker
        return get_worker().local_directory
    except (ImportError, ValueError):
        return None


def _start_value(variable: Any) -> Any:
    start = variable.start
    if variable.type == "Real":
        return float(start) if start is not None else 0.0
    if variable.type in ("Integer", "Enumeration"):
        return int(start) if start is not None else 0
    if variable.type == "Boolean":
        return str(start).lower() in ("true", "1") if start is not None else False
    return start if start is not None else ""


def _with_defaults(cs: CoSimulation, key: tuple[str, str | None],
                   overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """``overrides`` plus, for what an earlier sample set and this one does not, the defaults."""
    params = {c: dict(v) for c, v in overrides.items()}
    previous = _APPLIED.get(key, set())
    for comp, name in previous:
        if name in params.get(comp, {}):
            continue
        scenario_value = cs.scenario.components[comp].parameters.get(name)
        if scenario_value is None:
            variable = next(v for v in cs.model_descriptions[comp].modelVariables if v.name == name)
            scenario_value = _start_value(variable)
        params.setdefault(comp, {})[name] = scenario_value
    _APPLIED[key] = previous | {(c, n) for c, v in overrides.items() for n in v}
    return params


def _cosimulation(scenario: Scenario, variant: str | None) -> tuple[tuple[str, str | None], CoSimulation]:
    """The cached co-simulation of ``scenario`` with ``variant`` (already applied if ``scenario.variant`` is it)."""
    key = (_scenario_key(scenario), variant)
    cs = _CACHE.pop(key, None)
    if cs is None or cs.state == "closed":
        applied = scenario.variant is not None and scenario.variant == variant
        cs = CoSimulation(scenario, variant=None if applied else variant, workdir=_workdir())
        cs.open()
        _APPLIED[key] = set()
    _CACHE[key] = cs  # the most recently used last
    while len(_CACHE) > MAX_OPEN:
        oldest = next(iter(_CACHE))
        _drop(oldest, _CACHE[oldest])
    return key, cs


def _drop(key: tuple[str, str | None], cs: CoSimulation) -> None:
    _CACHE.pop(key, None)
    _APPLIED.pop(key, None)
    with contextlib.suppress(Exception):
        cs.close()


def _flatten_overrides(overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    return {f"{c}.{n}": overrides[c][n] for c in sorted(overrides) for n in sorted(overrides[c])}


def check_overrides(overrides: Any, sample_id: int) -> Mapping[str, Mapping[str, Any]]:
    """``overrides`` if it is a mapping ``component -> {parameter: value}``.

    Parameters
    ----------
    overrides : Any
        What the perturbation returned.
    sample_id : int
        The sample, for the message.

    Returns
    -------
    Mapping

    Raises
    ------
    CampaignError
        If it is not such a mapping.
    """
    if not isinstance(overrides, Mapping) or not all(isinstance(v, Mapping) for v in overrides.values()):
        raise CampaignError(f"the perturbation of sample {sample_id} is not a mapping "
                            f"component -> {{parameter: value}}")
    return overrides


def run_sample(scenario: Scenario, variant: str | None, sample_id: int, seed: int,
               perturb: Perturb, evaluate: Evaluate) -> dict[str, Any]:
    """Run one sample (on a worker) and return its row.

    The co-simulation of (scenario, variant) is opened once per process and reset for each
    sample. A failing co-simulation gives a row with ``status = "failed"``.

    Parameters
    ----------
    scenario : Scenario
        The base scenario, or the scenario with ``variant`` already applied (its
        ``variant`` attribute is ``variant``).
    variant : str or None
        The variant to run.
    sample_id, seed : int
        The sample and the campaign's seed (passed to ``perturb``).
    perturb : callable
        ``perturb(sample_id, seed) -> {component: {parameter: value}}``.
    evaluate : callable
        ``evaluate(result, context) -> {name: value}``, the row's metrics.

    Returns
    -------
    dict
        The row: the fixed columns, every override as ``component.parameter``, the metrics
        (and ``_has_metrics``, which the client removes).

    Raises
    ------
    CampaignError
        If the perturbation is malformed or cannot be applied, or a metric name clashes
        with the row's columns.
    """
    with _LOCK:
        started = time.perf_counter()
        overrides = check_overrides(perturb(sample_id, seed), sample_id)
        key, cs = _cosimulation(scenario, variant)
        error, result = None, None
        try:
            params = _with_defaults(cs, key, overrides)
            if cs.state == "open":  # freshly opened
                for comp, values in params.items():
                    cs.set_parameters(comp, values)
                cs.initialise()
            else:
                cs.reset(parameters=params)
            result = cs.run()
        except SimulationError as exc:
            error, result = str(exc), exc.result
            _drop(key, cs)  # a failed instance is not reused: the next sample opens afresh
        except ScenarioError as exc:
            _drop(key, cs)
            raise CampaignError(f"sample {sample_id}: {exc}") from None
        except BaseException:
            _drop(key, cs)  # the instance cannot be trusted: the retry opens a fresh one
            raise
        if result is not None and len(result) == 0:
            result = None
        completed = error is None
        context = {"sample_id": sample_id, "variant": variant, "seed": seed, "parameters": overrides,
                   "scenario": cs.scenario, "completed": completed, "error": error}
        metrics = dict(evaluate(result, context)) if result is not None else {}
        row: dict[str, Any] = {"sample_id": sample_id, "variant": label(variant), "seed": seed,
                               "status": "ok" if completed else "failed", "error": error,
                               "wall_time_s": time.perf_counter() - started}
        row.update(_flatten_overrides(overrides))
        clash = [k for k in metrics if k in row]
        if clash:
            raise CampaignError(f"metric names clash with the row's columns: {', '.join(clash)}")
        row.update(metrics)
        row["_has_metrics"] = bool(metrics)
        return row


def run_samples(scenario: Scenario, variant: str | None, sample_ids: Sequence[int], seed: int,
                perturb: Perturb, evaluate: Evaluate) -> list[dict[str, Any]]:
    """:func:`run_sample` for each of ``sample_ids`` (one task of a campaign).

    Parameters
    ----------
    scenario, variant, seed, perturb, evaluate
        As :func:`run_sample`.
    sample_ids : sequence of int
        The task's samples.

    Returns
    -------
    list of dict
        Their rows.
    """
    return [run_sample(scenario, variant, sid, seed, perturb, evaluate) for sid in sample_ids]


def warm_up(scenario: Scenario, variants: Sequence[str | None]) -> list[str]:
    """Open (on a worker) the co-simulation of each variant, as :func:`run_sample` would.

    Parameters
    ----------
    scenario : Scenario
        The base scenario (or one with the variant applied, as :func:`run_sample`).
    variants : sequence of str or None
        The variants to open.

    Returns
    -------
    list of str
        The problems met, one line each (the samples then report them as failures).
    """
    problems = []
    with _LOCK:
        for variant in variants:
            try:
                _cosimulation(scenario, variant)
            except Exception as exc:  # noqa: BLE001 - reported, and met again by the samples
                text = one_line(exc)
                problems.append(f"{label(variant)}: {text}")
    return problems


def rerun_sample(scenario: Scenario, variant: str | None, sample_id: int, seed: int,
                 perturb: Perturb) -> tuple[SimulationResult | None, str | None]:
    """Run one sample again in this process (fresh FMUs).

    Parameters
    ----------
    scenario, variant, sample_id, seed, perturb
        As :func:`run_sample`.

    Returns
    -------
    result : SimulationResult or None
        The recorded rows (``None`` if there are none).
    error : str or None
        The failure, if the co-simulation failed.

    Raises
    ------
    CampaignError
        If the perturbation is malformed.
    ScenarioError
        If it cannot be applied.
    """
    overrides = check_overrides(perturb(sample_id, seed), sample_id)
    with CoSimulation(scenario, variant=variant) as cs:
        for comp, values in overrides.items():
            cs.set_parameters(comp, values)
        try:
            cs.initialise()
            return cs.run(), None
        except SimulationError as exc:
            result = exc.result
            return (result if result is not None and len(result) else None), str(exc)

