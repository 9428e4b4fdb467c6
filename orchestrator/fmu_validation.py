"""Stage 2 of the scenario validation: a scenario against its FMUs' model descriptions.

:func:`read_model_descriptions` reads each component's ``modelDescription.xml`` (cached per
process by :func:`model_description`), :func:`validate_against_fmus` checks the scenario
against them (connected variables exist with the right causality and type Real,
parameters exist, are settable and have a value of the right type (an Integer's within 32
bits), shorthand connections
match), :func:`expand_connections` lists the connections as the master runs them.
:func:`orchestrator.scenario.checked_model_descriptions` combines the first two and raises.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import one_line
from .validation import is_number, type_name

if TYPE_CHECKING:
    from .scenario import Scenario

__all__ = ["expand_connections", "model_description", "parameter_problem", "parameters_problems",
           "read_model_descriptions", "validate_against_fmus"]


def read_model_descriptions(scenario: Scenario) -> tuple[dict[str, Any], list[str]]:
    """Read each component's modelDescription.xml (``fmpy.read_model_description``).

    Parameters
    ----------
    scenario : Scenario
        The scenario whose components' FMUs are read.

    Returns
    -------
    descriptions : dict
        Component name -> ``fmpy`` ModelDescription; a component whose FMU is missing,
        unreadable or not an FMI 2.0 Co-Simulation FMU is absent.
    problems : list of str
        One line per absent component.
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
            problems.append(f"component '{name}': cannot read the modelDescription of {comp.fmu}: {one_line(exc)}")
            continue
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            problems.append(f"component '{name}': {comp.fmu} is not an FMI 2.0 Co-Simulation FMU")
            continue
        descriptions[name] = md
    return descriptions, problems


#: Model descriptions read by this process, by (FMU path, modification time, size).
_DESCRIPTIONS: dict[tuple[str, int, int], Any] = {}


def model_description(fmu: str | os.PathLike) -> Any:
    """``fmpy.read_model_description`` of ``fmu``, read once per process while the file is unchanged.

    fmpy's schema validation is skipped (the FMU's own conformance is ``fmpy validate``'s
    business; pythonfmu's defaults would otherwise make perfectly usable FMUs unloadable).

    Parameters
    ----------
    fmu : path-like
        The ``.fmu`` file.

    Returns
    -------
    fmpy.model_description.ModelDescription
        Shared between callers: treat it as read-only.

    Raises
    ------
    OSError
        If the file cannot be found (any error of fmpy's reader passes through too).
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

    Parameters
    ----------
    scenario : Scenario
        The scenario whose connections are listed.
    model_descriptions : Mapping
        Component name -> ``fmpy`` ModelDescription; a shorthand whose source or target is
        missing gives no connection.

    Returns
    -------
    list of tuple of str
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


#: The range of an ``fmi2Integer`` (a C ``int``): a larger value would wrap when set.
FMI2_INTEGER_MIN, FMI2_INTEGER_MAX = -(2**31), 2**31 - 1

_PARAM_TYPES = {
    "Real": (is_number, "a number"),
    "Integer": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "Enumeration": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "Boolean": (lambda v: isinstance(v, bool), "a boolean"),
    "String": (lambda v: isinstance(v, str), "a string"),
}


def parameter_problem(component: str, variables: Mapping[str, Any], name: str, value: Any,
                      fmu_name: str = "the FMU") -> str | None:
    """Why ``value`` cannot be set as parameter ``name`` of ``component``.

    Parameters
    ----------
    component : str
        The component's name (for the message).
    variables : Mapping
        Variable name -> ``fmpy`` ScalarVariable of the component's FMU.
    name : str
        The parameter.
    value : Any
        The value to set.
    fmu_name : str, optional
        The FMU, for the message.

    Returns
    -------
    str or None
        The problem in one line, ``None`` if the value can be set.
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
                f"must be {wanted}, not {type_name(value)} {value!r}")
    if v.type in ("Integer", "Enumeration") and not FMI2_INTEGER_MIN <= value <= FMI2_INTEGER_MAX:
        return (f"component '{component}': parameter '{name}' is {v.type}, a 32-bit fmi2Integer, so its "
                f"value must be in [{FMI2_INTEGER_MIN}, {FMI2_INTEGER_MAX}], not {value}")
    return None


def parameters_problems(component: str, variables: Mapping[str, Any], values: Mapping[str, Any],
                        fmu_name: str = "the FMU") -> list[str]:
    """:func:`parameter_problem` of each of ``values``.

    Parameters
    ----------
    component, variables, fmu_name
        As :func:`parameter_problem`.
    values : Mapping
        Parameter name -> value.

    Returns
    -------
    list of str
        One-line problems, in the order of ``values``.
    """
    problems = (parameter_problem(component, variables, name, value, fmu_name) for name, value in values.items())
    return [p for p in problems if p]


def validate_against_fmus(scenario: Scenario, model_descriptions: Mapping[str, Any] | None = None
                          ) -> list[str]:
    """Problems of ``scenario`` against its FMUs; ``[]`` = fine.

    Parameters
    ----------
    scenario : Scenario
        The scenario to check.
    model_descriptions : Mapping, optional
        Component name -> ``fmpy`` ModelDescription; when ``None`` they are read from the
        FMU files (missing files are reported as problems).

    Returns
    -------
    list of str
        One-line problems.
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
    problems += _parameters_problems(scenario, variables)
    problems += _explicit_connections_problems(scenario, variables)
    expanded = expand_connections(scenario, model_descriptions)
    problems += _shorthand_problems(scenario, model_descriptions, expanded)
    driven: dict[tuple[str, str], list[str]] = {}
    for s, sv, d, dv in expanded:
        driven.setdefault((d, dv), []).append(f"{s}.{sv}")
    for (d, dv), sources in driven.items():
        if len(sources) > 1:
            problems.append(f"input {d}.{dv} is driven more than once (by {', '.join(sources)})")
    return problems


def _parameters_problems(scenario: Scenario, variables: Mapping[str, Mapping[str, Any]]) -> list[str]:
    problems = []
    for name, comp in scenario.components.items():
        if name in variables:
            problems += parameters_problems(name, variables[name], comp.parameters, comp.fmu.name)
    return problems


def _explicit_connections_problems(scenario: Scenario, variables: Mapping[str, Mapping[str, Any]]) -> list[str]:
    problems = []
    for conn in scenario.connections:
        if conn.source not in variables or conn.target not in variables or conn.shorthand:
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
    return problems


def _shorthand_problems(scenario: Scenario, model_descriptions: Mapping[str, Any],
                        expanded: list[tuple[str, str, str, str]]) -> list[str]:
    problems = []
    for conn in scenario.connections:
        if not conn.shorthand or conn.source not in model_descriptions or conn.target not in model_descriptions:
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
    return problems
