"""Shared libraries compiled on the user's machine once, and kept by content.

Two parts of the project run C in the host process through ctypes: the master's stepping
loop (:mod:`orchestrator.stepping.step_loop_build`) and the offline design's plant step
(:mod:`fmus.design.compiled_plant`). :func:`cached_library` builds both. It writes the given
files into a fresh folder and compiles them there, so that nothing but those files takes part
(no header lying beside a source elsewhere can stand in for one given here), with
:func:`find_compiler`'s compiler, and renames the library into
``$XDG_CACHE_HOME/rmpct-5r/<kind>/`` (default ``~/.cache/rmpct-5r/<kind>/``) under a hash of
every file's name and bytes, the flags, the compiler's file and the platform. A changed file
gives a new library and a library is never loaded for other sources; processes building at
once do not clash (each compiles in a folder of its own, and the rename is atomic). A kind's
folder keeps its :data:`KEPT` newest libraries. :class:`LoadedOnce` loads such a library once
per process, and where it cannot be, warns once and gives ``None``: the caller's Python serves.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

__all__ = ["KEPT", "LoadedOnce", "cache_root", "cached_library", "find_compiler"]

#: How many libraries of one kind the cache keeps (the newest): enough for a few checkouts side by side.
KEPT = 8


def cache_root() -> Path:
    """The project's cache folder on this machine (``$XDG_CACHE_HOME/rmpct-5r``).

    Returns
    -------
    Path
    """
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rmpct-5r"


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` if set (``None`` if it is not on ``PATH``), else ``cc``, ``gcc`` or ``clang``.

    Returns
    -------
    str or None
        Its path.
    """
    chosen = os.environ.get("CC")
    for name in [chosen] if chosen else ["cc", "gcc", "clang"]:
        path = shutil.which(name)
        if path is not None:
            return path
    return None


def _library_path(kind: str, cc: str, files: Mapping[str, bytes], sources: Sequence[str], flags: Sequence[str],
                  libraries: Sequence[str]) -> Path:
    real = os.path.realpath(cc)
    stat = os.stat(real)
    digest = hashlib.sha256()
    for name in sorted(files):
        digest.update(name.encode() + b"\0" + hashlib.sha256(files[name]).digest())
    digest.update(f"|{' '.join(flags)}|{' '.join(sources)}|{' '.join(libraries)}|{real}|{stat.st_size}|"
                  f"{stat.st_mtime_ns}|{sys.platform}|{platform.machine()}".encode())
    return cache_root() / kind / f"{kind}-{digest.hexdigest()[:20]}.so"


def _prune(folder: Path, kind: str, keep: Path) -> None:
    """Remove all but the :data:`KEPT` newest libraries of ``kind`` (never ``keep``); errors ignored."""
    try:
        built = sorted(folder.glob(f"{kind}-*.so"), key=lambda p: p.stat().st_mtime_ns, reverse=True)
    except OSError:
        return
    for old in built[KEPT:]:
        if old != keep:
            try:
                old.unlink()
            except OSError:
                pass


def cached_library(kind: str, files: Mapping[str, bytes], sources: Sequence[str], flags: Sequence[str],
                   libraries: Sequence[str] = ("-lm",)) -> Path:
    """The shared library of ``files``: the cached one, else compiled now (see the module docstring).

    Parameters
    ----------
    kind : str
        What the library is (``"step_loop"``): its cache folder and its files' prefix.
    files : mapping of str to bytes
        Every file the build reads, by file name (sources and headers).
    sources : sequence of str
        The names among ``files`` that are compiled.
    flags : sequence of str
        The compiler's flags (``-shared`` and ``-fPIC`` among them).
    libraries : sequence of str
        The linker's libraries.

    Returns
    -------
    Path
        The library, ready for ``ctypes.CDLL``.

    Raises
    ------
    OSError
        No compiler, a failed build (its first lines in the message) or a cache that cannot be written.
    """
    cc = find_compiler()
    if cc is None:
        raise OSError(f"no C compiler ({os.environ.get('CC') or 'cc, gcc or clang'}) on PATH")
    target = _library_path(kind, cc, files, sources, flags, libraries)
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"{kind}.", dir=target.parent) as work:
        for name, data in files.items():
            (Path(work) / name).write_bytes(data)
        partial = Path(work) / target.name
        try:
            proc = subprocess.run([cc, *flags, "-I", work, *(str(Path(work) / s) for s in sources),
                                   "-o", str(partial), *libraries],
                                  capture_output=True, text=True, errors="replace", timeout=120)
        except subprocess.SubprocessError as exc:
            raise OSError(f"{Path(cc).name} did not finish: {exc}") from None
        if proc.returncode != 0:
            raise OSError(f"{Path(cc).name} failed: {' '.join((proc.stderr or proc.stdout).split())[:300]}")
        os.replace(partial, target)
    _prune(target.parent, kind, target)
    return target


class LoadedOnce:
    """A compiled library loaded on first use, once per process; ``None`` and one warning where it cannot be.

    Parameters
    ----------
    load : callable
        ``load()`` builds (:func:`cached_library`) and loads the library.
    what : str
        What the library is, for the warning (``"loop"``: "the compiled loop is not available").
    fallback : str
        What serves without it, for the warning (``"the master steps with its Python loop"``).
    variable : str
        The environment variable whose value ``python`` chooses the fallback without trying.
    errors : tuple of exception types
        What building, loading or preparing may raise for a library that cannot be had
        (anything else propagates).
    """

    def __init__(self, load: Callable[[], ctypes.CDLL], what: str, fallback: str, variable: str,
                 errors: tuple[type[Exception], ...] = (OSError, subprocess.SubprocessError)) -> None:
        self._load, self._errors = load, errors
        self._what, self._fallback, self._variable = what, fallback, variable
        self._lock = threading.Lock()
        self._library: ctypes.CDLL | None = None
        self._tried = False

    def get(self, prepare: Callable[[ctypes.CDLL], None] | None = None, stacklevel: int = 3) -> ctypes.CDLL | None:
        """The library, loaded on the first call; ``None`` (and a :class:`RuntimeWarning` once) where it cannot be.

        Parameters
        ----------
        prepare : callable, optional
            Called once with the loaded library (to declare and check its functions); what it
            raises of ``errors`` makes the library unavailable, as a failed build does.
        stacklevel : int
            The warning's ``stacklevel``, counted from the caller of :meth:`get`.

        Returns
        -------
        ctypes.CDLL or None
        """
        with self._lock:
            if not self._tried:
                self._tried = True
                try:
                    library = self._load()
                    if prepare is not None:
                        prepare(library)
                    self._library = library
                except self._errors as exc:
                    warnings.warn(f"{self._fallback} (slower): the compiled {self._what} is not available ({exc}); "
                                  f"set {self._variable}=python to choose it silently", RuntimeWarning,
                                  stacklevel=stacklevel + 1)
            return self._library

    def forget(self) -> None:
        """Forget the loaded library and any failure, so that the next use looks again (for tests)."""
        with self._lock:
            self._library, self._tried = None, False
