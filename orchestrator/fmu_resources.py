"""A copy of an FMU with files added to (or replaced in) its ``resources/`` folder.

:func:`with_resource_files` writes the copy atomically (:func:`orchestrator.files.write_atomic`)
under a name keyed by its content, so the same FMU with the same files always maps to one
file, which is reused when it is already there. It knows FMI archives, nothing of what the
files mean to the FMU.
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path

from .errors import OrchestratorError
from .files import write_atomic

__all__ = ["FmuResourceError", "resource_copy_name", "with_resource_files"]

#: Hex digits of the content hash in a copy's name.
HASH_DIGITS = 12
_RESOURCES = "resources/"


class FmuResourceError(OrchestratorError, ValueError):
    """A resource file that cannot be added to an FMU; the message is one line."""


def _check_name(name: object) -> str:
    """``name`` if it is a plain file name, else a :class:`FmuResourceError`."""
    if (not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name
            or "\x00" in name or name != name.strip() or any(ord(c) < 32 for c in name)):
        raise FmuResourceError(f"resource name {name!r} is not a plain file name (no folders, '/', '\\' or '..')")
    return name


def _read(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise FmuResourceError(f"{what} {path} cannot be read: {exc.strerror or exc}") from None


def resource_copy_name(fmu_bytes: bytes, stem: str, files: Mapping[str, bytes]) -> str:
    """The file name of the copy: ``<stem>-<hash>.fmu``.

    Parameters
    ----------
    fmu_bytes : bytes
        The original FMU archive.
    stem : str
        The original's file name without ``.fmu``.
    files : mapping of str to bytes
        The resource names and their contents.

    Returns
    -------
    str
        ``<stem>-<h>.fmu``, ``h`` the first :data:`HASH_DIGITS` hex digits of the SHA-256 of
        the FMU's bytes, then every name (sorted) and its file's bytes, each length-prefixed.
    """
    digest = hashlib.sha256()
    digest.update(len(fmu_bytes).to_bytes(8, "little"))
    digest.update(fmu_bytes)
    for name in sorted(files):
        for part in (name.encode("utf-8"), files[name]):
            digest.update(len(part).to_bytes(8, "little"))
            digest.update(part)
    return f"{stem}-{digest.hexdigest()[:HASH_DIGITS]}.fmu"


def with_resource_files(fmu: str | os.PathLike, files: Mapping[str, str | os.PathLike],
                        out_dir: str | os.PathLike) -> Path:
    """A copy of ``fmu`` whose ``resources/<name>`` holds each of ``files``.

    Every entry of the original is copied as it is (compressed the same way), but those
    replaced; the added files are deflated. The copy is written atomically into
    ``out_dir`` (created if missing) under :func:`resource_copy_name`; an existing file of
    that name is the same content and is returned as it is.

    Parameters
    ----------
    fmu : path-like
        The FMU archive.
    files : mapping of str to path-like
        Resource file name (a plain name: no folder, no ``/``, backslash or ``..``) → the local
        file whose bytes it gets.
    out_dir : path-like
        The folder of the copies.

    Returns
    -------
    Path
        The copy.

    Raises
    ------
    FmuResourceError
        In one line: a name that is not a plain file name, an unreadable file, no files, or
        an FMU that is not a zip archive.
    """
    fmu, out_dir = Path(fmu), Path(out_dir)
    if not files:
        raise FmuResourceError(f"no resource files to add to {fmu}")
    contents = {_check_name(name): _read(Path(path), f"resource file for {name}") for name, path in files.items()}
    original = _read(fmu, "FMU")
    stem = fmu.name[:-4] if fmu.name.lower().endswith(".fmu") else fmu.name
    target = out_dir / resource_copy_name(original, stem, contents)
    if target.is_file():
        return target
    try:
        with zipfile.ZipFile(fmu) as source:
            entries = [(info, source.read(info)) for info in source.infolist()
                       if info.filename.removeprefix("./") not in {_RESOURCES + n for n in contents}]
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise FmuResourceError(f"FMU {fmu} is not a readable zip archive: {exc}") from None

    def write(path: Path) -> None:
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as copy:
            for info, data in entries:
                copy.writestr(info, data)
            for name in sorted(contents):  # a fixed date: the same inputs give the same bytes
                info = zipfile.ZipInfo(_RESOURCES + name, date_time=(1980, 1, 1, 0, 0, 0))
                info.external_attr = 0o644 << 16
                copy.writestr(info, contents[name], zipfile.ZIP_DEFLATED)

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_atomic(target, write)
    except OSError as exc:
        raise FmuResourceError(f"cannot write the FMU copy {target}: {exc.strerror or exc}") from None
    return target
