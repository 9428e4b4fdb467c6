"""SSP 1.0 archives (System Structure and Parameterization) of scenarios: write and read.

The module knows FMI, SSP and the scenario model of :mod:`orchestrator.scenario`, nothing of
the models it packs. :func:`write_ssp` turns a :class:`~orchestrator.scenario.Scenario` (a
variant applied) into an ``.ssp`` archive that other SSP importers run (libcosim is the one
the tests use); :func:`read_ssp` reads an archive (ours, another tool's, or one edited by
hand) back into a scenario that :func:`orchestrator.master.simulate` runs.

Archive layout written::

    SystemStructure.ssd           the system (exactly this name: libcosim looks for it)
    resources/<Model>.fmu         every FMU the system uses, once
    resources/<component>.ssv     the parameter values of a component, if it has any

What the SSD holds (SSP 1.0 namespaces and the prefixes ``ssd``/``ssc``/``ssv``, which
libcosim's reader matches literally):

- one flat ``ssd:System`` with an ``ssd:Component`` per component (``source`` relative to the
  SSD), an ``ssd:Connector`` for every input and output of its FMU (kind ``input``/``output``,
  with a type child such as ``<ssc:Real unit="m"/>``; the units are declared in
  ``ssd:Units`` from the FMUs' UnitDefinitions), and ONE ``ssd:ParameterBinding`` per
  component that has parameters (libcosim applies only the first), pointing to an ``.ssv``
  file of SSP 1.0 ``ssv:Real``/``ssv:Integer``/``ssv:Boolean``/``ssv:String`` values (the
  type is the FMU variable's; Enumeration parameters are written as ``ssv:Integer``; SSP 2.0's
  ``ssv:Float64`` aborts libcosim and is only read). Reals are written with ``repr``, so
  they read back bit for bit.
- the connections exactly as the orchestrator runs them: shorthand connections expanded
  with the model descriptions (:func:`orchestrator.scenario.expand_connections`), one
  ``ssd:Connection`` per input.
- ``ssd:DefaultExperiment`` with ``startTime``/``stopTime`` and the Open Simulation
  Platform annotation ``osp:FixedStepAlgorithm baseStepSize`` (libcosim takes its step from
  it). The step must be a whole number of nanoseconds (libcosim's clock): checked, and the
  written decimal is chosen so that libcosim's truncating conversion gives that number.
- the orchestrator's master settings, which SSP 1.0 cannot express, as a vendor annotation
  on the SSD (type :data:`ANNOTATION_TYPE`)::

      <ssc:Annotation type="org.rmpct5r.orchestrator">
        <orc:Master algorithm="gauss-seidel" stepSize="0.01"
                    order="reference estimator controller plant">
          <orc:Component name="reference" outputTime="step_start"/> ...

  so that our own round trip is exact. Other tools ignore it.

Reading (:func:`read_ssp`), master semantics: with our annotation, its master, order, step
and per-component ``output_time`` are used. A foreign SSP without it runs with the
documented defaults :data:`FOREIGN_DEFAULTS`: the **Jacobi** master (every component sees
the outputs of the previous communication point, as in libcosim's fixed-step algorithm
and as SSP's order-free connection semantics suggest), life-cycle order = the order of the
``ssd:Elements``, and ``output_time = "step_end"`` for every component (a sample at ``t_k``
is what the component output after the step that ended at ``t_k``: what libcosim's
observers record). The step size is taken from our annotation, else from
``osp:FixedStepAlgorithm baseStepSize``, else from the FMUs' common DefaultExperiment
``stepSize``; the stop time from ``ssd:DefaultExperiment stopTime``, else from the FMUs'
common DefaultExperiment ``stopTime`` (or the caller's ``stop_time``).

Parameter bindings are applied in document order, a later value overriding an earlier one
(SSP semantics; libcosim applies only the first binding). Parameters may come from a file
(``source``) or inline (``ssd:ParameterValues``). Not supported, each a clear error:
nested systems, system-level connectors, connection mappings (``ssc:LinearTransformation``
…), parameter mappings and prefixes, non-FMU components, Enumeration/Binary parameter
values. Every problem is a :class:`SspError` with a one-line message naming the archive and
the element.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path, PurePosixPath
from typing import Any
from urllib.parse import unquote, urlparse
from xml.etree import ElementTree as ET

from ..scenario import (
    MASTERS,
    OUTPUT_TIMES,
    Scenario,
    ScenarioError,
    expand_connections,
    read_model_descriptions,
    scenario_from_dict,
    validate_against_fmus,
)

__all__ = ["SspError", "write_ssp", "read_ssp", "open_ssp", "SSD_NAME", "ANNOTATION_TYPE",
           "FOREIGN_DEFAULTS", "NS", "step_size_nanoseconds"]

SSD_NAME = "SystemStructure.ssd"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "orc": "urn:rmpct5r:orchestrator:ssp-annotation:1",
}
ANNOTATION_TYPE = "org.rmpct5r.orchestrator"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"
FOREIGN_DEFAULTS = {"master": "jacobi", "order": "ssd:Elements order", "output_time": "step_end"}

_SSV_WRITE = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean",
              "String": "String"}
_SSV_READ = {  # SSV element -> (value kind, FMU types it may set)
    "Real": ("float", ("Real",)), "Float64": ("float", ("Real",)), "Float32": ("float", ("Real",)),
    "Integer": ("int", ("Integer", "Enumeration")),
    **{name: ("int", ("Integer", "Enumeration"))
       for name in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")},
    "Boolean": ("bool", ("Boolean",)), "String": ("str", ("String",)),
}
_CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


class SspError(ScenarioError):
    """An SSP archive that cannot be written or read (one-line message naming the element)."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _local(tag: str) -> tuple[str | None, str]:
    """``(namespace, local name)`` of an ElementTree tag."""
    if tag.startswith("{"):
        uri, _, name = tag[1:].partition("}")
        return uri, name
    return None, tag


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


# --------------------------------------------------------------------------------------
# step size


def step_size_nanoseconds(step_size: float) -> int:
    """The step as a whole number of nanoseconds; :class:`SspError` if it is not one.

    "Whole" means ``step_size`` is the double nearest to ``n`` ns (``n / 1e9 == step_size``),
    so that an importer that counts time in nanoseconds hands the FMUs the same step.
    """
    if not (math.isfinite(step_size) and step_size > 0):
        raise SspError(f"step size {step_size!r} must be a positive number")
    n = round(step_size * 1e9)
    if n < 1 or n / 1e9 != step_size:
        raise SspError(f"step size {step_size!r} s is not a whole number of nanoseconds "
                       f"(SSP importers such as libcosim count time in ns); use e.g. {max(n, 1) / 1e9!r}")
    return n


def _libcosim_decimal(step_size: float) -> str:
    """A decimal for ``step_size`` that libcosim's truncating ``to_duration`` maps to its ns."""
    n = step_size_nanoseconds(step_size)
    value = step_size
    for _ in range(8):
        if int(value * 1e9) == n:
            return repr(value)
        value = math.nextafter(value, math.inf)
    raise SspError(f"step size {step_size!r} s cannot be written for a nanosecond clock")


# --------------------------------------------------------------------------------------
# writing


def _format_value(value: Any, vtype: str) -> str:
    if vtype == "Real":
        value = float(value)
        if not math.isfinite(value):
            raise SspError(f"parameter value {value} is not finite")
        return repr(value)
    if vtype in ("Integer", "Enumeration"):
        return str(int(value))
    if vtype == "Boolean":
        return "true" if value else "false"
    return str(value)


def _indent(elem: ET.Element) -> None:
    if hasattr(ET, "indent"):
        ET.indent(elem, space="  ")


def _xml_bytes(root: ET.Element) -> bytes:
    _indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _ssv_xml(name: str, parameters: Mapping[str, Any], variables: Mapping[str, Any]) -> bytes:
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": name})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for pname, value in parameters.items():
        var = variables[pname]
        kind = _SSV_WRITE.get(var.type)
        if kind is None:
            raise SspError(f"component '{name}': parameter '{pname}' has type {var.type}, "
                           f"which SSP 1.0 parameter values cannot carry")
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
        ET.SubElement(p, _q("ssv", kind), {"value": _format_value(value, var.type)})
    return _xml_bytes(root)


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


def write_ssp(scenario: Scenario, path: str | os.PathLike, *, name: str | None = None,
              description: str | None = None, generation_tool: str = "rmpct-5r orchestrator"
              ) -> Path:
    """Write ``scenario`` (a variant applied, if any) as an SSP 1.0 archive at ``path``.

    The archive is written to a temporary file beside ``path`` and moved into place, so a
    failure leaves nothing behind. Raises :class:`SspError` (or
    :class:`~orchestrator.scenario.ScenarioError`) if the scenario is not valid against its
    FMUs or cannot be expressed.
    """
    path = Path(path)
    label = scenario.label + (f" (variant '{scenario.variant}')" if scenario.variant else "")
    mds, problems = read_model_descriptions(scenario)
    if not problems:
        problems = validate_against_fmus(scenario, mds)
    if problems:
        raise SspError(f"{label}: " + "; ".join(problems))
    step_decimal = _libcosim_decimal(scenario.step_size)
    system_name = name or (scenario.variant or (scenario.path.stem if scenario.path else "system"))

    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": system_name, "generationTool": generation_tool})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": system_name})
    if description:
        system.set("description", description)
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    fmu_names = _archive_names(scenario)
    ssv_files: dict[str, bytes] = {}
    used_units: list[str] = []
    unit_defs: dict[str, Any] = {}
    for cname in scenario.order:
        comp = scenario.components[cname]
        md = mds[cname]
        for unit in md.unitDefinitions:
            unit_defs.setdefault(unit.name, unit)
        elem = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": cname, "type": FMU_TYPE,
                              "source": fmu_names[Path(comp.fmu).resolve()]})
        connectors = ET.SubElement(elem, _q("ssd", "Connectors"))
        for var in md.modelVariables:
            if var.causality not in ("input", "output"):
                continue
            if var.type not in ("Real", "Integer", "Boolean", "String"):
                continue
            conn = ET.SubElement(connectors, _q("ssd", "Connector"),
                                 {"name": var.name, "kind": var.causality})
            attrs = {}
            if var.type == "Real" and var.unit:
                attrs["unit"] = var.unit
                if var.unit not in used_units:
                    used_units.append(var.unit)
            ET.SubElement(conn, _q("ssc", var.type), attrs)
        if comp.parameters:
            ssv_name = f"resources/{cname}.ssv"
            variables = {v.name: v for v in md.modelVariables}
            ssv_files[ssv_name] = _ssv_xml(cname, comp.parameters, variables)
            bindings = ET.SubElement(elem, _q("ssd", "ParameterBindings"))
            ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {"type": SSV_TYPE, "source": ssv_name})
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for src, out, dst, inp in expand_connections(scenario, mds):
        ET.SubElement(connections, _q("ssd", "Connection"),
                      {"startElement": src, "startConnector": out, "endElement": dst, "endConnector": inp})

    if used_units:
        units = ET.SubElement(root, _q("ssd", "Units"))
        for unit in used_units:
            u = ET.SubElement(units, _q("ssc", "Unit"), {"name": unit})
            base = getattr(unit_defs.get(unit), "baseUnit", None)
            attrs = {}
            if base is not None:
                for key in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                    value = getattr(base, key, 0)
                    if value:
                        attrs[key] = str(value)
                factor, offset = getattr(base, "factor", 1.0), getattr(base, "offset", 0.0)
                if factor not in (None, 1.0):
                    attrs["factor"] = repr(float(factor))
                if offset not in (None, 0.0):
                    attrs["offset"] = repr(float(offset))
            ET.SubElement(u, _q("ssc", "BaseUnit"), attrs)

    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                               {"startTime": repr(float(scenario.start_time)),
                                "stopTime": repr(float(scenario.stop_time))})
    exp_annotations = ET.SubElement(experiment, _q("ssd", "Annotations"))
    osp = ET.SubElement(exp_annotations, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION_TYPE})
    algorithm = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": step_decimal})

    annotations = ET.SubElement(root, _q("ssd", "Annotations"))
    ours = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": ANNOTATION_TYPE})
    master = ET.SubElement(ours, _q("orc", "Master"),
                           {"algorithm": scenario.master, "stepSize": repr(float(scenario.step_size)),
                            "order": " ".join(scenario.order)})
    for cname in scenario.order:
        ET.SubElement(master, _q("orc", "Component"),
                      {"name": cname, "outputTime": scenario.components[cname].output_time})

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SSD_NAME, _xml_bytes(root))
            for fmu, arcname in fmu_names.items():
                archive.write(fmu, arcname)
            for arcname, data in ssv_files.items():
                archive.writestr(arcname, data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


# --------------------------------------------------------------------------------------
# reading


class _Reader:
    """State of one :func:`read_ssp` call (for messages: the archive's label)."""

    def __init__(self, label: str, root_dir: Path):
        self.label = label
        self.root_dir = root_dir

    def error(self, message: str) -> SspError:
        return SspError(f"{self.label}: {message}")

    def parse(self, path: Path, what: str) -> ET.Element:
        try:
            return ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise self.error(f"{what}: malformed XML: {_first_line(exc)}") from None
        except OSError as exc:
            raise self.error(f"{what}: cannot be read: {_first_line(exc)}") from None

    def resolve(self, source: str, where: str) -> Path:
        """A file referenced relative to the SSD (a relative URI or a ``file:`` URI)."""
        parsed = urlparse(source)
        if parsed.scheme in ("", "file") and not parsed.netloc:
            rel = unquote(parsed.path)
        elif len(parsed.scheme) == 1:  # a Windows drive letter
            rel = source
        else:
            raise self.error(f"{where}: source '{source}' is not a file in the archive "
                             f"(only relative paths and file: URIs are supported)")
        path = Path(rel) if Path(rel).is_absolute() else self.root_dir / rel
        if not path.is_file():
            raise self.error(f"{where}: source '{source}' not found in the archive")
        return path


def _children(elem: ET.Element, prefix: str, tag: str) -> list[ET.Element]:
    return elem.findall(_q(prefix, tag))


def _attr(reader: _Reader, elem: ET.Element, name: str, where: str) -> str:
    value = elem.get(name)
    if value is None or not value.strip():
        raise reader.error(f"{where}: missing attribute '{name}'")
    return value.strip()


def _float_attr(reader: _Reader, elem: ET.Element, name: str, where: str) -> float | None:
    value = elem.get(name)
    if value is None:
        return None
    try:
        result = float(value)
    except ValueError:
        raise reader.error(f"{where}: attribute {name}='{value}' is not a number") from None
    if not math.isfinite(result):
        raise reader.error(f"{where}: attribute {name}='{value}' is not finite")
    return result


def _parse_value(reader: _Reader, kind: str, text: str | None, where: str) -> Any:
    if text is None:
        raise reader.error(f"{where}: missing attribute 'value'")
    text = text.strip()
    try:
        if kind == "float":
            value = float(text)
            if not math.isfinite(value):
                raise ValueError
            return value
        if kind == "int":
            return int(text)
        if kind == "bool":
            if text in ("true", "1"):
                return True
            if text in ("false", "0"):
                return False
            raise ValueError
    except ValueError:
        raise reader.error(f"{where}: value '{text}' is not a valid {kind}") from None
    return text


def _read_parameter_set(reader: _Reader, root: ET.Element, where: str) -> list[tuple[str, str, Any]]:
    """``[(name, ssv type, value)]`` of an ``ssv:ParameterSet`` element."""
    if root.tag != _q("ssv", "ParameterSet"):
        raise reader.error(f"{where}: not an ssv:ParameterSet (root element {_local(root.tag)[1]})")
    out = []
    for params in _children(root, "ssv", "Parameters"):
        for param in params:
            if param.tag != _q("ssv", "Parameter"):
                continue
            pname = _attr(reader, param, "name", f"{where}: ssv:Parameter")
            pwhere = f"{where}: ssv:Parameter '{pname}'"
            typed = [c for c in param if _local(c.tag)[0] == NS["ssv"]]
            if not typed:
                raise reader.error(f"{pwhere}: no value element (ssv:Real, ssv:Integer, ...)")
            kind_name = _local(typed[0].tag)[1]
            if kind_name not in _SSV_READ:
                raise reader.error(f"{pwhere}: ssv:{kind_name} values are not supported "
                                   f"(supported: {', '.join('ssv:' + k for k in _SSV_READ)})")
            kind, _ = _SSV_READ[kind_name]
            out.append((pname, kind_name, _parse_value(reader, kind, typed[0].get("value"), pwhere)))
    return out


def _extract(archive_path: Path, workdir: Path, label: str) -> Path:
    try:
        archive = zipfile.ZipFile(archive_path)
    except FileNotFoundError:
        raise SspError(f"{label}: SSP file not found") from None
    except IsADirectoryError:
        raise SspError(f"{label}: is a folder, not an .ssp archive") from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise SspError(f"{label}: not a valid SSP archive (a zip file): {_first_line(exc)}") from None
    target = workdir / "ssp"
    target.mkdir(parents=True, exist_ok=True)
    with archive:
        for info in archive.infolist():
            member = PurePosixPath(info.filename)
            if member.is_absolute() or ".." in member.parts or ":" in info.filename:
                raise SspError(f"{label}: archive member '{info.filename}' points outside the archive")
        try:
            archive.extractall(target)
        except (zipfile.BadZipFile, OSError, EOFError) as exc:
            raise SspError(f"{label}: the archive is damaged: {_first_line(exc)}") from None
    return target


def _annotation(root: ET.Element, type_name: str) -> ET.Element | None:
    for group in _children(root, "ssd", "Annotations"):
        for annotation in _children(group, "ssc", "Annotation"):
            if annotation.get("type") == type_name:
                return annotation
    return None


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


def read_ssp(path: str | os.PathLike, workdir: str | os.PathLike, *, stop_time: float | None = None,
             master: str | None = None) -> Scenario:
    """Read an SSP into a validated :class:`~orchestrator.scenario.Scenario`.

    ``path`` is an ``.ssp`` archive (extracted into ``workdir``, which must outlive the
    scenario's use: its FMU paths point there), or a folder holding ``SystemStructure.ssd``
    (an extracted archive; ``workdir`` is then unused). ``stop_time`` and ``master`` override
    the SSP's. Raises :class:`SspError` naming the archive and the element.
    """
    path = Path(path)
    label = str(path)
    if path.is_dir():
        root_dir = path
    else:
        root_dir = _extract(path, Path(workdir), label)
    reader = _Reader(label, root_dir)
    ssd_path = root_dir / SSD_NAME
    if not ssd_path.is_file():
        found = sorted(p.name for p in root_dir.glob("*.ssd"))
        hint = f" (found {', '.join(found)}: the SSD must be named {SSD_NAME})" if found else ""
        raise reader.error(f"no {SSD_NAME} at the top of the archive{hint}")
    root = reader.parse(ssd_path, SSD_NAME)
    if root.tag != _q("ssd", "SystemStructureDescription"):
        uri, local = _local(root.tag)
        raise reader.error(f"{SSD_NAME}: root element is {local}"
                           + (f" in namespace {uri}" if uri else " without namespace")
                           + f", not ssd:SystemStructureDescription ({NS['ssd']})")
    systems = _children(root, "ssd", "System")
    if len(systems) != 1:
        raise reader.error(f"{SSD_NAME}: expected one ssd:System, found {len(systems)}")
    system = systems[0]
    if _children(system, "ssd", "Connectors"):
        raise reader.error(f"{SSD_NAME}: ssd:System '{system.get('name')}' has system-level "
                           f"connectors; only closed, flat systems are supported")

    # components
    components: dict[str, dict[str, Any]] = {}
    connectors: dict[str, dict[str, str]] = {}
    bindings_of: dict[str, list[tuple[str, str, Any, str]]] = {}
    for elements in _children(system, "ssd", "Elements"):
        for elem in elements:
            _, kind = _local(elem.tag)
            if kind == "System":
                raise reader.error(f"{SSD_NAME}: nested ssd:System '{elem.get('name')}' is not "
                                   f"supported (only flat systems)")
            if kind != "Component":
                raise reader.error(f"{SSD_NAME}: element ssd:{kind} is not supported in ssd:Elements")
            cname = _attr(reader, elem, "name", f"{SSD_NAME}: ssd:Component")
            where = f"ssd:Component '{cname}'"
            if cname in components:
                raise reader.error(f"{where}: defined twice")
            if "." in cname:
                raise reader.error(f"{where}: component names with dots are not supported")
            ctype = elem.get("type", FMU_TYPE)
            if ctype != FMU_TYPE:
                raise reader.error(f"{where}: type '{ctype}' is not supported (only {FMU_TYPE})")
            source = _attr(reader, elem, "source", where)
            fmu = reader.resolve(source, f"{where} (FMU)")
            components[cname] = {"fmu": str(fmu), "parameters": {}}
            connectors[cname] = {}
            for conns in _children(elem, "ssd", "Connectors"):
                for conn in _children(conns, "ssd", "Connector"):
                    name = _attr(reader, conn, "name", f"{where}: ssd:Connector")
                    typed = [_local(c.tag)[1] for c in conn if _local(c.tag)[0] == NS["ssc"]
                             and _local(c.tag)[1] in _CONNECTOR_TYPES]
                    connectors[cname][name] = typed[0] if typed else ""
            bindings = bindings_of.setdefault(cname, [])
            for pbs in _children(elem, "ssd", "ParameterBindings"):
                for i, binding in enumerate(_children(pbs, "ssd", "ParameterBinding"), start=1):
                    bwhere = f"{where}: ssd:ParameterBinding #{i}"
                    btype = binding.get("type", SSV_TYPE)
                    if btype != SSV_TYPE:
                        raise reader.error(f"{bwhere}: type '{btype}' is not supported (only {SSV_TYPE})")
                    if binding.get("prefix"):
                        raise reader.error(f"{bwhere}: parameter prefixes are not supported")
                    if _children(binding, "ssd", "ParameterMapping"):
                        raise reader.error(f"{bwhere}: ssd:ParameterMapping is not supported")
                    source = binding.get("source")
                    if source:
                        ssv = reader.resolve(source, bwhere)
                        bwhere = f"{source}"
                        pset = reader.parse(ssv, source)
                    else:
                        values = _children(binding, "ssd", "ParameterValues")
                        sets = [s for v in values for s in _children(v, "ssv", "ParameterSet")]
                        if not sets:
                            raise reader.error(f"{bwhere}: neither a source nor inline ssd:ParameterValues")
                        pset = sets[0]
                    for pname, kind_name, value in _read_parameter_set(reader, pset, bwhere):
                        bindings.append((pname, kind_name, value, bwhere))

    if not components:
        raise reader.error(f"{SSD_NAME}: the system has no components")

    # connections
    connections = []
    for conns in _children(system, "ssd", "Connections"):
        for i, conn in enumerate(_children(conns, "ssd", "Connection"), start=1):
            ends = {}
            for key in ("startElement", "startConnector", "endElement", "endConnector"):
                value = conn.get(key)
                if key.endswith("Element") and (value is None or not value.strip()):
                    raise reader.error(f"ssd:Connection #{i}: no {key}: connections to the "
                                       f"system's own connectors are not supported")
                ends[key] = _attr(reader, conn, key, f"ssd:Connection #{i}")
            where = (f"ssd:Connection #{i} ({ends['startElement']}.{ends['startConnector']} -> "
                     f"{ends['endElement']}.{ends['endConnector']})")
            for child in conn:
                raise reader.error(f"{where}: {_local(child.tag)[1]} is not supported "
                                   f"(only plain connections)")
            for ekey, ckey in (("startElement", "startConnector"), ("endElement", "endConnector")):
                comp, name = ends[ekey], ends[ckey]
                if comp not in components:
                    raise reader.error(f"{where}: unknown component '{comp}'")
                if name not in connectors[comp]:
                    raise reader.error(f"{where}: component '{comp}' has no connector '{name}'")
            connections.append({"from": f"{ends['startElement']}.{ends['startConnector']}",
                                "to": f"{ends['endElement']}.{ends['endConnector']}"})

    # master settings
    names = list(components)
    settings: dict[str, Any] = {"master": FOREIGN_DEFAULTS["master"], "order": names}
    output_times = {name: FOREIGN_DEFAULTS["output_time"] for name in names}
    step_size = None
    ours = _annotation(root, ANNOTATION_TYPE)
    if ours is not None:
        awhere = f"{SSD_NAME}: annotation {ANNOTATION_TYPE}"
        masters = _children(ours, "orc", "Master")
        if len(masters) != 1:
            raise reader.error(f"{awhere}: expected one orc:Master element")
        m = masters[0]
        algorithm = m.get("algorithm", settings["master"])
        if algorithm not in MASTERS:
            raise reader.error(f"{awhere}: unknown algorithm '{algorithm}' (allowed: {', '.join(MASTERS)})")
        settings["master"] = algorithm
        step_size = _float_attr(reader, m, "stepSize", f"{awhere}: orc:Master")
        if m.get("order"):
            order = m.get("order").split()
            if sorted(order) != sorted(names):
                raise reader.error(f"{awhere}: order '{m.get('order')}' does not name each "
                                   f"component once (components: {', '.join(names)})")
            settings["order"] = order
        for c in _children(m, "orc", "Component"):
            cname = _attr(reader, c, "name", f"{awhere}: orc:Component")
            if cname not in components:
                raise reader.error(f"{awhere}: orc:Component '{cname}' is not a component of the system")
            ot = c.get("outputTime", output_times[cname])
            if ot not in OUTPUT_TIMES:
                raise reader.error(f"{awhere}: orc:Component '{cname}': unknown outputTime '{ot}' "
                                   f"(allowed: {', '.join(OUTPUT_TIMES)})")
            output_times[cname] = ot
    start_time, ssd_stop = 0.0, None
    experiments = _children(root, "ssd", "DefaultExperiment")
    if experiments:
        exp = experiments[0]
        start_time = _float_attr(reader, exp, "startTime", "ssd:DefaultExperiment") or 0.0
        ssd_stop = _float_attr(reader, exp, "stopTime", "ssd:DefaultExperiment")
        if step_size is None:
            osp = _annotation(exp, OSP_ANNOTATION_TYPE)
            if osp is not None:
                for fixed in osp.iter(_q("osp", "FixedStepAlgorithm")):
                    step_size = _float_attr(reader, fixed, "baseStepSize",
                                            "ssd:DefaultExperiment: osp:FixedStepAlgorithm")
    if master is not None:
        if master not in MASTERS:
            raise reader.error(f"unknown master '{master}' (allowed: {', '.join(MASTERS)})")
        settings["master"] = master

    data: dict[str, Any] = {
        "simulation": {"start_time": start_time, "master": settings["master"], "order": settings["order"]},
        "components": {n: {"fmu": c["fmu"], "output_time": output_times[n], "parameters": {}}
                       for n, c in components.items()},
        "connections": connections,
    }
    # model descriptions: for defaults, parameter types and connection endpoints
    probe = scenario_from_dict({**data, "simulation": {**data["simulation"], "step_size": 1.0,
                                                        "stop_time": start_time + 1.0}},
                               base_dir=root_dir, path=path)
    mds, problems = read_model_descriptions(probe)
    if problems:
        raise reader.error("; ".join(problems))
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
    data["simulation"].update(step_size=step_size, stop_time=float(stop))

    for cname, bindings in bindings_of.items():
        variables = {v.name: v for v in mds[cname].modelVariables}
        fmu_name = Path(components[cname]["fmu"]).name
        for pname, kind_name, value, where in bindings:
            var = variables.get(pname)
            pwhere = f"component '{cname}': {where}: ssv:Parameter '{pname}'"
            if var is None:
                raise reader.error(f"{pwhere}: {fmu_name} has no variable '{pname}'")
            if var.causality not in ("parameter", "input") or var.variability == "constant":
                raise reader.error(f"{pwhere}: variable '{pname}' of {fmu_name} has causality "
                                   f"{var.causality} ({var.variability}) and cannot be set")
            _, allowed = _SSV_READ[kind_name]
            if var.type not in allowed:
                raise reader.error(f"{pwhere}: ssv:{kind_name} value for variable '{pname}', which "
                                   f"is {var.type} in {fmu_name} (write ssv:{_SSV_WRITE.get(var.type, var.type)})")
            data["components"][cname]["parameters"][pname] = value
    for conn in connections:
        for end, causality in (("from", "output"), ("to", "input")):
            comp, var_name = conn[end].split(".", 1)
            var = next((v for v in mds[comp].modelVariables if v.name == var_name), None)
            where = f"ssd:Connection {conn['from']} -> {conn['to']}"
            fmu_name = Path(components[comp]["fmu"]).name
            if var is None:
                raise reader.error(f"{where}: {fmu_name} (component '{comp}') has no variable '{var_name}'")
            if var.causality != causality:
                raise reader.error(f"{where}: {comp}.{var_name} has causality {var.causality}, not {causality}")
            declared = connectors[comp][var_name]
            if declared and declared != var.type:
                raise reader.error(f"{where}: connector {comp}.{var_name} is declared ssc:{declared}, "
                                   f"but the variable is {var.type} in {fmu_name}")

    try:
        scenario = scenario_from_dict(data, base_dir=root_dir, path=path)
    except ScenarioError as exc:
        raise SspError(str(exc)) from None
    problems = validate_against_fmus(scenario, mds)
    if problems:
        raise reader.error("; ".join(problems))
    return scenario


@contextlib.contextmanager
def open_ssp(path: str | os.PathLike, *, workdir: str | os.PathLike | None = None,
             stop_time: float | None = None, master: str | None = None) -> Iterator[Scenario]:
    """``with open_ssp("x.ssp") as scenario:`` reads an SSP into a temporary folder that is
    removed on exit (see :func:`read_ssp`).
    """
    tmp = Path(tempfile.mkdtemp(prefix="ssp_", dir=workdir))
    try:
        yield read_ssp(path, tmp, stop_time=stop_time, master=master)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
