"""Reading an SSP archive into a scenario (:func:`read_ssp`, :func:`open_ssp`).

The reader turns the archive (ours, another tool's, or one edited by hand) into the data
of a scenario and lets :mod:`orchestrator.scenario` validate it, on its own and against the
FMUs; it checks only what is SSP's: the archive (no file outside it), the XML structure,
the connectors' kinds, the connector and SSV value types declared, and the SSP features it
does not support (nested systems, system-level connectors, connection mappings, parameter
mappings and prefixes, non-FMU components, Enumeration/Binary parameter values). It is
over 400 lines because every one of those checks names the element it refuses.

Master semantics: with the orchestrator's annotation, its master, order, step and
per-component ``output_time`` are used. A foreign SSP runs with
:data:`~orchestrator.ssp.model.FOREIGN_DEFAULTS`: the Jacobi master (as libcosim's
fixed-step algorithm), the order of the ``ssd:Elements`` and ``output_time = "step_end"``.
The step comes from our annotation, else from ``osp:FixedStepAlgorithm baseStepSize``,
else from the FMUs' common DefaultExperiment ``stepSize``; the stop time from
``ssd:DefaultExperiment stopTime``, else from the FMUs' common ``stopTime``. Parameter
bindings apply in document order, a later value overriding an earlier one; a value bound to
a connected input is its start (as our writer puts it there for masters without an initial
exchange) and is not a parameter: our master's initial exchange sets that input.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from ..scenario import Scenario, ScenarioError, checked_model_descriptions, scenario_from_dict
from .archive import Archive, annotation, children, extract
from .model import (
    ANNOTATION_TYPE,
    CONNECTOR_TYPES,
    FMU_TYPE,
    FOREIGN_DEFAULTS,
    NS,
    OSP_ANNOTATION_TYPE,
    SSD_NAME,
    SSV_READ,
    SSV_TYPE,
    SSV_WRITE,
    SspError,
    local_name,
    parse_value,
)
from .model import qualified as _q

__all__ = ["open_ssp", "read_ssp"]

#: The values SSP 1.0 allows for an ``ssd:Connector``'s required ``kind``.
_CONNECTOR_KINDS = ("input", "output", "parameter", "calculatedParameter", "inout")


def read_ssp(path: str | os.PathLike, workdir: str | os.PathLike, *, stop_time: float | None = None,
             master: str | None = None) -> Scenario:
    """Read an SSP into a validated :class:`~orchestrator.scenario.Scenario`.

    Parameters
    ----------
    path : path-like
        An ``.ssp`` archive, or a folder holding ``SystemStructure.ssd`` (an extracted
        archive).
    workdir : path-like
        Where an archive is extracted; it must outlive the scenario's use (its FMU paths
        point there). Unused for a folder.
    stop_time : float, optional
        Replaces the SSP's stop time.
    master : str, optional
        Replaces the SSP's master (``"gauss-seidel"`` or ``"jacobi"``).

    Returns
    -------
    Scenario

    Raises
    ------
    SspError
        One line naming the archive and the element, or the scenario's problem.
    """
    path = Path(path)
    root_dir = path if path.is_dir() else extract(path, Path(workdir), str(path))
    reader = _SspReader(str(path), root_dir)
    root = reader.system_structure()
    system = reader.flat_system(root)
    components = reader.components(system)
    connections = reader.connections(system, components)
    settings = reader.master_settings(root, components)
    start_time, ssd_stop, osp_step = reader.default_experiment(root, osp_step=settings.step_size is None)
    sim = {"start_time": start_time, "master": master if master is not None else settings.master,
           "order": settings.order}
    connected = {(b, y) for _, _, b, y in connections}  # their .ssv values are starts the initial exchange sets
    data: dict[str, Any] = {
        "simulation": sim,
        "components": {n: {"fmu": c.fmu, "output_time": settings.output_times[n],
                           "parameters": {k: v for k, v in c.parameters.items() if (n, k) not in connected}}
                       for n, c in components.items()},
        "connections": [{"from": f"{a}.{x}", "to": f"{b}.{y}"} for a, x, b, y in connections],
    }
    # the scenario's own checks, on its own and against the FMUs (on a placeholder time grid)
    probe = reader.scenario({**data, "simulation": {**sim, "step_size": 1.0, "stop_time": start_time + 1.0}})
    try:
        mds = checked_model_descriptions(probe)
    except ScenarioError as exc:
        raise SspError(str(exc), exc.problems) from None
    reader.check_declared_types(components, connections, mds)
    step_size = settings.step_size if settings.step_size is not None else osp_step
    if step_size is None:
        step_size = _common_default(mds, "stepSize")
    if step_size is None:
        raise reader.error("no step size: neither the orchestrator annotation, nor "
                           "osp:FixedStepAlgorithm baseStepSize, nor the FMUs' DefaultExperiment give one")
    stop = stop_time if stop_time is not None else ssd_stop
    if stop is None:
        stop = _common_default(mds, "stopTime")
    if stop is None:
        raise reader.error("no stop time: ssd:DefaultExperiment has no stopTime (give one)")
    sim.update(step_size=step_size, stop_time=float(stop))
    return reader.scenario(data)


@contextlib.contextmanager
def open_ssp(path: str | os.PathLike, *, workdir: str | os.PathLike | None = None,
             stop_time: float | None = None, master: str | None = None) -> Iterator[Scenario]:
    """Read an SSP into a temporary folder that is removed on exit.

    ``with open_ssp("x.ssp") as scenario:`` (see :func:`read_ssp`).

    Parameters
    ----------
    path : path-like
        The ``.ssp`` archive (or an extracted one).
    workdir : path-like, optional
        Where the temporary folder is created (default: the system's).
    stop_time : float, optional
        Replaces the SSP's stop time.
    master : str, optional
        Replaces the SSP's master.

    Yields
    ------
    Scenario

    Raises
    ------
    SspError
        As :func:`read_ssp`.
    """
    tmp = Path(tempfile.mkdtemp(prefix="ssp_", dir=workdir))
    try:
        yield read_ssp(path, tmp, stop_time=stop_time, master=master)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@dataclass
class _Component:
    """An ``ssd:Component`` as read."""

    fmu: str
    connectors: dict[str, str] = field(default_factory=dict)
    """Connector name -> its declared ``ssc`` type ("" if none)."""
    parameters: dict[str, Any] = field(default_factory=dict)
    """The bound values, a later binding overriding an earlier one."""
    bindings: list[tuple[str, str, str]] = field(default_factory=list)
    """(parameter, SSV type, where) of every bound value, in document order."""


@dataclass
class _MasterSettings:
    master: str
    order: list[str]
    output_times: dict[str, str]
    step_size: float | None = None


class _SspReader(Archive):
    """The steps of one :func:`read_ssp` call, on the archive's files."""

    def scenario(self, data: Mapping[str, Any]) -> Scenario:
        """The scenario of ``data``, validated on its own (its problems as an :class:`SspError`)."""
        try:
            return scenario_from_dict(data, base_dir=self.root_dir, path=self.label)
        except ScenarioError as exc:
            raise SspError(str(exc), exc.problems) from None

    # ----------------------------------------------------------------------------------
    # the steps

    def system_structure(self) -> ET.Element:
        """The root element of the archive's ``SystemStructure.ssd``."""
        ssd_path = self.root_dir / SSD_NAME
        if not ssd_path.is_file():
            found = sorted(p.name for p in self.root_dir.glob("*.ssd"))
            hint = f" (found {', '.join(found)}: the SSD must be named {SSD_NAME})" if found else ""
            raise self.error(f"no {SSD_NAME} at the top of the archive{hint}")
        root = self.parse(ssd_path, SSD_NAME)
        if root.tag != _q("ssd", "SystemStructureDescription"):
            uri, local = local_name(root.tag)
            raise self.error(f"{SSD_NAME}: root element is {local}"
                             + (f" in namespace {uri}" if uri else " without namespace")
                             + f", not ssd:SystemStructureDescription ({NS['ssd']})")
        return root

    def flat_system(self, root: ET.Element) -> ET.Element:
        """The one ``ssd:System``, without connectors of its own."""
        systems = children(root, "ssd", "System")
        if len(systems) != 1:
            raise self.error(f"{SSD_NAME}: expected one ssd:System, found {len(systems)}")
        system = systems[0]
        if children(system, "ssd", "Connectors"):
            raise self.error(f"{SSD_NAME}: ssd:System '{system.get('name')}' has system-level "
                             f"connectors; only closed, flat systems are supported")
        return system

    def components(self, system: ET.Element) -> dict[str, _Component]:
        """Every ``ssd:Component`` of ``ssd:Elements``, in document order."""
        components: dict[str, _Component] = {}
        for elements in children(system, "ssd", "Elements"):
            for elem in elements:
                _, kind = local_name(elem.tag)
                if kind == "System":
                    raise self.error(f"{SSD_NAME}: nested ssd:System '{elem.get('name')}' is not "
                                     f"supported (only flat systems)")
                if kind != "Component":
                    raise self.error(f"{SSD_NAME}: element ssd:{kind} is not supported in ssd:Elements")
                cname = self.attr(elem, "name", f"{SSD_NAME}: ssd:Component")
                if cname in components:
                    raise self.error(f"ssd:Component '{cname}': defined twice")
                components[cname] = self._component(elem, f"ssd:Component '{cname}'")
        return components

    def _component(self, elem: ET.Element, where: str) -> _Component:
        ctype = elem.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            raise self.error(f"{where}: type '{ctype}' is not supported (only {FMU_TYPE})")
        component = _Component(fmu=str(self.resolve(self.attr(elem, "source", where), f"{where} (FMU)")))
        for conns in children(elem, "ssd", "Connectors"):
            for conn in children(conns, "ssd", "Connector"):
                name = self.attr(conn, "name", f"{where}: ssd:Connector")
                kind = self.attr(conn, "kind", f"{where}: ssd:Connector '{name}'")
                if kind not in _CONNECTOR_KINDS:
                    raise self.error(f"{where}: ssd:Connector '{name}': kind '{kind}' is not one of "
                                     f"SSP's {', '.join(_CONNECTOR_KINDS)}")
                typed = [local_name(c.tag)[1] for c in conn
                         if local_name(c.tag)[0] == NS["ssc"] and local_name(c.tag)[1] in CONNECTOR_TYPES]
                component.connectors[name] = typed[0] if typed else ""
        for pbs in children(elem, "ssd", "ParameterBindings"):
            for i, binding in enumerate(children(pbs, "ssd", "ParameterBinding"), start=1):
                for pname, kind_name, value, bwhere in self._binding(binding, f"{where}: ssd:ParameterBinding #{i}"):
                    component.parameters[pname] = value
                    component.bindings.append((pname, kind_name, bwhere))
        return component

    def _binding(self, binding: ET.Element, where: str) -> list[tuple[str, str, Any, str]]:
        """``[(parameter, SSV type, value, where)]`` of one ``ssd:ParameterBinding``."""
        btype = binding.get("type", SSV_TYPE)
        if btype != SSV_TYPE:
            raise self.error(f"{where}: type '{btype}' is not supported (only {SSV_TYPE})")
        if binding.get("prefix"):
            raise self.error(f"{where}: parameter prefixes are not supported")
        if children(binding, "ssd", "ParameterMapping"):
            raise self.error(f"{where}: ssd:ParameterMapping is not supported")
        source = binding.get("source")
        if source:
            ssv = self.resolve(source, where)
            where = f"{source}"
            pset = self.parse(ssv, source)
        else:
            values = children(binding, "ssd", "ParameterValues")
            sets = [s for v in values for s in children(v, "ssv", "ParameterSet")]
            if not sets:
                raise self.error(f"{where}: neither a source nor inline ssd:ParameterValues")
            pset = sets[0]
        return [(*parameter, where) for parameter in self._parameter_set(pset, where)]

    def _parameter_set(self, root: ET.Element, where: str) -> list[tuple[str, str, Any]]:
        """``[(name, SSV type, value)]`` of an ``ssv:ParameterSet`` element."""
        if root.tag != _q("ssv", "ParameterSet"):
            raise self.error(f"{where}: not an ssv:ParameterSet (root element {local_name(root.tag)[1]})")
        out = []
        for params in children(root, "ssv", "Parameters"):
            for param in params:
                if param.tag != _q("ssv", "Parameter"):
                    continue
                pname = self.attr(param, "name", f"{where}: ssv:Parameter")
                pwhere = f"{where}: ssv:Parameter '{pname}'"
                typed = [c for c in param if local_name(c.tag)[0] == NS["ssv"]]
                if not typed:
                    raise self.error(f"{pwhere}: no value element (ssv:Real, ssv:Integer, ...)")
                kind_name = local_name(typed[0].tag)[1]
                if kind_name not in SSV_READ:
                    raise self.error(f"{pwhere}: ssv:{kind_name} values are not supported "
                                     f"(supported: {', '.join('ssv:' + k for k in SSV_READ)})")
                text = typed[0].get("value")
                if text is None:
                    raise self.error(f"{pwhere}: missing attribute 'value'")
                kind, _ = SSV_READ[kind_name]
                try:
                    value = parse_value(kind, text.strip())
                except ValueError:
                    raise self.error(f"{pwhere}: value '{text.strip()}' is not a valid {kind}") from None
                out.append((pname, kind_name, value))
        return out

    def connections(self, system: ET.Element, components: Mapping[str, _Component]
                    ) -> list[tuple[str, str, str, str]]:
        """``(start element, connector, end element, connector)`` of every plain ``ssd:Connection``."""
        connections = []
        for conns in children(system, "ssd", "Connections"):
            for i, conn in enumerate(children(conns, "ssd", "Connection"), start=1):
                ends = []
                for key in ("startElement", "startConnector", "endElement", "endConnector"):
                    value = conn.get(key)
                    if key.endswith("Element") and (value is None or not value.strip()):
                        raise self.error(f"ssd:Connection #{i}: no {key}: connections to the "
                                         f"system's own connectors are not supported")
                    ends.append(self.attr(conn, key, f"ssd:Connection #{i}"))
                where = f"ssd:Connection #{i} ({ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]})"
                for child in conn:
                    raise self.error(f"{where}: {local_name(child.tag)[1]} is not supported "
                                     f"(only plain connections)")
                for comp, name in (ends[:2], ends[2:]):
                    if comp in components and name not in components[comp].connectors:
                        raise self.error(f"{where}: component '{comp}' has no connector '{name}'")
                connections.append(tuple(ends))
        return connections

    def master_settings(self, root: ET.Element, components: Mapping[str, _Component]) -> _MasterSettings:
        """The orchestrator's annotation, else :data:`FOREIGN_DEFAULTS`."""
        names = list(components)
        settings = _MasterSettings(FOREIGN_DEFAULTS["master"], names,
                                   {name: FOREIGN_DEFAULTS["output_time"] for name in names})
        ours = annotation(root, ANNOTATION_TYPE)
        if ours is None:
            return settings
        where = f"{SSD_NAME}: annotation {ANNOTATION_TYPE}"
        masters = children(ours, "orc", "Master")
        if len(masters) != 1:
            raise self.error(f"{where}: expected one orc:Master element")
        m = masters[0]
        settings.master = m.get("algorithm", settings.master)
        settings.step_size = self.float_attr(m, "stepSize", f"{where}: orc:Master")
        if m.get("order"):
            settings.order = m.get("order").split()
        for c in children(m, "orc", "Component"):
            cname = self.attr(c, "name", f"{where}: orc:Component")
            if cname not in components:
                raise self.error(f"{where}: orc:Component '{cname}' is not a component of the system")
            settings.output_times[cname] = c.get("outputTime", settings.output_times[cname])
        return settings

    def default_experiment(self, root: ET.Element, osp_step: bool) -> tuple[float, float | None, float | None]:
        """``(start time, stop time, OSP base step if ``osp_step``)`` of ``ssd:DefaultExperiment``."""
        experiments = children(root, "ssd", "DefaultExperiment")
        if not experiments:
            return 0.0, None, None
        exp = experiments[0]
        start_time = self.float_attr(exp, "startTime", "ssd:DefaultExperiment") or 0.0
        stop_time = self.float_attr(exp, "stopTime", "ssd:DefaultExperiment")
        step_size = None
        osp = annotation(exp, OSP_ANNOTATION_TYPE) if osp_step else None
        if osp is not None:
            for fixed in osp.iter(_q("osp", "FixedStepAlgorithm")):
                step_size = self.float_attr(fixed, "baseStepSize", "ssd:DefaultExperiment: osp:FixedStepAlgorithm")
        return start_time, stop_time, step_size

    def check_declared_types(self, components: Mapping[str, _Component],
                             connections: list[tuple[str, str, str, str]], mds: Mapping[str, Any]) -> None:
        """The SSV value types and the connector types declared against the FMUs' variables.

        Runs on a scenario valid against its FMUs: every bound parameter and connected
        variable exists.
        """
        for cname, component in components.items():
            variables = {v.name: v for v in mds[cname].modelVariables}
            fmu_name = Path(component.fmu).name
            for pname, kind_name, where in component.bindings:
                var = variables[pname]
                if var.type not in SSV_READ[kind_name][1]:
                    raise self.error(f"component '{cname}': {where}: ssv:Parameter '{pname}': ssv:{kind_name} "
                                     f"value for variable '{pname}', which is {var.type} in {fmu_name} "
                                     f"(write ssv:{SSV_WRITE.get(var.type, var.type)})")
        for start, out, end, inp in connections:
            for comp, name in ((start, out), (end, inp)):
                var = next(v for v in mds[comp].modelVariables if v.name == name)
                declared = components[comp].connectors[name]
                if declared and declared != var.type:
                    raise self.error(f"ssd:Connection {start}.{out} -> {end}.{inp}: connector {comp}.{name} is "
                                     f"declared ssc:{declared}, but the variable is {var.type} in "
                                     f"{Path(components[comp].fmu).name}")


def _common_default(mds: Mapping[str, Any], attribute: str) -> float | None:
    """The FMUs' DefaultExperiment ``attribute`` if they agree (``stepSize``: the smallest)."""
    values = set()
    for md in mds.values():
        value = getattr(md.defaultExperiment, attribute, None) if md.defaultExperiment else None
        if value is not None:
            with contextlib.suppress(TypeError, ValueError):
                values.add(float(value))
    if not values:
        return None
    if attribute == "stepSize":
        return min(values)
    return values.pop() if len(values) == 1 else None
