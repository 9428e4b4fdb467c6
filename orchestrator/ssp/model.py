"""What the SSP writer and reader share: namespaces, names, value formats, the step in ns.

SSP 1.0 namespaces with the prefixes ``ssd``/``ssc``/``ssv`` (libcosim's reader matches
them literally, so they are registered with ElementTree), the OSP annotation and the
orchestrator's own (``orc``), the SSV value types each FMU type is written as and may be
read from, and :class:`SspError`.
"""

from __future__ import annotations

import math
from typing import Any
from xml.etree import ElementTree as ET

from ..scenario import ScenarioError

__all__ = ["ANNOTATION_TYPE", "CONNECTOR_TYPES", "FMU_TYPE", "FOREIGN_DEFAULTS", "NS", "OSP_ANNOTATION_TYPE",
           "SSD_NAME", "SSV_READ", "SSV_TYPE", "SSV_WRITE", "SspError", "first_line", "format_value", "local_name",
           "parse_value", "qualified", "step_size_nanoseconds"]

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
#: The master settings of an SSP without the orchestrator's annotation.
FOREIGN_DEFAULTS = {"master": "jacobi", "order": "ssd:Elements order", "output_time": "step_end"}

#: FMU variable type -> the SSV 1.0 element its parameter values are written as.
SSV_WRITE = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean",
             "String": "String"}
#: SSV element -> (value kind, FMU types it may set).
SSV_READ = {
    "Real": ("float", ("Real",)), "Float64": ("float", ("Real",)), "Float32": ("float", ("Real",)),
    "Integer": ("int", ("Integer", "Enumeration")),
    **{name: ("int", ("Integer", "Enumeration"))
       for name in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")},
    "Boolean": ("bool", ("Boolean",)), "String": ("str", ("String",)),
}
#: The ``ssc`` type elements of a connector.
CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


class SspError(ScenarioError):
    """An SSP archive that cannot be written or read (one-line message naming the element)."""


def qualified(prefix: str, tag: str) -> str:
    """The ElementTree tag ``{uri}tag`` of ``prefix:tag``.

    Parameters
    ----------
    prefix : str
        A key of :data:`NS`.
    tag : str
        The local name.

    Returns
    -------
    str
    """
    return f"{{{NS[prefix]}}}{tag}"


def local_name(tag: str) -> tuple[str | None, str]:
    """``(namespace, local name)`` of an ElementTree tag.

    Parameters
    ----------
    tag : str
        ``{uri}name`` or ``name``.

    Returns
    -------
    tuple
        The namespace URI (``None`` without one) and the local name.
    """
    if tag.startswith("{"):
        uri, _, name = tag[1:].partition("}")
        return uri, name
    return None, tag


def first_line(exc: BaseException) -> str:
    """:func:`orchestrator.errors.one_line` of the message stripped of surrounding blanks.

    Parameters
    ----------
    exc : BaseException
        The exception (of a zip, XML or file operation).

    Returns
    -------
    str
    """
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def step_size_nanoseconds(step_size: float) -> int:
    """The step as a whole number of nanoseconds.

    "Whole" means ``step_size`` is the double nearest to ``n`` ns (``n / 1e9 == step_size``),
    so that an importer that counts time in nanoseconds hands the FMUs the same step.

    Parameters
    ----------
    step_size : float
        The communication step [s].

    Returns
    -------
    int

    Raises
    ------
    SspError
        If the step is not positive or not a whole number of nanoseconds.
    """
    if not (math.isfinite(step_size) and step_size > 0):
        raise SspError(f"step size {step_size!r} must be a positive number")
    n = round(step_size * 1e9)
    if n < 1 or n / 1e9 != step_size:
        raise SspError(f"step size {step_size!r} s is not a whole number of nanoseconds "
                       f"(SSP importers such as libcosim count time in ns); use e.g. {max(n, 1) / 1e9!r}")
    return n


def format_value(value: Any, vtype: str) -> str:
    """The SSV ``value`` attribute of a parameter value (Reals with ``repr``: exact).

    Parameters
    ----------
    value : Any
        The value.
    vtype : str
        The FMU variable's type.

    Returns
    -------
    str

    Raises
    ------
    SspError
        If a Real value is not finite.
    """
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


def parse_value(kind: str, text: str) -> Any:
    """The value of an SSV ``value`` attribute.

    Parameters
    ----------
    kind : str
        ``"float"``, ``"int"``, ``"bool"`` or ``"str"`` (:data:`SSV_READ`).
    text : str
        The attribute, stripped.

    Returns
    -------
    float, int, bool or str

    Raises
    ------
    ValueError
        If ``text`` is not a valid (finite) value of the kind.
    """
    if kind == "float":
        value = float(text)
        if not math.isfinite(value):
            raise ValueError(text)
        return value
    if kind == "int":
        return int(text)
    if kind == "bool":
        if text in ("true", "1"):
            return True
        if text in ("false", "0"):
            return False
        raise ValueError(text)
    return text
