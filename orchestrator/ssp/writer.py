"""Writing a scenario as an SSP 1.0 archive (:func:`write_ssp`).

Archive layout::

    SystemStructure.ssd           the system (exactly this name: libcosim looks for it)
    resources/<Model>.fmu         every FMU the system uses, once
    resources/<component>.ssv     the parameter values of a component, and its connected inputs' starts

The SSD holds one flat ``ssd:System`` with an ``ssd:Component`` per component, a
connector for every input and output of its FMU (units declared in ``ssd:Units``), ONE
``ssd:ParameterBinding`` per component with parameters (libcosim applies only the first)
pointing to its ``.ssv`` file; the ``.ssv`` also gives every connected input its value at
the start, as our master's initial exchange leaves it (:func:`connected_input_starts`), so a
master that starts the inputs from the ``.ssv`` without exchanging starts consistently; the
connections as the orchestrator runs them (shorthands expanded); ``ssd:DefaultExperiment``
with the OSP ``FixedStepAlgorithm baseStepSize`` (libcosim's step; a whole number of ns,
written so that libcosim's truncating conversion gives that number); and the master
settings SSP 1.0 cannot express as the vendor annotation
:data:`~orchestrator.ssp.model.ANNOTATION_TYPE`, so that our own round trip is exact.
"""

from __future__ import annotations

import math
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from ..files import write_atomic
from ..scenario import Scenario, ScenarioError, checked_model_descriptions, expand_connections
from .model import (
    ANNOTATION_TYPE,
    FMU_TYPE,
    OSP_ANNOTATION_TYPE,
    SSD_NAME,
    SSV_TYPE,
    SSV_WRITE,
    SspError,
    format_value,
    step_size_nanoseconds,
)
from .model import qualified as _q

__all__ = ["connected_input_starts", "write_ssp"]

_SI_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def connected_input_starts(scenario: Scenario) -> dict[str, dict[str, float]]:
    """Each connected input's value after our master's initialisation (its initial exchange).

    The FMUs are instantiated and initialised with the scenario's parameters
    (:meth:`~orchestrator.master.CoSimulation.initialise`), and each connection's source
    output is read.

    Parameters
    ----------
    scenario : Scenario
        The scenario (a variant applied, if any).

    Returns
    -------
    dict
        Component -> input -> value (the scenario's own settings of an input are kept).

    Raises
    ------
    SimulationError
        If the system cannot be initialised.
    """
    from ..master import CoSimulation  # here: the rest of the SSP code runs no co-simulation

    with CoSimulation(scenario) as sim:
        sim.initialise()
        mds = sim.model_descriptions
        starts: dict[str, dict[str, float]] = {}
        for src, out, dst, inp in expand_connections(scenario, mds):
            if inp not in scenario.components[dst].parameters:
                starts.setdefault(dst, {})[inp] = sim.value(f"{src}.{out}")
    return starts


def write_ssp(scenario: Scenario, path: str | os.PathLike, *, name: str | None = None,
              description: str | None = None, generation_tool: str = "rmpct-5r orchestrator",
              input_starts: Mapping[str, Mapping[str, Any]] | None = None) -> Path:
    """Write a scenario (a variant applied, if any) as an SSP 1.0 archive.

    The archive is written to a temporary file beside ``path`` and moved into place
    (:func:`orchestrator.files.write_atomic`), so a failure leaves nothing behind.

    Parameters
    ----------
    scenario : Scenario
        The scenario to write.
    path : path-like
        The ``.ssp`` file (its folder is created if needed).
    name : str, optional
        The system's name (default: the variant, else the scenario file's stem).
    description : str, optional
        The system's description.
    generation_tool : str, optional
        The SSD's ``generationTool``.
    input_starts : mapping, optional
        Component -> input -> start value, written into the component's ``.ssv`` after its
        parameters; by default the system's own (:func:`connected_input_starts`, which
        initialises the system once), none with ``{}``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    SspError
        If the scenario is not valid against its FMUs or cannot be expressed in SSP 1.0
        (a step that is not a whole number of nanoseconds, a parameter type SSV cannot carry).
    SimulationError
        If the system's input starts are computed and it cannot be initialised.
    """
    path = Path(path)
    try:
        mds = checked_model_descriptions(scenario)
    except ScenarioError as exc:
        raise SspError(str(exc), exc.problems) from None
    step_decimal = _libcosim_decimal(scenario.step_size)
    system_name = name or (scenario.variant or (scenario.path.stem if scenario.path else "system"))

    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": system_name, "generationTool": generation_tool})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": system_name})
    if description:
        system.set("description", description)
    fmu_names = _archive_names(scenario)
    if input_starts is None:
        input_starts = connected_input_starts(scenario)
    ssv_files, units = _add_components(ET.SubElement(system, _q("ssd", "Elements")), scenario, mds, fmu_names,
                                       input_starts)
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for src, out, dst, inp in expand_connections(scenario, mds):
        ET.SubElement(connections, _q("ssd", "Connection"),
                      {"startElement": src, "startConnector": out, "endElement": dst, "endConnector": inp})
    if units:
        _add_units(root, units, [mds[cname] for cname in scenario.order])
    _add_default_experiment(root, scenario, step_decimal)
    _add_master_annotation(root, scenario)

    def write_archive(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SSD_NAME, _xml_bytes(root))
            for fmu, arcname in fmu_names.items():
                archive.write(fmu, arcname)
            for arcname, data in ssv_files.items():
                archive.writestr(arcname, data)

    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, write_archive)


def _libcosim_decimal(step_size: float) -> str:
    """A decimal for ``step_size`` that libcosim's truncating ``to_duration`` maps to its ns."""
    n = step_size_nanoseconds(step_size)
    value = step_size
    for _ in range(8):
        if int(value * 1e9) == n:
            return repr(value)
        value = math.nextafter(value, math.inf)
    raise SspError(f"step size {step_size!r} s cannot be written for a nanosecond clock")


def _xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _archive_names(scenario: Scenario) -> dict[Path, str]:
    """Archive name ``resources/<file>`` per distinct FMU file (made unique on clashes)."""
    names: dict[Path, str] = {}
    used: set[str] = set()
    for comp in scenario.components.values():
        path = Path(comp.fmu).resolve()
        if path in names:
            continue
        base, i = comp.fmu.name, 1
        candidate = base
        while candidate.lower() in used:
            i += 1
            candidate = f"{Path(base).stem}_{i}{Path(base).suffix}"
        used.add(candidate.lower())
        names[path] = f"resources/{candidate}"
    return names


def _add_components(elements: ET.Element, scenario: Scenario, mds: Mapping[str, Any],
                    fmu_names: Mapping[Path, str], input_starts: Mapping[str, Mapping[str, Any]]
                    ) -> tuple[dict[str, bytes], list[str]]:
    """An ``ssd:Component`` per component, in order: ``(ssv files by archive name, units used)``."""
    ssv_files: dict[str, bytes] = {}
    used_units: list[str] = []
    for cname in scenario.order:
        comp = scenario.components[cname]
        md = mds[cname]
        elem = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": cname, "type": FMU_TYPE, "source": fmu_names[Path(comp.fmu).resolve()]})
        connectors = ET.SubElement(elem, _q("ssd", "Connectors"))
        for var in md.modelVariables:
            if var.causality not in ("input", "output") or var.type not in ("Real", "Integer", "Boolean", "String"):
                continue
            conn = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": var.name, "kind": var.causality})
            attrs = {}
            if var.type == "Real" and var.unit:
                attrs["unit"] = var.unit
                if var.unit not in used_units:
                    used_units.append(var.unit)
            ET.SubElement(conn, _q("ssc", var.type), attrs)
        values = {**comp.parameters, **{k: v for k, v in input_starts.get(cname, {}).items()
                                        if k not in comp.parameters}}
        if values:
            ssv_name = f"resources/{cname}.ssv"
            variables = {v.name: v for v in md.modelVariables}
            ssv_files[ssv_name] = _ssv_xml(cname, values, variables)
            bindings = ET.SubElement(elem, _q("ssd", "ParameterBindings"))
            ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {"type": SSV_TYPE, "source": ssv_name})
    return ssv_files, used_units


def _ssv_xml(name: str, parameters: Mapping[str, Any], variables: Mapping[str, Any]) -> bytes:
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": name})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for pname, value in parameters.items():
        var = variables[pname]
        kind = SSV_WRITE.get(var.type)
        if kind is None:
            raise SspError(f"component '{name}': parameter '{pname}' has type {var.type}, "
                           f"which SSP 1.0 parameter values cannot carry")
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
        ET.SubElement(p, _q("ssv", kind), {"value": format_value(value, var.type)})
    return _xml_bytes(root)


def _add_units(root: ET.Element, used_units: list[str], mds: list[Any]) -> None:
    """``ssd:Units`` from the FMUs' UnitDefinitions (the first FMU in order defining a unit wins)."""
    unit_defs: dict[str, Any] = {}
    for md in mds:
        for unit in md.unitDefinitions:
            unit_defs.setdefault(unit.name, unit)
    units = ET.SubElement(root, _q("ssd", "Units"))
    for unit in used_units:
        u = ET.SubElement(units, _q("ssc", "Unit"), {"name": unit})
        base = getattr(unit_defs.get(unit), "baseUnit", None)
        attrs = {}
        if base is not None:
            for key in _SI_UNITS:
                value = getattr(base, key, 0)
                if value:
                    attrs[key] = str(value)
            factor, offset = getattr(base, "factor", 1.0), getattr(base, "offset", 0.0)
            if factor not in (None, 1.0):
                attrs["factor"] = repr(float(factor))
            if offset not in (None, 0.0):
                attrs["offset"] = repr(float(offset))
        ET.SubElement(u, _q("ssc", "BaseUnit"), attrs)


def _add_default_experiment(root: ET.Element, scenario: Scenario, step_decimal: str) -> None:
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                               {"startTime": repr(float(scenario.start_time)),
                                "stopTime": repr(float(scenario.stop_time))})
    annotations = ET.SubElement(experiment, _q("ssd", "Annotations"))
    osp = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION_TYPE})
    algorithm = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": step_decimal})


def _add_master_annotation(root: ET.Element, scenario: Scenario) -> None:
    annotations = ET.SubElement(root, _q("ssd", "Annotations"))
    ours = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": ANNOTATION_TYPE})
    master = ET.SubElement(ours, _q("orc", "Master"),
                           {"algorithm": scenario.master, "stepSize": repr(float(scenario.step_size)),
                            "order": " ".join(scenario.order)})
    for cname in scenario.order:
        ET.SubElement(master, _q("orc", "Component"),
                      {"name": cname, "outputTime": scenario.components[cname].output_time})
