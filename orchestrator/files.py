"""Files that are never seen half-written: one atomic writer and one staged output folder.

:func:`write_atomic` writes a file under a temporary name in the target folder, syncs it
and moves it over the target with ``os.replace``; on any error nothing is left behind.
:func:`staged_output` does the same for a set of files: they are written into a hidden
folder inside the output folder and moved into place only when all of them were written.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["staged_output", "write_atomic"]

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
    ``out`` keeps what it had.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stage = out / f".partial-{os.getpid()}"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir()
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    for entry in sorted(stage.iterdir(), key=lambda e: (e.suffix == ".md", e.name)):
        target = out / entry.name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(entry, target)
    stage.rmdir()
