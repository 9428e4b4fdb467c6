"""modelDescription.xml written from a slave instance, fit for other tools.

pythonfmu's own description fails ``fmpy validate`` (Integer variables declared continuous,
outputs without ``initial`` or InitialUnknowns) and carries no units. This module writes a
complete FMI 2.0 Co-Simulation description instead: a unit and a description on every
variable, UnitDefinitions in SI base units, InitialUnknowns, a DefaultExperiment with the
10 ms step over 5 s, the generation tool, a GUID that the builder derives from the build inputs and
the vendor annotation that records the design the FMU was built for
(:func:`~.design_identity.vendor_annotations`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

from pythonfmu import Fmi2Causality, Integer, Real

from .design_identity import DesignIdentity, vendor_annotations

#: SI base-unit exponents of every unit the project uses.
UNIT_EXPONENTS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "kg": {"kg": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s3": {"rad": 1, "s": -3},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "Hz": {"s": -1},
}

DEFAULT_STEP_SIZE = 0.01
#: The DefaultExperiment's stop time [s], which every FMU alone runs with nothing set (its inputs
#: start at the shipped system's values at t = 0): 500 steps of 10 ms, so an importer that steps
#: at stop time / 500 (the FMU Compliance Checker's default) steps at the sample period.
DEFAULT_STOP_TIME = 5.0


@dataclass(frozen=True)
class NativeInterface:
    """What a native (C) FMU's description adds to the slave's interface.

    Attributes
    ----------
    model_exchange_states : tuple of (str, str, str)
        Per continuous state (Model Exchange offered when not empty): the state variable's
        name, the name of its derivative's variable (a local appended after the slave's
        variables, with the next value references) and the derivative's unit.
    state_dependencies : mapping of str to tuple of str
        Per output and derivative: the continuous states and inputs it depends on (Model
        Exchange semantics; for Co-Simulation only the inputs listed matter).
    source_files : tuple of str
        The C files under ``sources/`` that make the FMU (``SourceFiles`` of both interfaces).
    """

    model_exchange_states: tuple[tuple[str, str, str], ...] = ()
    state_dependencies: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    source_files: tuple[str, ...] = ()


def _format_start(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"start value {value} is not finite")
    return repr(value)


def model_description_xml(slave, guid: str, generation_tool: str,
                          capabilities: Mapping[str, bool] | None = None,
                          step_size: float = DEFAULT_STEP_SIZE, native: NativeInterface | None = None,
                          design: DesignIdentity | None = None) -> bytes:
    """Return the modelDescription.xml of ``slave`` (an instantiated :class:`SlaveBase`).

    Parameters
    ----------
    slave : SlaveBase
        Instance whose registered variables (value reference = registration index, as
        pythonfmu's binary expects) and ``variable_units`` describe the interface.
    guid : str
        GUID to write.
    generation_tool : str
        Name and version of the generator.
    capabilities : mapping, optional
        Extra CoSimulation capability flags (e.g. ``canGetAndSetFMUstate``).
    step_size : float
        DefaultExperiment step size [s].
    native : NativeInterface, optional
        For a native FMU: no execution tool, the C sources, and Model Exchange where the
        model has continuous states (the same variables, their derivatives appended).
    design : DesignIdentity, optional
        The design the FMU embeds: recorded as ``VendorAnnotations`` (after
        ``DefaultExperiment``, as FMI 2.0 orders them); none without.

    Raises
    ------
    ValueError
        If a variable has no description or a unit not in :data:`UNIT_EXPONENTS`.
    """
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": slave.modelName,
        "guid": guid,
        # pythonfmu's constructor sets the instance attribute to None: the class holds the text
        "description": slave.description or getattr(type(slave), "description", None) or slave.modelName,
        "generationTool": generation_tool,
        "variableNamingConvention": "flat",
        "numberOfEventIndicators": "0",
    })
    flags = {
        "modelIdentifier": slave.modelName,
        "needsExecutionTool": "true",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false",
    }
    for key, value in (capabilities or {}).items():
        flags[key] = "true" if value else "false"
    if native is not None:
        flags["needsExecutionTool"] = "false"
    if native is not None and native.model_exchange_states:
        me_flags = {k: v for k, v in flags.items() if k in (
            "modelIdentifier", "needsExecutionTool", "canBeInstantiatedOnlyOncePerProcess",
            "canNotUseMemoryManagementFunctions", "canGetAndSetFMUstate", "canSerializeFMUstate")}
        me_flags["completedIntegratorStepNotNeeded"] = "true"
        _source_files(SubElement(root, "ModelExchange", me_flags), native)
    _source_files(SubElement(root, "CoSimulation", flags), native)

    variables = list(slave.vars.values())
    used_units = []
    for var in variables:
        unit = slave.variable_units.get(var.name)
        if unit is None or unit not in UNIT_EXPONENTS:
            raise ValueError(f"{slave.modelName}.{var.name}: unit {unit!r} is not defined")
        if not var.description:
            raise ValueError(f"{slave.modelName}.{var.name}: no description")
        if unit not in used_units:
            used_units.append(unit)
    units = SubElement(root, "UnitDefinitions")
    for unit in used_units:
        SubElement(SubElement(units, "Unit", {"name": unit}), "BaseUnit",
                   {k: str(v) for k, v in UNIT_EXPONENTS[unit].items()})

    categories = SubElement(root, "LogCategories")
    for name, text in slave.log_categories.items():
        SubElement(categories, "Category", {"name": name, "description": text})
    SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": repr(DEFAULT_STOP_TIME),
                                           "stepSize": repr(step_size)})
    if design is not None:
        root.append(vendor_annotations(design))

    model_variables = SubElement(root, "ModelVariables")
    outputs = []
    index_of = {var.name: index for index, var in enumerate(variables, start=1)}
    for index, var in enumerate(variables, start=1):
        if var.value_reference != index - 1:
            raise ValueError(f"{var.name}: value reference {var.value_reference} is not its index")
        causality = var.causality
        attrs = {"name": var.name, "valueReference": str(var.value_reference),
                 "description": var.description, "causality": causality.name,
                 "variability": var.variability.name}
        type_attrs = {}
        if isinstance(var, Real):
            type_name = "Real"
            type_attrs["unit"] = slave.variable_units[var.name]
            value = slave.get_real([var.value_reference])[0]
        elif isinstance(var, Integer):
            type_name = "Integer"
            value = slave.get_integer([var.value_reference])[0]
        else:
            raise ValueError(f"{var.name}: only Real and Integer variables are supported")
        if causality == Fmi2Causality.output:
            attrs["initial"] = "calculated"
            outputs.append(index)
        elif causality == Fmi2Causality.parameter:
            attrs["initial"] = "exact"
            type_attrs["start"] = _format_start(value)
        elif causality == Fmi2Causality.input:
            type_attrs["start"] = _format_start(value)
        sv = SubElement(model_variables, "ScalarVariable", attrs)
        SubElement(sv, type_name, type_attrs)
    derivatives = []
    for state, name, unit in (native.model_exchange_states if native else ()):
        if unit not in UNIT_EXPONENTS:
            raise ValueError(f"{slave.modelName}.{name}: unit {unit!r} is not defined")
        if unit not in used_units:
            used_units.append(unit)
            SubElement(SubElement(units, "Unit", {"name": unit}), "BaseUnit",
                       {k: str(v) for k, v in UNIT_EXPONENTS[unit].items()})
        index = len(variables) + len(derivatives) + 1
        sv = SubElement(model_variables, "ScalarVariable", {
            "name": name, "valueReference": str(index - 1), "description": f"time derivative of {state} "
            "(Model Exchange; not computed in Co-Simulation)", "causality": "local", "variability": "continuous",
            "initial": "calculated"})
        SubElement(sv, "Real", {"unit": unit, "derivative": str(index_of[state])})
        index_of[name] = index
        derivatives.append(index)

    structure = SubElement(root, "ModelStructure")
    if outputs or derivatives:
        own = slave.output_dependencies()
        by_state = native.state_dependencies if native and native.model_exchange_states else {}

        name_at = {index: name for name, index in index_of.items()}

        def unknowns(parent, indices):
            for index in indices:
                name = name_at[index]
                needs = by_state.get(name, own.get(name, ()))
                SubElement(parent, "Unknown", {"index": str(index),
                                               "dependencies": " ".join(str(index_of[n]) for n in needs)})
        if outputs:
            unknowns(SubElement(structure, "Outputs"), outputs)
        if derivatives:
            unknowns(SubElement(structure, "Derivatives"), derivatives)
        init = SubElement(structure, "InitialUnknowns")
        for index in outputs + derivatives:
            SubElement(init, "Unknown", {"index": str(index)})
    return parseString(tostring(root, "UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")


def _source_files(interface: Element, native: NativeInterface | None) -> None:
    """The ``SourceFiles`` of a native FMU's interface element."""
    if native is not None and native.source_files:
        files = SubElement(interface, "SourceFiles")
        for name in native.source_files:
            SubElement(files, "File", {"name": name})
