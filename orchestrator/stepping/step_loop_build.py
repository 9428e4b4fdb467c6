"""The compiled stepping loop's library: built once per machine with the system's C compiler, cached.

:func:`step_loop_library` compiles ``step_loop.c`` (beside this file) into a shared library
in a cache folder (``$XDG_CACHE_HOME/rmpct-5r/step_loop``, default
``~/.cache/rmpct-5r/step_loop``) named by a hash of the source, the flags and the compiler,
and loads it with ctypes; later processes load the cached file. The library is written to
a temporary name and renamed into place, so processes compiling at once do not clash
(the name changes with the source, the flags, the compiler's file and the machine's
platform, so a stale or foreign library is never loaded).
Where no compiler is found (``$CC``, else ``cc``, ``gcc`` or ``clang`` on ``PATH``) or the
build fails, it returns ``None`` and warns once per process (a :class:`RuntimeWarning`):
the master then steps with its Python loop. ``RMPCT_STEP_LOOP=python`` chooses the Python
loop without trying.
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
from collections.abc import Callable
from pathlib import Path

__all__ = ["CFLAGS", "LOOP_VARIABLE", "SOURCE", "cache_dir", "find_compiler", "forget_library",
           "python_loop_chosen", "step_loop_library"]

#: The loop's C source.
SOURCE = Path(__file__).with_name("step_loop.c")
#: C99, warnings as errors, no floating-point contraction (``t_k`` and every value as Python computes them).
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror")
#: The environment variable that chooses the Python loop (``python``).
LOOP_VARIABLE = "RMPCT_STEP_LOOP"

_lock = threading.Lock()
_library: ctypes.CDLL | None = None
_tried = False


def python_loop_chosen() -> bool:
    """Whether ``RMPCT_STEP_LOOP=python`` asks for the Python loop.

    Returns
    -------
    bool
    """
    return os.environ.get(LOOP_VARIABLE, "").strip().lower() == "python"


def cache_dir() -> Path:
    """The folder of the compiled loops (``$XDG_CACHE_HOME/rmpct-5r/step_loop``).

    Returns
    -------
    Path
    """
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rmpct-5r" / "step_loop"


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


def _library_name(cc: str) -> str:
    real = os.path.realpath(cc)
    stat = os.stat(real)
    digest = hashlib.sha256(SOURCE.read_bytes())
    digest.update(f"|{' '.join(CFLAGS)}|{real}|{stat.st_size}|{stat.st_mtime_ns}|{sys.platform}|"
                  f"{platform.machine()}".encode())
    return f"step_loop-{digest.hexdigest()[:20]}.so"


def _build(cc: str, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix=target.stem + ".", suffix=".partial", dir=target.parent)
    os.close(fd)
    try:
        proc = subprocess.run([cc, *CFLAGS, str(SOURCE), "-o", partial, "-lm"], capture_output=True, text=True,
                              timeout=120)
        if proc.returncode != 0:
            raise OSError(f"{Path(cc).name} failed: {' '.join((proc.stderr or proc.stdout).split())[:300]}")
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)


def _load() -> ctypes.CDLL:
    cc = find_compiler()
    if cc is None:
        name = os.environ.get("CC") or "cc, gcc or clang"
        raise OSError(f"no C compiler ({name}) on PATH")
    target = cache_dir() / _library_name(cc)
    if not target.is_file():
        _build(cc, target)
    return ctypes.CDLL(str(target))


def step_loop_library(prepare: Callable[[ctypes.CDLL], None]) -> ctypes.CDLL | None:
    """The compiled loop, built on first use; ``None`` (and a warning, once) where it cannot be.

    Parameters
    ----------
    prepare : callable
        Called once with the loaded library (to declare and check its functions); an
        ``OSError`` it raises makes the library unavailable, as a failed build does.

    Returns
    -------
    ctypes.CDLL or None
        The library, loaded as ``ctypes.CDLL`` (its calls release the GIL: pythonfmu's
        FMUs take it back in every FMI call, ctypes' logger callbacks too).
    """
    global _library, _tried
    with _lock:
        if not _tried:
            _tried = True
            try:
                library = _load()
                prepare(library)
                _library = library
            except (OSError, subprocess.SubprocessError) as exc:
                warnings.warn(f"the master steps with its Python loop (slower): the compiled loop is not "
                              f"available ({exc}); set {LOOP_VARIABLE}=python to choose it silently",
                              RuntimeWarning, stacklevel=3)
        return _library


def forget_library() -> None:
    """Forget the loaded library and any failure, so that the next use looks again (for tests)."""
    global _library, _tried
    with _lock:
        _library, _tried = None, False
