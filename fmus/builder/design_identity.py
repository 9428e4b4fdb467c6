"""The design an FMU was built for, as its modelDescription.xml records it.

Every FMU embeds ``design.json`` and its model description carries that design's identity
(``config_sha256``, :func:`fmus.design.config.design_config_sha256`, and ``config_source``)
in a vendor annotation, after ``DefaultExperiment`` as FMI 2.0 orders it::

    <VendorAnnotations>
      <Tool name="rmpct-5r">
        <Design config_sha256="<64 hex digits>" config_source="<file name or default>"/>
      </Tool>
    </VendorAnnotations>

:func:`design_file_identity` reads the identity from a ``design.json``, :func:`vendor_annotations`
writes the element, :func:`fmu_design_identity` reads it back from a built FMU, and
:func:`folder_design_identity` tells which design a build folder holds. A host checks that
every FMU of a co-simulation was built for the same design by comparing them.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, ParseError, SubElement, fromstring

from ..runtime.design_data import is_sha256
from .specs import BuildError

#: The ``Tool`` name of the project's vendor annotation.
TOOL_NAME = "rmpct-5r"


@dataclass(frozen=True)
class DesignIdentity:
    """Which design an FMU or a build folder is for.

    Attributes
    ----------
    config_sha256 : str
        SHA-256 (64 lowercase hex digits) of the design's resolved configuration.
    config_source : str
        Where the configuration came from: its file's name, or ``"default"``.
    """

    config_sha256: str
    config_source: str

    def __post_init__(self) -> None:
        if not is_sha256(self.config_sha256):
            raise ValueError(f"config_sha256 {self.config_sha256!r} is not a SHA-256 (64 lowercase hex digits)")
        if not isinstance(self.config_source, str) or not self.config_source:
            raise ValueError(f"config_source {self.config_source!r} is not a non-empty text")

    @property
    def short(self) -> str:
        """The first 12 hex digits of :attr:`config_sha256` (as messages name a design)."""
        return self.config_sha256[:12]

    def __str__(self) -> str:
        return f"{self.short} ({self.config_source})"


def design_identity(data: Mapping[str, Any]) -> DesignIdentity:
    """The identity recorded in parsed ``design.json`` data (schema ``rmpct-5r.design/4``).

    Parameters
    ----------
    data : mapping
        The parsed file.

    Returns
    -------
    DesignIdentity
        Its ``config_sha256`` and ``config_source``.

    Raises
    ------
    BuildError
        If either is missing or malformed.
    """
    try:
        return DesignIdentity(data["config_sha256"], data["config_source"])
    except KeyError as exc:
        raise BuildError(f"design.json lacks the key {exc.args[0]!r} (schema rmpct-5r.design/4 records "
                         f"the design's identity; re-run 'python -m fmus build')") from None
    except (TypeError, ValueError) as exc:
        raise BuildError(f"design.json: {exc}") from None


def design_file_identity(path: str | Path) -> DesignIdentity:
    """The identity of the design in the file ``path`` (a ``design.json``).

    Parameters
    ----------
    path : str or Path
        The design file.

    Returns
    -------
    DesignIdentity
        Its ``config_sha256`` and ``config_source``.

    Raises
    ------
    BuildError
        If the file cannot be read, is not a JSON object, or records no valid identity.
    """
    try:
        data = json.loads(Path(path).read_bytes())
    except (OSError, ValueError) as exc:
        raise BuildError(f"{path} is not a readable design file ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, Mapping):
        raise BuildError(f"{path} is not a design file (not a JSON object)")
    try:
        return design_identity(data)
    except BuildError as exc:
        raise BuildError(f"{path}: {exc}") from None


def resources_design_identity(resources: tuple[Path, ...] | list[Path]) -> DesignIdentity | None:
    """The identity of the ``design.json`` among an FMU's resource files (``None``: there is none).

    Raises
    ------
    BuildError
        As :func:`design_file_identity`.
    """
    for res in resources:
        if Path(res).name == "design.json":
            return design_file_identity(res)
    return None


def vendor_annotations(identity: DesignIdentity) -> Element:
    """The ``VendorAnnotations`` element that records ``identity`` in a model description."""
    annotations = Element("VendorAnnotations")
    SubElement(SubElement(annotations, "Tool", {"name": TOOL_NAME}), "Design",
               {"config_sha256": identity.config_sha256, "config_source": identity.config_source})
    return annotations


def model_description_identity(xml: bytes | str, where: str = "modelDescription.xml") -> DesignIdentity | None:
    """The design identity a model description's vendor annotation records.

    Parameters
    ----------
    xml : bytes or str
        The model description.
    where : str
        What it is, for the messages.

    Returns
    -------
    DesignIdentity or None
        ``None`` if it has no ``Tool`` annotation named :data:`TOOL_NAME`.

    Raises
    ------
    BuildError
        If the XML is not well-formed, or the annotation is malformed (not exactly one
        ``Design`` element, a missing or invalid attribute).
    """
    try:
        root = fromstring(xml)
    except ParseError as exc:
        raise BuildError(f"{where} is not well-formed XML ({exc})") from None
    tools = [tool for tool in root.findall("VendorAnnotations/Tool") if tool.get("name") == TOOL_NAME]
    if not tools:
        return None
    designs = [design for tool in tools for design in tool.findall("Design")]
    if len(designs) != 1:
        raise BuildError(f"{where}: the {TOOL_NAME} vendor annotation has {len(designs)} Design elements, "
                         f"expected one")
    attrs = designs[0].attrib
    try:
        return DesignIdentity(attrs.get("config_sha256", ""), attrs.get("config_source", ""))
    except ValueError as exc:
        raise BuildError(f"{where}: malformed {TOOL_NAME} Design annotation: {exc}") from None


def fmu_design_identity(fmu: str | Path) -> DesignIdentity | None:
    """The design an FMU was built for, from its modelDescription.xml's vendor annotation.

    Parameters
    ----------
    fmu : str or Path
        The ``.fmu`` file (pythonfmu or native).

    Returns
    -------
    DesignIdentity or None
        ``None`` if the model description has no such annotation (an FMU of another tool,
        or one built before the annotation existed).

    Raises
    ------
    BuildError
        In one line, if the file is not a readable FMU (missing, not a zip archive, no
        modelDescription.xml, not XML) or the annotation is malformed.
    """
    fmu = Path(fmu)
    try:
        with zipfile.ZipFile(fmu) as archive:
            xml = archive.read("modelDescription.xml")
    except KeyError:
        raise BuildError(f"{fmu} is not an FMU: it has no modelDescription.xml") from None
    except (OSError, zipfile.BadZipFile) as exc:
        raise BuildError(f"{fmu} is not a readable FMU ({type(exc).__name__}: {exc})") from None
    return model_description_identity(xml, f"{fmu}: modelDescription.xml")


def folder_design_identity(out_dir: str | Path) -> DesignIdentity | None:
    """The design a build folder holds (its ``design.json``; :func:`~.design_step.folder_design`).

    Parameters
    ----------
    out_dir : str or Path
        The build folder.

    Returns
    -------
    DesignIdentity or None
        ``None`` when the folder has no ``design.json``. An older ``design.json`` (schema
        3) is identified by the configuration it echoes, its source ``"unknown ..."``.

    Raises
    ------
    BuildError
        If ``design.json`` exists but cannot be identified.
    """
    from .design_step import folder_design

    held = folder_design(Path(out_dir))
    if held is None:
        return None
    try:
        return DesignIdentity(*held)
    except ValueError as exc:
        raise BuildError(f"{Path(out_dir) / 'design.json'}: {exc}") from None
