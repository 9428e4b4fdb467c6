"""The archive level of reading an SSP: extraction, files, XML and its attributes.

:func:`extract` unpacks an ``.ssp`` archive (refusing members outside it); :class:`Archive`
reads its XML files and the files they reference, and turns every problem into an
:class:`~orchestrator.ssp.model.SspError` naming the archive.
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlparse
from xml.etree import ElementTree as ET

from .model import SspError, first_line
from .model import qualified as _q

__all__ = ["Archive", "annotation", "children", "extract"]


def extract(archive_path: Path, workdir: Path, label: str) -> Path:
    """Extract an archive into ``workdir/ssp``.

    Parameters
    ----------
    archive_path : Path
        The ``.ssp`` file.
    workdir : Path
        The folder to extract into (its ``ssp`` subfolder).
    label : str
        The archive, for messages.

    Returns
    -------
    Path
        The folder of the extracted archive.

    Raises
    ------
    SspError
        If the file is missing, not a zip archive, damaged, or has a member that points
        outside it.
    """
    try:
        archive = zipfile.ZipFile(archive_path)
    except FileNotFoundError:
        raise SspError(f"{label}: SSP file not found") from None
    except IsADirectoryError:
        raise SspError(f"{label}: is a folder, not an .ssp archive") from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise SspError(f"{label}: not a valid SSP archive (a zip file): {first_line(exc)}") from None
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
            raise SspError(f"{label}: the archive is damaged: {first_line(exc)}") from None
    return target


def children(elem: ET.Element, prefix: str, tag: str) -> list[ET.Element]:
    """The children ``prefix:tag`` of ``elem``.

    Parameters
    ----------
    elem : Element
        The parent.
    prefix, tag : str
        The children's namespace prefix and local name.

    Returns
    -------
    list of Element
    """
    return elem.findall(_q(prefix, tag))


def annotation(root: ET.Element, type_name: str) -> ET.Element | None:
    """The ``ssc:Annotation`` of type ``type_name`` in the ``ssd:Annotations`` of ``root``.

    Parameters
    ----------
    root : Element
        The annotated element.
    type_name : str
        The annotation's ``type``.

    Returns
    -------
    Element or None
    """
    for group in children(root, "ssd", "Annotations"):
        for annotation in children(group, "ssc", "Annotation"):
            if annotation.get("type") == type_name:
                return annotation
    return None


class Archive:
    """The files of one SSP being read.

    Parameters
    ----------
    label : str
        The archive as messages name it.
    root_dir : Path
        The folder holding ``SystemStructure.ssd`` (an extracted archive).
    """

    def __init__(self, label: str, root_dir: Path) -> None:
        self.label = label
        self.root_dir = root_dir

    # ----------------------------------------------------------------------------------
    # files and attributes

    def error(self, message: str) -> SspError:
        """An :class:`SspError` ``"<archive>: <message>"``.

        Parameters
        ----------
        message : str
            The problem.

        Returns
        -------
        SspError
        """
        return SspError(f"{self.label}: {message}")

    def parse(self, path: Path, what: str) -> ET.Element:
        """The root element of an XML file of the archive.

        Parameters
        ----------
        path : Path
            The file.
        what : str
            Its name in messages.

        Returns
        -------
        Element

        Raises
        ------
        SspError
            If it cannot be read or is malformed.
        """
        try:
            return ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise self.error(f"{what}: malformed XML: {first_line(exc)}") from None
        except OSError as exc:
            raise self.error(f"{what}: cannot be read: {first_line(exc)}") from None

    def resolve(self, source: str, where: str) -> Path:
        """A file referenced relative to the SSD (a relative URI or a ``file:`` URI).

        Parameters
        ----------
        source : str
            The reference.
        where : str
            The referencing element, for messages.

        Returns
        -------
        Path

        Raises
        ------
        SspError
            If it is not a file in the archive: another scheme, missing, or (symbolic links
            followed) outside the archive's folder.
        """
        parsed = urlparse(source)
        if parsed.scheme in ("", "file") and not parsed.netloc:
            rel = unquote(parsed.path)
        elif len(parsed.scheme) == 1:  # a Windows drive letter
            rel = source
        else:
            raise self.error(f"{where}: source '{source}' is not a file in the archive "
                             f"(only relative paths and file: URIs are supported)")
        path = Path(rel) if Path(rel).is_absolute() else self.root_dir / rel
        try:
            inside = path.resolve().is_relative_to(self.root_dir.resolve())
        except (OSError, RuntimeError):  # a symbolic link loop
            inside = False
        if not inside:
            raise self.error(f"{where}: source '{source}' is outside the archive's folder")
        if not path.is_file():
            raise self.error(f"{where}: source '{source}' not found in the archive")
        return path

    def attr(self, elem: ET.Element, name: str, where: str) -> str:
        """The required attribute ``name`` of ``elem``, stripped (missing or blank: :class:`SspError`)."""
        value = elem.get(name)
        if value is None or not value.strip():
            raise self.error(f"{where}: missing attribute '{name}'")
        return value.strip()

    def float_attr(self, elem: ET.Element, name: str, where: str) -> float | None:
        """An optional number attribute (arguments as :meth:`attr`).

        Returns
        -------
        float or None
            ``None`` if the attribute is missing.

        Raises
        ------
        SspError
            If it is not a finite number.
        """
        value = elem.get(name)
        if value is None:
            return None
        try:
            result = float(value)
        except ValueError:
            raise self.error(f"{where}: attribute {name}='{value}' is not a number") from None
        if not math.isfinite(result):
            raise self.error(f"{where}: attribute {name}='{value}' is not finite")
        return result
