"""Stage 1 of the scenario validation: the parsed scenario data on its own, without the FMUs.

:func:`structure_problems` checks every section (``[simulation]``, ``[components]``, the
order, ``[[connections]]``, ``[variants]``) and then every variant merged into the base;
:func:`orchestrator.scenario.validate_scenario` is its public face. Problems are one-line
strings naming the section; an empty list means the data is valid. The bounds a scenario is
held to are here: the time grid (:data:`MIN_STEP_SIZE`, :data:`MAX_STEPS`), the component
names (:data:`COMPONENT_NAME_RULE`) and the data's nesting (:data:`MAX_DEPTH`). Stage 2,
against the FMUs' model descriptions, is :mod:`orchestrator.fmu_validation`.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Collection, Mapping, Sequence
from typing import Any

__all__ = ["COMPONENT_NAME_RULE", "MASTERS", "MAX_DEPTH", "MAX_NAME_LENGTH", "MAX_STEPS", "MIN_STEP_SIZE",
           "OUTPUT_TIMES", "STEP_TOLERANCE", "deep_merge", "is_number", "nested_deeper_than",
           "structure_problems", "time_grid_problems", "type_name"]

MASTERS = ("gauss-seidel", "jacobi")
OUTPUT_TIMES = ("step_start", "step_end")
STEP_TOLERANCE = 1e-9
"""Largest deviation, in steps, of (stop - start) / step_size from a whole number."""
MIN_STEP_SIZE = 1e-9
"""The smallest communication step [s]: a nanosecond.

The SSP export writes the step as whole nanoseconds (:func:`orchestrator.ssp.step_size_nanoseconds`)
for the importers that count time in them, and the sampled-data blocks this master runs step
at milliseconds; a step under a nanosecond is a slip of units, refused before it is run.
"""
MAX_STEPS = 10_000_000
"""The most communication steps N = (stop - start) / step_size of one co-simulation.

The master records every output at every step, in memory (8 bytes per output and step): at
10^7 steps the robot system's ~70 outputs take 5.6 GB, and its ~150 µs per step (pythonfmu
FMUs) 25 minutes of stepping, for 28 hours of simulated time at its 10 ms step; a longer
grid is a mistake (a step or stop time in the wrong unit), refused before it is run.
"""
MAX_DEPTH = 32
"""The deepest nesting of tables and arrays in a scenario's data.

The deepest value a scenario has is six levels down (``variants.<v>.components.<c>.parameters.<p>``);
the bound keeps the copies and merges of the data (recursive) far from Python's recursion limit.
"""
MAX_NAME_LENGTH = 64
COMPONENT_NAME_RULE = (f"a component name is 1 to {MAX_NAME_LENGTH} ASCII letters, digits, '_' or '-', "
                       "beginning with a letter or '_'")
"""The rule a component's name follows: it is the FMU instance's name (pythonfmu's FMUs crash on
one that is not ASCII), its working folder's (no ``/``, ``..`` or over-long file names) and its
result columns' prefix (no dot: ``component.variable``)."""
_COMPONENT_NAME = re.compile(rf"[A-Za-z_][A-Za-z0-9_-]{{0,{MAX_NAME_LENGTH - 1}}}")

_TOP_KEYS = {"simulation", "components", "connections", "variants"}
_SIMULATION_KEYS = {"step_size", "stop_time", "start_time", "master", "order", "fmu_dir"}
_COMPONENT_KEYS = {"fmu", "output_time", "parameters"}
_CONNECTION_KEYS = {"from", "to"}
_VARIANT_KEYS = {"simulation", "components"}


def is_number(value: Any) -> bool:
    """Whether a parsed TOML value is an int or a float (a bool is not a number here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def type_name(value: Any) -> str:
    """The TOML name of the type of a parsed value (``"table"``, ``"array"``, ...), for messages."""
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


def deep_merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of ``base`` with ``override`` merged in (how a variant applies).

    Parameters
    ----------
    base, override : Mapping
        Scenario data; tables merge key by key, any other value of ``override`` replaces.

    Returns
    -------
    dict
        The merged data (``base`` and ``override`` are not changed).
    """
    out = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def structure_problems(data: Any) -> list[str]:
    """The problems of parsed scenario data (the base and every variant); ``[]`` = fine.

    Parameters
    ----------
    data : Any
        The parsed TOML data of a scenario.

    Returns
    -------
    list of str
        One-line problems, a variant's prefixed with ``variant '<name>': ``.
    """
    if not isinstance(data, Mapping):
        return [f"the scenario must be a table, not {type_name(data)}"]
    if nested_deeper_than(data, MAX_DEPTH):  # before anything copies or merges the data
        return [f"the scenario nests tables and arrays more than {MAX_DEPTH} levels deep (a scenario's values "
                "are at most 6 levels down: variants.<v>.components.<c>.parameters.<p>)"]
    problems = _section_problems(data)
    variants = data.get("variants")
    if isinstance(variants, Mapping) and not problems:
        for vname, override in variants.items():
            vproblems = _variant_problems(override, data)
            if not vproblems:
                merged = deep_merge(data, override)
                merged.pop("variants", None)
                vproblems = structure_problems(merged)
            problems += [f"variant '{vname}': {p}" for p in vproblems]
    return problems


def nested_deeper_than(data: Any, limit: int) -> bool:
    """Whether tables and arrays nest in ``data`` more than ``limit`` levels deep (a table alone: 1).

    Iterative: a structure of any depth is measured without recursion, up to ``limit + 1``.

    Parameters
    ----------
    data : Any
        Parsed TOML data.
    limit : int
        The deepest nesting allowed.

    Returns
    -------
    bool
    """
    pending = [(data, 1)]
    while pending:
        value, depth = pending.pop()
        children = value.values() if isinstance(value, Mapping) else value if isinstance(value, list) else None
        if children is not None:
            if depth > limit:
                return True
            pending += [(child, depth + 1) for child in children]
    return False


# --------------------------------------------------------------------------------------
# shared shapes of the checks


def _type_problem(what: str, value: Any, wanted: str) -> str:
    return f"{what} must be {wanted}, not {type_name(value)}"


def _unknown_keys(table: Mapping[str, Any], allowed: Collection[str], *, where: str = "",
                  key: str = "key", listing: str = "allowed") -> list[str]:
    """``unknown <key> 'x'<where> (<listing>: a, b)`` for every key of ``table`` not in ``allowed``."""
    return [f"unknown {key} '{name}'{where} ({listing}: {', '.join(sorted(allowed))})"
            for name in table if name not in allowed]


def _choice_problems(where: str, key: str, value: Any, allowed: Sequence[str]) -> list[str]:
    """A string setting that must be one of ``allowed``."""
    if not isinstance(value, str):
        return [_type_problem(f"{where} {key}", value, "a string")]
    if value not in allowed:
        return [f"{where} unknown {key} '{value}' (allowed: {', '.join(allowed)})"]
    return []


def _required_table(data: Mapping[str, Any], name: str) -> tuple[Mapping[str, Any], list[str]]:
    """The table ``[name]`` of ``data`` (``{}`` when missing or not a table) and its problem."""
    value = data.get(name)
    if value is None:
        return {}, [f"missing table [{name}]"]
    if not isinstance(value, Mapping):
        return {}, [_type_problem(f"[{name}]", value, "a table")]
    return value, []


# --------------------------------------------------------------------------------------
# one checker per section


def _section_problems(data: Mapping[str, Any]) -> list[str]:
    problems = _unknown_keys(data, _TOP_KEYS, key="top-level key")
    sim, missing = _required_table(data, "simulation")
    problems += missing + _simulation_problems(sim)
    names, component_problems = _components_problems(data)
    problems += component_problems
    problems += _order_problems(sim, names)
    problems += _connections_problems(data.get("connections", []), set(names))
    problems += _variants_table_problems(data.get("variants"))
    return problems


def _simulation_problems(sim: Mapping[str, Any]) -> list[str]:
    """``[simulation]``: its keys, the time grid, the master and ``fmu_dir`` (not the order)."""
    problems = _unknown_keys(sim, _SIMULATION_KEYS, where=" in [simulation]")
    times: dict[str, float] = {}
    for key, required in (("step_size", True), ("stop_time", True), ("start_time", False)):
        if key not in sim:
            if required:
                problems.append(f"missing key '{key}' in [simulation]")
            continue
        value = sim[key]
        if not is_number(value):
            problems.append(_type_problem(f"[simulation] {key}", value, "a number"))
        elif not math.isfinite(value):
            problems.append(f"[simulation] {key} must be finite, not {value}")
        else:
            times[key] = float(value)
    start = times.get("start_time", 0.0) if ("start_time" in times or "start_time" not in sim) else None
    problems += time_grid_problems(start, times.get("step_size"), times.get("stop_time"))
    if "master" in sim:
        problems += _choice_problems("[simulation]", "master", sim["master"], MASTERS)
    if "fmu_dir" in sim and not isinstance(sim["fmu_dir"], str):
        problems.append(_type_problem("[simulation] fmu_dir", sim["fmu_dir"], "a string"))
    return problems


def time_grid_problems(start: float | None, step: float | None, stop: float | None) -> list[str]:
    """The problems of ``[simulation]``'s start_time, step_size and stop_time [s] (``None``: not checked).

    A step of :data:`MIN_STEP_SIZE` or more; a stop time a whole number of steps, at most :data:`MAX_STEPS`, on.
    """
    problems = []
    if step is not None and step <= 0:
        problems.append(f"[simulation] step_size must be > 0, not {step:g}")
        step = None
    elif step is not None and step < MIN_STEP_SIZE:
        problems.append(f"[simulation] step_size {step:g} s is below the smallest step the master runs, "
                        f"{MIN_STEP_SIZE:g} s (a nanosecond): give the step in seconds")
        step = None
    if stop is not None and start is not None and stop <= start:
        problems.append(f"[simulation] stop_time ({stop:g}) must be greater than start_time ({start:g})")
    elif step is not None and stop is not None and start is not None:
        n = (stop - start) / step
        if not n <= MAX_STEPS + 0.5:  # also an infinite n: a span beyond the largest float
            problems.append(f"[simulation] stop_time - start_time = {stop - start:g} s is {n:.3g} steps of "
                            f"{step:g} s, more than the {MAX_STEPS} steps a co-simulation may have: "
                            f"shorten the time span or lengthen step_size")
        elif abs(n - round(n)) > STEP_TOLERANCE * max(1.0, abs(n)):
            problems.append(f"[simulation] stop_time - start_time = {stop - start:g} s is not a whole "
                            f"number of steps of {step:g} s ({n:.12g} steps)")
    return problems


def _components_problems(data: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    """``[components]``: ``(component names, problems)``."""
    comps, problems = _required_table(data, "components")
    if not problems and not comps:
        problems.append("[components] is empty")
    names = []
    for name, table in comps.items():
        names.append(name)
        problems += _component_problems(name, table)
    return names, problems


def _component_problems(name: str, table: Any) -> list[str]:
    shown = _shown_name(name)
    where = f"[components.{shown}]"
    problems = []
    if not _COMPONENT_NAME.fullmatch(name):
        problems.append(f"invalid component name '{shown}': {COMPONENT_NAME_RULE}")
    if not isinstance(table, Mapping):
        return problems + [_type_problem(where, table, "a table")]
    problems += _unknown_keys(table, _COMPONENT_KEYS, where=f" in {where}")
    if "fmu" not in table:
        problems.append(f"missing key 'fmu' in {where}")
    elif not isinstance(table["fmu"], str):
        problems.append(_type_problem(f"{where} fmu", table["fmu"], "a string"))
    if "output_time" in table:
        problems += _choice_problems(where, "output_time", table["output_time"], OUTPUT_TIMES)
    params = table.get("parameters", {})
    if not isinstance(params, Mapping):
        problems.append(_type_problem(f"{where} parameters", params, "a table"))
        return problems
    for pname, value in params.items():
        if not isinstance(value, (bool, int, float, str)):
            problems.append(_type_problem(f"{where} parameter '{pname}'", value,
                                          "a number, boolean or string"))
    return problems


def _shown_name(name: str) -> str:
    """A name as a message shows it: its unprintable characters escaped, a long one cut."""
    shown = name if name.isprintable() else repr(name)[1:-1]
    return shown if len(shown) <= 2 * MAX_NAME_LENGTH else f"{shown[:MAX_NAME_LENGTH]}... ({len(name)} characters)"


def _order_problems(sim: Mapping[str, Any], names: list[str]) -> list[str]:
    """``[simulation] order``: every component once (checked when the components are known)."""
    if "order" not in sim:
        return []
    order = sim["order"]
    if not isinstance(order, list) or not all(isinstance(o, str) for o in order):
        return ["[simulation] order must be an array of component names"]
    if not names:
        return []
    problems = []
    unknown = [o for o in order if o not in names]
    missing = [n for n in names if n not in order]
    dupes = sorted({o for o in order if order.count(o) > 1})
    if unknown:
        problems.append(f"[simulation] order names unknown components: {', '.join(unknown)}")
    if missing:
        problems.append(f"[simulation] order is missing components: {', '.join(missing)}")
    if dupes:
        problems.append(f"[simulation] order names components more than once: {', '.join(dupes)}")
    return problems


def _connections_problems(conns: Any, known: set[str]) -> list[str]:
    """``[[connections]]``: each connection, and no input driven twice."""
    if not isinstance(conns, list):
        return [_type_problem("connections", conns, "an array of tables ([[connections]])")]
    problems: list[str] = []
    driven: dict[tuple[str, str], int] = {}
    for i, table in enumerate(conns, start=1):
        connection_problems, target = _connection_problems(f"connection #{i}", table, known)
        problems += connection_problems
        if target is not None:
            driven[target] = driven.get(target, 0) + 1
    for (comp, var), count in driven.items():
        if count > 1:
            problems.append(f"input {comp}.{var} is driven by {count} connections")
    return problems


def _connection_problems(where: str, table: Any, known: set[str]) -> tuple[list[str], tuple[str, str] | None]:
    """One connection: ``(problems, the (component, input) it drives or None)``."""
    if not isinstance(table, Mapping):
        return [_type_problem(where, table, "a table")], None
    problems = _unknown_keys(table, _CONNECTION_KEYS, where=f" in {where}")
    ends = {}
    for key in ("from", "to"):
        if key not in table:
            problems.append(f"missing key '{key}' in {where}")
        elif not isinstance(table[key], str):
            problems.append(_type_problem(f"{where} '{key}'", table[key], "a string"))
        else:
            ends[key] = table[key]
    if len(ends) != 2:
        return problems, None
    where = f"{where} ({ends['from']} -> {ends['to']})"
    dotted = ["." in ends["from"], "." in ends["to"]]
    if any(dotted) and not all(dotted):
        bad = [k for k, d in zip(("from", "to"), dotted) if not d]
        problems.append(f"{where}: '{bad[0]}' must have the form component.variable "
                        f"(or both ends bare component names for the shorthand)")
        return problems, None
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
    target = (d_comp, d_var) if all(dotted) and d_comp and d_var else None
    return problems, target


def _variants_table_problems(variants: Any) -> list[str]:
    """``[variants]``: a table of tables (their content is checked by :func:`structure_problems`)."""
    if variants is None:
        return []
    if not isinstance(variants, Mapping):
        return [_type_problem("[variants]", variants, "a table")]
    return [_type_problem(f"[variants.{vname}]", override, "a table")
            for vname, override in variants.items() if not isinstance(override, Mapping)]


def _variant_problems(override: Mapping[str, Any], data: Mapping[str, Any]) -> list[str]:
    """What a variant may not do: other keys than ``simulation``/``components``, new components."""
    problems = _unknown_keys(override, _VARIANT_KEYS, listing="a variant may override")
    comps = override.get("components", {})
    if not isinstance(comps, Mapping):
        return problems + [_type_problem("components", comps, "a table")]
    problems += [f"unknown component '{name}' (a variant cannot add components)"
                 for name in comps if name not in data.get("components", {})]
    return problems
