"""An FMU's ``resources/`` folder: copies with files added, and where pythonfmu finds it.

:func:`with_resource_files` writes a copy of an FMU with files added to (or replaced in) its
``resources/`` folder, atomically (:func:`orchestrator.files.write_atomic`) under a name keyed
by its content, so the same FMU with the same files always maps to one file, which is reused
when it is already there. It knows FMI archives, nothing of what the files mean to the FMU.

pythonfmu 0.7's binary does not decode the resource URI it is given: it replaces every
``%20`` by a space and deletes ``file://`` (its ``fmi2.cpp``, ``fmi2Instantiate``), and when
the result is not the extracted ``resources/`` folder with ``slavemodule.txt`` and the module
it names, ``fmi2Instantiate`` calls a null Python object and the process dies with SIGSEGV
(``PySlaveInstance.cpp``: ``findClass`` returns null without a Python exception, which
``handle_py_exception`` ignores). fmpy passes the percent-encoded URI of the folder, so a
folder path with any character that is escaped but a space (``^``, ``%``, ``é``...) crashes.
:func:`pythonfmu_extraction_folder` gives a folder whose URI pythonfmu reads back right, and
:func:`pythonfmu_resources_problem` the reason pythonfmu would not find its slave in one.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path

from .errors import OrchestratorError
from .files import write_atomic

__all__ = ["FmuResourceError", "is_pythonfmu", "pythonfmu_decoded_path", "pythonfmu_extraction_folder",
           "pythonfmu_reads_uri_of", "pythonfmu_resources_problem", "resource_copy_name", "with_resource_files"]

#: Hex digits of the content hash in a copy's name.
HASH_DIGITS = 12
_RESOURCES = "resources/"
#: The file in ``resources/`` whose first line names a pythonfmu FMU's slave module.
SLAVE_MODULE_FILE = "slavemodule.txt"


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


def is_pythonfmu(fmu: str | os.PathLike) -> bool:
    """Whether ``fmu`` is a pythonfmu FMU: its archive has ``resources/slavemodule.txt``.

    Parameters
    ----------
    fmu : path-like
        The FMU archive.

    Returns
    -------
    bool
        False also for a file that is not a readable zip archive.
    """
    try:
        with zipfile.ZipFile(fmu) as archive:
            names = {name.removeprefix("./") for name in archive.namelist()}
    except (zipfile.BadZipFile, OSError, EOFError):
        return False
    return _RESOURCES + SLAVE_MODULE_FILE in names


def pythonfmu_decoded_path(uri: str) -> str:
    """The path pythonfmu 0.7's ``fmi2Instantiate`` makes of a resource URI.

    Every ``%20`` becomes a space and the first ``file://`` (``file:///`` on Windows) is
    deleted; nothing else is decoded.

    Parameters
    ----------
    uri : str
        The ``fmuResourceLocation``.

    Returns
    -------
    str
    """
    path = uri.replace("%20", " ")
    scheme = "file:///" if os.name == "nt" else "file://"
    at = path.find("file://")
    return path if at < 0 else path[:at] + path[at + len(scheme):]


def pythonfmu_reads_uri_of(folder: str | os.PathLike) -> bool:
    """Whether pythonfmu reads the URI fmpy makes of ``<folder>/resources`` back as that folder.

    Parameters
    ----------
    folder : path-like
        An absolute folder (the extraction folder).

    Returns
    -------
    bool
        True when the folder's path has no character that a file URI escapes, but spaces.
    """
    resources = Path(folder, "resources")
    return pythonfmu_decoded_path(resources.as_uri()) == resources.as_posix()


def _temporary_folders() -> list[str]:
    """Where a pythonfmu FMU may be extracted: TMPDIR, then the system's temporary folders."""
    bases = [tempfile.gettempdir()]
    if os.name != "nt":
        bases += ["/tmp", "/var/tmp", "/usr/tmp"]
    return bases + [os.getcwd()]


def pythonfmu_extraction_folder(unzipdir: str | os.PathLike) -> Path:
    """The folder to extract a pythonfmu FMU into, instead of ``unzipdir`` if need be.

    Parameters
    ----------
    unzipdir : path-like
        The folder the caller chose.

    Returns
    -------
    Path
        ``unzipdir`` (absolute) if pythonfmu reads its resource URI back
        (:func:`pythonfmu_reads_uri_of`); else a new empty folder
        ``orchestrator-fmu-*`` in the first of TMPDIR, ``/tmp``, ``/var/tmp``, ``/usr/tmp``
        and the working folder whose path pythonfmu reads.

    Raises
    ------
    FmuResourceError
        In one line, if none of them is such a folder and writable.
    """
    unzipdir = Path(os.path.abspath(unzipdir))
    if pythonfmu_reads_uri_of(unzipdir):
        return unzipdir
    bases = _temporary_folders()
    for base in bases:
        base = os.path.abspath(base)
        if pythonfmu_reads_uri_of(Path(base, "orchestrator-fmu-x")) and os.path.isdir(base):
            try:
                return Path(tempfile.mkdtemp(prefix="orchestrator-fmu-", dir=base))
            except OSError:
                continue
    raise FmuResourceError(
        f"cannot extract a pythonfmu FMU into {unzipdir}: pythonfmu decodes no character of its resource "
        f"URI but spaces, and none of {', '.join(dict.fromkeys(bases))} is a writable folder whose path has "
        "only letters, digits, spaces and '-._~/'; set TMPDIR to one")


def pythonfmu_resources_problem(resources: str | os.PathLike) -> str | None:
    """Why pythonfmu would not find its slave in ``resources`` (its ``fmi2Instantiate`` then crashes).

    Parameters
    ----------
    resources : path-like
        The extracted ``resources/`` folder of a pythonfmu FMU.

    Returns
    -------
    str or None
        One line naming the missing file, or None if ``slavemodule.txt`` names a module whose
        ``.py`` file is there.
    """
    resources = Path(resources)
    try:
        with open(resources / SLAVE_MODULE_FILE, "rb") as listing:
            module = listing.readline().rstrip(b"\n").decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        return f"{resources / SLAVE_MODULE_FILE} cannot be read: {getattr(exc, 'strerror', None) or exc}"
    if not module or not (resources / f"{module}.py").is_file():
        return f"{resources / SLAVE_MODULE_FILE} names the module {module!r}, which has no .py file there"
    return None
