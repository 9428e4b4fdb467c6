"""Files that are never seen half-written: one atomic writer and one staged output folder.

:func:`write_atomic` writes a file under a temporary name in the target folder, syncs it
and moves it over the target with ``os.replace``; on any error nothing is left behind.
:func:`staged_output` does the same for a set of files: they are written into a hidden
folder inside the output folder and moved into place only when all of them were written.
:func:`check_output_folder` is the check before a command works: is the output folder one
that can be written.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from .errors import OrchestratorError

__all__ = ["OutputFolderError", "check_output_folder", "staged_output", "write_atomic"]


class OutputFolderError(OrchestratorError):
    """An output folder that cannot be created or written (one-line message)."""

_UMASK = os.umask(0)
os.umask(_UMASK)


def write_atomic(path: str | os.PathLike, content: str | bytes | Callable[[Path], object], *,
                 newline: str | None = None) -> Path:
    """Write ``path`` atomically.

    Parameters
    ----------
    path : path-like
        The file to write; its folder must exist.
    content : str, bytes or callable
        The text (UTF-8), the bytes, or a function that writes the file at the temporary
        path it is given (e.g. ``figure.savefig``, ``zipfile.ZipFile``).
    newline : str, optional
        Passed to :func:`open` for text content (``""`` writes the text as it is).

    Returns
    -------
    Path
        ``path``. The file gets the usual permissions (not ``mkstemp``'s 0600).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.",
                               suffix=".tmp" + path.suffix)
    try:
        if isinstance(content, str):
            with os.fdopen(fd, "w", encoding="utf-8", newline=newline) as f:
                f.write(content)
                f.flush()
                os.fsync(f.fileno())
        elif isinstance(content, bytes | bytearray):
            with os.fdopen(fd, "wb") as f:
                f.write(content)
                f.flush()
                os.fsync(f.fileno())
        else:
            os.close(fd)
            content(Path(tmp))
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


@contextlib.contextmanager
def staged_output(out: str | os.PathLike) -> Iterator[Path]:
    """A hidden folder inside ``out`` whose entries replace ``out``'s when the block succeeds.

    ``with staged_output(out) as stage:`` creates ``out`` if needed and an empty
    ``out/.partial-<pid>``; whatever the block writes there is moved into ``out`` (an entry
    of the same name is replaced) when it ends normally, markdown files last (a reader who
    finds a report finds its figures). When it raises, the staging folder is removed and
    ``out`` keeps what it had (the folders it created for ``out`` are removed again). An
    ``out`` that cannot be created raises :class:`OutputFolderError`.
    """
    out = check_output_folder(out)  # a file, a device, below a file, not writable: one line naming it
    created = _missing_folders(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = out / f".partial-{os.getpid()}"
        if stage.exists():
            shutil.rmtree(stage)
        stage.mkdir()
    except OSError as exc:
        _remove_empty(created)
        raise OutputFolderError(f"cannot write the output folder {out}: {exc.strerror or exc}") from None
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        _remove_empty(created)
        raise
    for entry in sorted(stage.iterdir(), key=lambda e: (e.suffix == ".md", e.name)):
        target = out / entry.name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(entry, target)
    stage.rmdir()


def check_output_folder(out: str | os.PathLike, what: str = "the output folder") -> Path:
    """Check that ``out`` names a folder that exists or can be created, and can be written.

    The check creates an empty folder there (in ``out``, or in the nearest of its parents
    that exists) and removes it at once; it leaves nothing behind.

    Parameters
    ----------
    out : path-like
        The output folder; ``""`` (which would mean the current folder) is refused.
    what : str, optional
        How messages name it (e.g. ``"--out"``).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    OutputFolderError
        Naming ``out`` and why: empty, not a folder (a file, a device, ...), below a
        non-folder, or not writable.
    """
    if not os.fspath(out):
        raise OutputFolderError(f"{what} is empty: name the folder to write to (e.g. 'results', or '.' for "
                                f"the current folder)")
    path = Path(out)
    try:
        existing = next((p for p in (path, *path.parents) if p.exists() or p.is_symlink()), Path("."))
    except OSError as exc:  # a name longer than the system allows, ...
        raise OutputFolderError(f"{what} {path} cannot be a folder: {exc.strerror or exc}") from None
    if not existing.is_dir():
        if existing == path:
            raise OutputFolderError(f"{what} {path} is {_kind(path)}, not a folder: name a folder to write to")
        raise OutputFolderError(f"{what} {path} cannot be created: {existing} is {_kind(existing)}, not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".write-check-", dir=existing))
    except OSError as exc:
        where = "written" if existing == path else f"created in {existing}"
        raise OutputFolderError(f"{what} {path} cannot be {where}: {exc.strerror or exc}") from None
    return path


def _kind(path: Path) -> str:
    """What ``path`` is, in words (``a file``, ``a character device``, ...)."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return "a broken link" if path.is_symlink() else "missing"
    for test, words in ((stat.S_ISREG, "a file"), (stat.S_ISCHR, "a character device"),
                        (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a pipe"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return words
    return "a special file"


def _missing_folders(out: Path) -> list[Path]:
    """``out`` and its parents that do not exist yet, deepest first."""
    missing = []
    for folder in (out, *out.parents):
        if folder.exists() or folder.is_symlink():
            break
        missing.append(folder)
    return missing


def _remove_empty(folders: list[Path]) -> None:
    """Remove ``folders`` (deepest first) that are empty; stop at the first that is not."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return
