"""Scenario (system description) files: reading, variants and validation.

A scenario describes a co-simulation: the components (one FMU instance each) with their
parameters and ``output_time``, the connections (Real values only: ``component.variable``
ends, or a shorthand between two components), the ``[simulation]`` settings (step, start
and stop time, master, order, ``fmu_dir``) and named variants deep-merged over the base.
:func:`load_scenario` reads the TOML file (:func:`read_scenario_file`; :func:`scenario_from_dict`
parsed data) into a :class:`Scenario`. Validation has two stages returning one-line problems:
:func:`validate_scenario` on its own (:mod:`orchestrator.validation`) and
:func:`validate_against_fmus` against the FMUs (:mod:`orchestrator.fmu_validation`);
:func:`checked_model_descriptions` runs the second and raises. All are importable here.

See docs/architecture.md, section 'Scenario files'.
"""

from __future__ import annotations

import copy
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import OrchestratorError
from .fmu_validation import (
    expand_connections,
    model_description,
    parameter_problem,
    parameters_problems,
    read_model_descriptions,
    validate_against_fmus,
)
from .validation import MASTERS, MAX_DEPTH, OUTPUT_TIMES, STEP_TOLERANCE, deep_merge, structure_problems

__all__ = [
    "ScenarioError",
    "Component",
    "Connection",
    "Scenario",
    "load_scenario",
    "read_scenario_file",
    "scenario_from_dict",
    "validate_scenario",
    "validate_against_fmus",
    "checked_model_descriptions",
    "read_model_descriptions",
    "model_description",
    "expand_connections",
    "parameter_problem",
    "parameters_problems",
    "MASTERS",
    "OUTPUT_TIMES",
    "STEP_TOLERANCE",
]


class ScenarioError(OrchestratorError):
    """A scenario that cannot be read or is not valid (one-line message naming the file).

    Parameters
    ----------
    message : str
        The one-line message.
    problems : sequence of str, optional
        The individual problems the message lists, when it lists some.
    """

    def __init__(self, message: str, problems: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.problems = list(problems)


# --------------------------------------------------------------------------------------
# data model


@dataclass(frozen=True)
class Component:
    """One component (FMU instance) of a scenario.

    Parameters
    ----------
    name : str
        The instance name.
    fmu : Path
        Resolved path of the FMU file.
    output_time : str
        ``"step_end"`` (default) or ``"step_start"``: to which communication point the
        outputs read after ``doStep(t_k, step)`` belong (``t_k + step`` or ``t_k``).
    parameters : Mapping
        Start values set before initialisation, by variable name.
    """

    name: str
    fmu: Path
    output_time: str = "step_end"
    parameters: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """One connection. ``source_var``/``target_var`` are ``None`` for the shorthand form.

    Parameters
    ----------
    source, target : str
        The components.
    source_var, target_var : str or None
        The output of ``source`` driving the input of ``target`` (``None``: every Real
        output of ``source`` drives the Real input of ``target`` of the same name).
    """

    source: str
    source_var: str | None
    target: str
    target_var: str | None

    @property
    def shorthand(self) -> bool:
        """Whether this is the shorthand form (both ends bare component names)."""
        return self.source_var is None

    def __str__(self) -> str:
        if self.shorthand:
            return f"{self.source} -> {self.target}"
        return f"{self.source}.{self.source_var} -> {self.target}.{self.target_var}"


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build it with :func:`load_scenario` or :func:`scenario_from_dict`.

    Parameters
    ----------
    step_size, stop_time, start_time : float
        The communication step and the time span [s].
    master : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    order : tuple of str
        The Gauss-Seidel order, also the order of the life-cycle calls.
    fmu_dir : Path or None
        The folder relative FMU paths were resolved against, if the scenario sets one.
    components : Mapping
        Name -> :class:`Component`, in the file's order.
    connections : tuple of Connection
    base_dir : Path
        The folder relative paths of the scenario are resolved against.
    path : Path, optional
        The scenario file, if read from one.
    variant : str, optional
        The variant applied by :meth:`with_variant`, if any.
    raw : Mapping, optional
        The (variant-merged) data the scenario was built from.
    """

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
    variant: str | None = None
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_steps(self) -> int:
        """Number of communication steps N = round((stop - start) / step_size)."""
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
        """The scenario with a variant deep-merged in.

        Tables merge key by key, any other value replaces: a variant may override
        ``components.<name>.fmu`` and ``.output_time``, add or replace ``.parameters``
        entries of existing components and override ``[simulation]`` keys; it cannot add
        components or connections.

        Parameters
        ----------
        name : str or None
            The variant (``None``: the scenario unchanged).

        Returns
        -------
        Scenario

        Raises
        ------
        ScenarioError
            If the variant is unknown, a variant is already applied or the merged scenario
            is not valid.
        """
        if name is None:
            return self
        if self.variant is not None:
            raise ScenarioError(f"{self.label}: variant '{self.variant}' already applied; "
                                f"apply variants to the base scenario")
        variants = self.raw.get("variants", {}) or {}
        if name not in variants:
            known = ", ".join(sorted(variants)) or "none"
            raise ScenarioError(f"{self.label}: unknown variant '{name}' (known: {known})")
        merged = deep_merge(self.raw, variants[name])
        return _build(merged, self.base_dir, self.path, variant=name)


# --------------------------------------------------------------------------------------
# reading


def read_scenario_file(path: str | os.PathLike) -> dict[str, Any]:
    """The parsed TOML of the scenario file ``path``, not yet validated.

    Parameters
    ----------
    path : path-like
        The scenario file.

    Returns
    -------
    dict
        The TOML data.

    Raises
    ------
    ScenarioError
        One line naming the file: it is missing or cannot be read, is not UTF-8 text (TOML
        files are), is not valid TOML, or nests arrays or tables too deeply to be parsed.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: scenario file not found") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(f"{path}: the scenario file is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line "
                            f"{line}); TOML files are UTF-8: save it as UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: arrays or tables nested too deeply to be parsed (a scenario nests them "
                            f"at most {MAX_DEPTH} levels deep)") from None


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate the scenario file ``path`` (relative FMU paths resolve against its folder).

    A :class:`ScenarioError` says why a file cannot be read (:func:`read_scenario_file`) or
    is not a valid scenario.
    """
    path = Path(path)
    return scenario_from_dict(read_scenario_file(path), path.parent, path=path)


def scenario_from_dict(data: Mapping[str, Any], base_dir: str | os.PathLike = ".",
                       *, path: str | os.PathLike | None = None) -> Scenario:
    """Build a scenario from the parsed TOML data.

    Parameters
    ----------
    data : Mapping
        The parsed TOML data (copied, not kept).
    base_dir : path-like, optional
        The folder relative ``fmu_dir``/``fmu`` paths are resolved against (the scenario
        file's folder).
    path : path-like, optional
        Only names the file in messages and metadata.

    Returns
    -------
    Scenario
        The validated scenario; invalid data raise :class:`ScenarioError` with all its
        problems in one line.
    """
    label = str(path) if path is not None else "<scenario>"
    problems = validate_scenario(data)
    if problems:
        raise ScenarioError(f"{label}: " + "; ".join(problems), problems)
    return _build(copy.deepcopy(dict(data)), Path(base_dir).absolute(),
                  Path(path) if path is not None else None)


def _build(data: Mapping[str, Any], base_dir: Path, path: Path | None,
           variant: str | None = None) -> Scenario:
    label = str(path) if path is not None else "<scenario>"
    if variant is not None:
        problems = validate_scenario({k: v for k, v in data.items() if k != "variants"})
        if problems:
            raise ScenarioError(f"{label}: variant '{variant}': " + "; ".join(problems), problems)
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


# --------------------------------------------------------------------------------------
# validation


def validate_scenario(scenario: Scenario | Mapping[str, Any]) -> list[str]:
    """Problems of a scenario on its own, without the FMUs (stage 1); ``[]`` = fine.

    Unknown keys, types, the nesting of the data (:data:`~orchestrator.validation.MAX_DEPTH`),
    the time grid (a step of at least :data:`~orchestrator.validation.MIN_STEP_SIZE`;
    ``(stop - start) / step_size`` a whole number N to ``1e-9 * max(1, N)``, at most
    :data:`~orchestrator.validation.MAX_STEPS`), the component names
    (:data:`~orchestrator.validation.COMPONENT_NAME_RULE`), the order, connection syntax and
    endpoints, inputs driven twice, and every variant merged into the base.

    Parameters
    ----------
    scenario : Scenario or Mapping
        A :class:`Scenario` or the parsed TOML data.

    Returns
    -------
    list of str
        One-line problems.
    """
    return structure_problems(scenario.raw if isinstance(scenario, Scenario) else scenario)


def checked_model_descriptions(scenario: Scenario) -> dict[str, Any]:
    """The model descriptions of the scenario's FMUs, once the scenario is valid against them.

    Parameters
    ----------
    scenario : Scenario
        The scenario (a variant applied, if any).

    Returns
    -------
    dict
        Component name -> ``fmpy`` ModelDescription.

    Raises
    ------
    ScenarioError
        ``"<file> (variant '<v>'): <problem>; <problem>"`` if an FMU is missing or unreadable
        (:func:`read_model_descriptions`) or the scenario does not fit the FMUs
        (:func:`validate_against_fmus`); its ``problems`` lists them.
    """
    mds, problems = read_model_descriptions(scenario)
    if not problems:
        problems = validate_against_fmus(scenario, mds)
    if problems:
        label = scenario.label + (f" (variant '{scenario.variant}')" if scenario.variant else "")
        raise ScenarioError(f"{label}: " + "; ".join(problems), problems)
    return mds
