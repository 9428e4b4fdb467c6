"""Scenario (system description) files: reading, variants and validation.

A scenario describes a co-simulation: the components (one FMU instance each), their
parameters, the connections between them and the master settings. It is a TOML file::

    [simulation]
    step_size = 0.01          # communication step [s], fixed (> 0)
    stop_time = 10.0          # [s]; (stop_time - start_time) / step_size must be a whole
                              # number N (to 1e-9 * max(1, N)); N = round(...) steps are run
    start_time = 0.0          # optional, default 0.0
    master = "gauss-seidel"   # optional: "gauss-seidel" (default) or "jacobi"
    order = ["reference", "estimator", "controller", "plant"]
                              # optional: Gauss-Seidel order (also the order of the
                              # life-cycle calls); default: file order of [components]
    fmu_dir = "build/fmus"    # optional: relative FMU paths are resolved against it;
                              # fmu_dir itself is relative to the scenario file's folder

    [components.reference]    # one table per component; the name is the instance name
    fmu = "Reference.fmu"     # required; relative to fmu_dir (or to the scenario's folder)
    output_time = "step_start"  # optional: "step_start" or "step_end" (default), see below
    [components.reference.parameters]   # optional: start values set before initialization
    amplitude_x = 0.2

    [[connections]]           # explicit: output plant.q1 drives input estimator.q1
    from = "plant.q1"
    to = "estimator.q1"

    [[connections]]           # shorthand (both ends bare component names): every output of
    from = "reference"        # `from` drives the input of `to` with the same name
    to = "controller"

    [variants.rmpct]          # named overrides, selected by the caller
    components.controller.fmu = "RmpcT.fmu"
    [variants.ctc.components.controller]
    fmu = "Ctc.fmu"
    parameters = { kp = 900.0 }

``output_time`` says to which communication point the outputs read after
``doStep(t_k, h)`` belong: ``"step_start"`` for blocks that compute their outputs from
the inputs at ``t_k`` (algebraic blocks, controllers: the outputs belong to ``t_k``),
``"step_end"`` for blocks that integrate over the step (the outputs belong to ``t_k + h``).
It only affects recording (see :mod:`orchestrator.master`).

A variant is deep-merged into the scenario (tables merge key by key, any other value
replaces): it may override ``components.<name>.fmu``, ``.output_time`` and add or replace
``.parameters`` entries of existing components, and override ``[simulation]`` keys. It
cannot add components or connections.

Validation is in two stages, both returning a list of problems (empty: fine), in the
style of ``fmpy.validation``:

- :func:`validate_scenario` checks the file on its own: unknown keys, types, time grid,
  order, connection syntax and endpoints, inputs driven twice, and every variant.
- :func:`validate_against_fmus` checks it against the FMUs' modelDescription.xml: files
  exist, connected variables exist with the right causality and type Real, parameters
  exist, are settable and have a value of the right type, shorthand connections match.

Connections carry Real values only. A variable name may contain dots (``a.b.c``): the
component is the part before the first dot.
"""

from __future__ import annotations

import copy
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import OrchestratorError

__all__ = [
    "ScenarioError",
    "Component",
    "Connection",
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
    "validate_scenario",
    "validate_against_fmus",
    "read_model_descriptions",
    "model_description",
    "expand_connections",
    "parameter_problem",
    "MASTERS",
    "OUTPUT_TIMES",
    "STEP_TOLERANCE",
]

MASTERS = ("gauss-seidel", "jacobi")
OUTPUT_TIMES = ("step_start", "step_end")
STEP_TOLERANCE = 1e-9
"""Largest deviation, in steps, of (stop - start) / step_size from a whole number."""

_TOP_KEYS = {"simulation", "components", "connections", "variants"}
_SIMULATION_KEYS = {"step_size", "stop_time", "start_time", "master", "order", "fmu_dir"}
_COMPONENT_KEYS = {"fmu", "output_time", "parameters"}
_CONNECTION_KEYS = {"from", "to"}
_VARIANT_KEYS = {"simulation", "components"}


class ScenarioError(OrchestratorError):
    """A scenario that cannot be read or is not valid (one-line message naming the file)."""


# --------------------------------------------------------------------------------------
# data model


@dataclass(frozen=True)
class Component:
    """One component (FMU instance) of a scenario."""

    name: str
    fmu: Path
    """Resolved path of the FMU file."""
    output_time: str = "step_end"
    parameters: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """One connection. ``source_var``/``target_var`` are ``None`` for the shorthand form."""

    source: str
    source_var: str | None
    target: str
    target_var: str | None

    @property
    def shorthand(self) -> bool:
        return self.source_var is None

    def __str__(self) -> str:
        if self.shorthand:
            return f"{self.source} -> {self.target}"
        return f"{self.source}.{self.source_var} -> {self.target}.{self.target_var}"


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build it with :func:`load_scenario` or :func:`scenario_from_dict`."""

    step_size: float
    stop_time: float
    start_time: float
    master: str
    order: tuple[str, ...]
    fmu_dir: Path | None
    components: Mapping[str, Component]
    connections: tuple[Connection, ...]
    base_dir: Path
    path: Path | None = None
    """The scenario file, if read from one."""
    variant: str | None = None
    """The variant applied by :meth:`with_variant`, if any."""
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    """The (variant-merged) data the scenario was built from."""

    @property
    def n_steps(self) -> int:
        """Number of communication steps N = round((stop - start) / h)."""
        return int(round((self.stop_time - self.start_time) / self.step_size))

    @property
    def variants(self) -> list[str]:
        """Names of the variants defined in the scenario."""
        return list(self.raw.get("variants", {}) or {})

    @property
    def label(self) -> str:
        """The scenario file (or ``<scenario>``), for messages."""
        return str(self.path) if self.path is not None else "<scenario>"

    def with_variant(self, name: str | None) -> Scenario:
        """The scenario with the variant ``name`` deep-merged in (``None``: unchanged)."""
        if name is None:
            return self
        if self.variant is not None:
            raise ScenarioError(f"{self.label}: variant '{self.variant}' already applied; "
                                f"apply variants to the base scenario")
        variants = self.raw.get("variants", {}) or {}
        if name not in variants:
            known = ", ".join(sorted(variants)) or "none"
            raise ScenarioError(f"{self.label}: unknown variant '{name}' (known: {known})")
        merged = _deep_merge(self.raw, variants[name])
        return _build(merged, self.base_dir, self.path, variant=name)


# --------------------------------------------------------------------------------------
# reading


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario file; raises :class:`ScenarioError`."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{path}: scenario file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: malformed TOML: {exc}") from None
    return scenario_from_dict(data, path.parent, path=path)


def scenario_from_dict(data: Mapping[str, Any], base_dir: str | os.PathLike = ".",
                       *, path: str | os.PathLike | None = None) -> Scenario:
    """Build a scenario from the parsed TOML data; raises :class:`ScenarioError` if invalid.

    ``base_dir`` is the folder relative ``fmu_dir``/``fmu`` paths are resolved against
    (the scenario file's folder); ``path`` only names the file in messages and metadata.
    """
    label = str(path) if path is not None else "<scenario>"
    problems = validate_scenario(data)
    if problems:
        raise ScenarioError(f"{label}: " + "; ".join(problems))
    return _build(copy.deepcopy(dict(data)), Path(base_dir).absolute(),
                  Path(path) if path is not None else None)


def _build(data: Mapping[str, Any], base_dir: Path, path: Path | None,
           variant: str | None = None) -> Scenario:
    label = str(path) if path is not None else "<scenario>"
    if variant is not None:
        problems = validate_scenario({k: v for k, v in data.items() if k != "variants"})
        if problems:
            raise ScenarioError(f"{label}: variant '{variant}': " + "; ".join(problems))
    sim = data["simulation"]
    fmu_dir = None
    if "fmu_dir" in sim:
        fmu_dir = Path(sim["fmu_dir"])
        if not fmu_dir.is_absolute():
            fmu_dir = base_dir / fmu_dir
    fmu_base = fmu_dir if fmu_dir is not None else base_dir
    components: dict[str, Component] = {}
    for name, table in data["components"].items():
        fmu = Path(table["fmu"])
        if not fmu.is_absolute():
            fmu = fmu_base / fmu
        components[name] = Component(name=name, fmu=fmu,
                                     output_time=table.get("output_time", "step_end"),
                                     parameters=dict(table.get("parameters", {}) or {}))
    order = tuple(sim.get("order", list(components)))
    connections = tuple(_parse_connection(c) for c in data.get("connections", []) or [])
    return Scenario(step_size=float(sim["step_size"]), stop_time=float(sim["stop_time"]),
                    start_time=float(sim.get("start_time", 0.0)),
                    master=sim.get("master", "gauss-seidel"), order=order, fmu_dir=fmu_dir,
                    components=components, connections=connections, base_dir=base_dir,
                    path=path, variant=variant, raw=data)


def _parse_connection(table: Mapping[str, Any]) -> Connection:
    src, dst = table["from"], table["to"]
    if "." not in src and "." not in dst:
        return Connection(src, None, dst, None)
    s_comp, s_var = src.split(".", 1)
    d_comp, d_var = dst.split(".", 1)
    return Connection(s_comp, s_var, d_comp, d_var)


def _deep_merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


# --------------------------------------------------------------------------------------
# stage 1: the scenario on its own


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _type_name(v: Any) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(v), type(v).__name__)


def validate_scenario(scenario: Scenario | Mapping[str, Any]) -> list[str]:
    """Problems of a scenario (a :class:`Scenario` or the parsed TOML data); ``[]`` = fine."""
    data = scenario.raw if isinstance(scenario, Scenario) else scenario
    problems: list[str] = []
    if not isinstance(data, Mapping):
        return [f"the scenario must be a table, not {_type_name(data)}"]
    _check_structure(data, problems)
    variants = data.get("variants")
    if isinstance(variants, Mapping) and not problems:
        for vname, override in variants.items():
            vproblems = _check_variant(override, data)
            if not vproblems:
                merged = _deep_merge(data, override)
                merged.pop("variants", None)
                vproblems = validate_scenario(merged)
            problems += [f"variant '{vname}': {p}" for p in vproblems]
    return problems


def _check_structure(data: Mapping[str, Any], problems: list[str]) -> None:
    for key in data:
        if key not in _TOP_KEYS:
            problems.append(f"unknown top-level key '{key}' (allowed: {', '.join(sorted(_TOP_KEYS))})")

    # [simulation]
    sim = data.get("simulation")
    if sim is None:
        problems.append("missing table [simulation]")
        sim = {}
    elif not isinstance(sim, Mapping):
        problems.append(f"[simulation] must be a table, not {_type_name(sim)}")
        sim = {}
    for key in sim:
        if key not in _SIMULATION_KEYS:
            problems.append(f"unknown key '{key}' in [simulation] "
                            f"(allowed: {', '.join(sorted(_SIMULATION_KEYS))})")
    times: dict[str, float] = {}
    for key, required in (("step_size", True), ("stop_time", True), ("start_time", False)):
        if key not in sim:
            if required:
                problems.append(f"missing key '{key}' in [simulation]")
            continue
        value = sim[key]
        if not _is_number(value):
            problems.append(f"[simulation] {key} must be a number, not {_type_name(value)}")
        elif not math.isfinite(value):
            problems.append(f"[simulation] {key} must be finite, not {value}")
        else:
            times[key] = float(value)
    start = times.get("start_time", 0.0) if ("start_time" in times or "start_time" not in sim) else None
    h = times.get("step_size")
    stop = times.get("stop_time")
    if h is not None and h <= 0:
        problems.append(f"[simulation] step_size must be > 0, not {h:g}")
        h = None
    if stop is not None and start is not None and stop <= start:
        problems.append(f"[simulation] stop_time ({stop:g}) must be greater than start_time ({start:g})")
    elif h is not None and stop is not None and start is not None:
        n = (stop - start) / h
        if abs(n - round(n)) > STEP_TOLERANCE * max(1.0, abs(n)):
            problems.append(f"[simulation] stop_time - start_time = {stop - start:g} s is not a whole "
                            f"number of steps of {h:g} s ({n:.12g} steps)")
    if "master" in sim:
        master = sim["master"]
        if not isinstance(master, str):
            problems.append(f"[simulation] master must be a string, not {_type_name(master)}")
        elif master not in MASTERS:
            problems.append(f"[simulation] unknown master '{master}' (allowed: {', '.join(MASTERS)})")
    if "fmu_dir" in sim and not isinstance(sim["fmu_dir"], str):
        problems.append(f"[simulation] fmu_dir must be a string, not {_type_name(sim['fmu_dir'])}")

    # [components]
    comps = data.get("components")
    names: list[str] = []
    if comps is None:
        problems.append("missing table [components]")
    elif not isinstance(comps, Mapping):
        problems.append(f"[components] must be a table, not {_type_name(comps)}")
    elif not comps:
        problems.append("[components] is empty")
    else:
        for name, table in comps.items():
            names.append(name)
            where = f"[components.{name}]"
            if not name or "." in name:
                problems.append(f"invalid component name '{name}' (no dots allowed)")
            if not isinstance(table, Mapping):
                problems.append(f"{where} must be a table, not {_type_name(table)}")
                continue
            for key in table:
                if key not in _COMPONENT_KEYS:
                    problems.append(f"unknown key '{key}' in {where} "
                                    f"(allowed: {', '.join(sorted(_COMPONENT_KEYS))})")
            if "fmu" not in table:
                problems.append(f"missing key 'fmu' in {where}")
            elif not isinstance(table["fmu"], str):
                problems.append(f"{where} fmu must be a string, not {_type_name(table['fmu'])}")
            if "output_time" in table:
                ot = table["output_time"]
                if not isinstance(ot, str):
                    problems.append(f"{where} output_time must be a string, not {_type_name(ot)}")
                elif ot not in OUTPUT_TIMES:
                    problems.append(f"{where} unknown output_time '{ot}' "
                                    f"(allowed: {', '.join(OUTPUT_TIMES)})")
            params = table.get("parameters", {})
            if not isinstance(params, Mapping):
                problems.append(f"{where} parameters must be a table, not {_type_name(params)}")
            else:
                for pname, value in params.items():
                    if not isinstance(value, (bool, int, float, str)):
                        problems.append(f"{where} parameter '{pname}' must be a number, boolean "
                                        f"or string, not {_type_name(value)}")
    known = set(names)

    # order
    if "order" in sim:
        order = sim["order"]
        if not isinstance(order, list) or not all(isinstance(o, str) for o in order):
            problems.append("[simulation] order must be an array of component names")
        elif known:
            unknown = [o for o in order if o not in known]
            missing = [n for n in names if n not in order]
            dupes = sorted({o for o in order if order.count(o) > 1})
            if unknown:
                problems.append(f"[simulation] order names unknown components: {', '.join(unknown)}")
            if missing:
                problems.append(f"[simulation] order is missing components: {', '.join(missing)}")
            if dupes:
                problems.append(f"[simulation] order names components more than once: {', '.join(dupes)}")

    # [[connections]]
    conns = data.get("connections", [])
    if not isinstance(conns, list):
        problems.append(f"connections must be an array of tables ([[connections]]), not {_type_name(conns)}")
        conns = []
    driven: dict[tuple[str, str], int] = {}
    for i, table in enumerate(conns, start=1):
        where = f"connection #{i}"
        if not isinstance(table, Mapping):
            problems.append(f"{where} must be a table, not {_type_name(table)}")
            continue
        for key in table:
            if key not in _CONNECTION_KEYS:
                problems.append(f"unknown key '{key}' in {where} (allowed: from, to)")
        ends = {}
        for key in ("from", "to"):
            if key not in table:
                problems.append(f"missing key '{key}' in {where}")
            elif not isinstance(table[key], str):
                problems.append(f"{where} '{key}' must be a string, not {_type_name(table[key])}")
            else:
                ends[key] = table[key]
        if len(ends) != 2:
            continue
        where = f"{where} ({ends['from']} -> {ends['to']})"
        dotted = ["." in ends["from"], "." in ends["to"]]
        if any(dotted) and not all(dotted):
            bad = [k for k, d in zip(("from", "to"), dotted) if not d]
            problems.append(f"{where}: '{bad[0]}' must have the form component.variable "
                            f"(or both ends bare component names for the shorthand)")
            continue
        parts = {}
        for key in ("from", "to"):
            comp, _, var = ends[key].partition(".")
            if all(dotted) and (not comp or not var):
                problems.append(f"{where}: '{key}' must have the form component.variable")
                comp = None
            parts[key] = (comp, var)
            if comp and known and comp not in known:
                problems.append(f"{where}: unknown component '{comp}'")
        (s_comp, _), (d_comp, d_var) = parts["from"], parts["to"]
        if s_comp and d_comp and s_comp == d_comp and s_comp in known:
            problems.append(f"{where}: a component cannot be connected to itself")
        if all(dotted) and d_comp and d_var:
            driven[(d_comp, d_var)] = driven.get((d_comp, d_var), 0) + 1
    for (comp, var), count in driven.items():
        if count > 1:
            problems.append(f"input {comp}.{var} is driven by {count} connections")

    # [variants] (their content is checked by validate_scenario)
    variants = data.get("variants")
    if variants is not None:
        if not isinstance(variants, Mapping):
            problems.append(f"[variants] must be a table, not {_type_name(variants)}")
        else:
            for vname, override in variants.items():
                if not isinstance(override, Mapping):
                    problems.append(f"[variants.{vname}] must be a table, not {_type_name(override)}")


def _check_variant(override: Mapping[str, Any], data: Mapping[str, Any]) -> list[str]:
    problems = []
    for key in override:
        if key not in _VARIANT_KEYS:
            problems.append(f"unknown key '{key}' (a variant may override: "
                            f"{', '.join(sorted(_VARIANT_KEYS))})")
    comps = override.get("components", {})
    if not isinstance(comps, Mapping):
        problems.append(f"components must be a table, not {_type_name(comps)}")
        return problems
    for name in comps:
        if name not in data.get("components", {}):
            problems.append(f"unknown component '{name}' (a variant cannot add components)")
    return problems


# --------------------------------------------------------------------------------------
# stage 2: against the FMUs


def read_model_descriptions(scenario: Scenario) -> tuple[dict[str, Any], list[str]]:
    """Read each component's modelDescription.xml (``fmpy.read_model_description``).

    Returns ``(descriptions, problems)``; a component whose FMU is missing or unreadable is
    absent from ``descriptions`` and named in ``problems``.
    """
    descriptions: dict[str, Any] = {}
    problems: list[str] = []
    for name, comp in scenario.components.items():
        if not comp.fmu.is_file():
            problems.append(f"component '{name}': FMU file not found: {comp.fmu}")
            continue
        try:
            md = model_description(comp.fmu)
        except Exception as exc:  # noqa: BLE001 - any unreadable archive is a problem
            problems.append(f"component '{name}': cannot read the modelDescription of "
                            f"{comp.fmu}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
            continue
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            problems.append(f"component '{name}': {comp.fmu} is not an FMI 2.0 Co-Simulation FMU")
            continue
        descriptions[name] = md
    return descriptions, problems


#: Model descriptions read by this process, by (FMU path, modification time, size).
_DESCRIPTIONS: dict[tuple[str, int, int], Any] = {}


def model_description(fmu: str | os.PathLike) -> Any:
    """``fmpy.read_model_description`` of ``fmu``, read once per process while the file is
    unchanged, without fmpy's schema validation (the FMU's own conformance is ``fmpy
    validate``'s business; pythonfmu's defaults would otherwise make perfectly usable FMUs
    unloadable). The result is shared: treat it as read-only.
    """
    from fmpy import read_model_description

    path = Path(fmu).resolve()
    stat = path.stat()
    key = (str(path), stat.st_mtime_ns, stat.st_size)
    md = _DESCRIPTIONS.get(key)
    if md is None:
        md = _DESCRIPTIONS[key] = read_model_description(str(path), validate=False)
    return md


def expand_connections(scenario: Scenario, model_descriptions: Mapping[str, Any]
                       ) -> list[tuple[str, str, str, str]]:
    """All connections as ``(source, output, target, input)``, shorthands expanded.

    A shorthand pairs every Real output of the source with the Real input of the target
    that has the same name, in the order of the source's modelDescription.
    """
    out = []
    for conn in scenario.connections:
        if not conn.shorthand:
            out.append((conn.source, conn.source_var, conn.target, conn.target_var))
            continue
        src, dst = model_descriptions.get(conn.source), model_descriptions.get(conn.target)
        if src is None or dst is None:
            continue
        inputs = {v.name for v in dst.modelVariables if v.causality == "input" and v.type == "Real"}
        for v in src.modelVariables:
            if v.causality == "output" and v.type == "Real" and v.name in inputs:
                out.append((conn.source, v.name, conn.target, v.name))
    return out


_PARAM_TYPES = {
    "Real": (lambda v: _is_number(v), "a number"),
    "Integer": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "Enumeration": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "Boolean": (lambda v: isinstance(v, bool), "a boolean"),
    "String": (lambda v: isinstance(v, str), "a string"),
}


def parameter_problem(component: str, variables: Mapping[str, Any], name: str, value: Any,
                      fmu_name: str = "the FMU") -> str | None:
    """Why ``value`` cannot be set as parameter ``name`` of ``component`` (``None``: it can).

    ``variables`` maps variable names to ``fmpy`` ScalarVariable objects.
    """
    v = variables.get(name)
    if v is None:
        return f"component '{component}': parameter '{name}' is not a variable of {fmu_name}"
    if v.causality not in ("parameter", "input"):
        return (f"component '{component}': '{name}' has causality {v.causality}, "
                f"not parameter (or input): it cannot be set")
    if v.variability == "constant":
        return f"component '{component}': '{name}' is a constant and cannot be set"
    check, wanted = _PARAM_TYPES.get(v.type, (lambda _v: False, f"a {v.type}"))
    if not check(value):
        return (f"component '{component}': parameter '{name}' is {v.type}, so its value "
                f"must be {wanted}, not {_type_name(value)} {value!r}")
    return None


def validate_against_fmus(scenario: Scenario, model_descriptions: Mapping[str, Any] | None = None
                          ) -> list[str]:
    """Problems of ``scenario`` against its FMUs; ``[]`` = fine.

    ``model_descriptions`` maps component names to ``fmpy`` ModelDescription objects; when
    ``None`` they are read from the FMU files (missing files are reported as problems).
    """
    problems: list[str] = []
    if model_descriptions is None:
        model_descriptions, problems = read_model_descriptions(scenario)
    else:
        for name, comp in scenario.components.items():
            if name not in model_descriptions:
                problems.append(f"component '{name}': no modelDescription (FMU file {comp.fmu})")

    variables = {name: {v.name: v for v in md.modelVariables}
                 for name, md in model_descriptions.items()}

    # parameters
    for name, comp in scenario.components.items():
        if name not in variables:
            continue
        for pname, value in comp.parameters.items():
            problem = parameter_problem(name, variables[name], pname, value, comp.fmu.name)
            if problem:
                problems.append(problem)

    # connections
    for conn in scenario.connections:
        if conn.source not in variables or conn.target not in variables:
            continue
        if conn.shorthand:
            continue
        for comp, var, causality in ((conn.source, conn.source_var, "output"),
                                     (conn.target, conn.target_var, "input")):
            v = variables[comp].get(var)
            if v is None:
                problems.append(f"connection {conn}: '{comp}' has no variable '{var}'")
            elif v.causality != causality:
                problems.append(f"connection {conn}: {comp}.{var} has causality {v.causality}, "
                                f"not {causality}")
            elif v.type != "Real":
                problems.append(f"connection {conn}: {comp}.{var} is {v.type}; only Real "
                                f"variables can be connected")
    expanded = expand_connections(scenario, model_descriptions)
    for conn in scenario.connections:
        if not conn.shorthand or conn.source not in variables or conn.target not in variables:
            continue
        if not any(s == conn.source and d == conn.target and sv == dv
                   for s, sv, d, dv in expanded):
            problems.append(f"connection {conn}: no output of '{conn.source}' has the name of a "
                            f"Real input of '{conn.target}'")
        outs = {v.name: v for v in model_descriptions[conn.source].modelVariables
                if v.causality == "output"}
        for v in model_descriptions[conn.target].modelVariables:
            o = outs.get(v.name)
            if v.causality == "input" and o is not None and (o.type != "Real" or v.type != "Real"):
                problems.append(f"connection {conn}: {conn.source}.{v.name} ({o.type}) -> "
                                f"{conn.target}.{v.name} ({v.type}) skipped: only Real "
                                f"variables can be connected")
    driven: dict[tuple[str, str], list[str]] = {}
    for s, sv, d, dv in expanded:
        driven.setdefault((d, dv), []).append(f"{s}.{sv}")
    for (d, dv), sources in driven.items():
        if len(sources) > 1:
            problems.append(f"input {d}.{dv} is driven more than once (by {', '.join(sources)})")
    return problems

