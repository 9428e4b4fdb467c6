"""The compiled stepping loop's library: built once per machine with the system's C compiler, cached.

:func:`step_loop_library` compiles ``step_loop.c`` (beside this file) with
:func:`orchestrator.native_library.cached_library` (into ``$XDG_CACHE_HOME/rmpct-5r/step_loop``,
default ``~/.cache/rmpct-5r/step_loop``, named by a hash of the source, the flags, the compiler
and the platform, so a stale or foreign library is never loaded) and loads it with ctypes;
later processes load the cached file.
Where no compiler is found (``$CC``, else ``cc``, ``gcc`` or ``clang`` on ``PATH``) or the
build fails, it returns ``None`` and warns once per process (a :class:`RuntimeWarning`):
the master then steps with its Python loop. ``RMPCT_STEP_LOOP=python`` chooses the Python
loop without trying.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable
from pathlib import Path

from ..native_library import LoadedOnce, cached_library, find_compiler

__all__ = ["CFLAGS", "LOOP_VARIABLE", "SOURCE", "find_compiler", "forget_library", "python_loop_chosen",
           "step_loop_library"]

#: The loop's C source.
SOURCE = Path(__file__).with_name("step_loop.c")
#: C99, warnings as errors, no floating-point contraction (``t_k`` and every value as Python computes them).
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror")
#: The environment variable that chooses the Python loop (``python``).
LOOP_VARIABLE = "RMPCT_STEP_LOOP"



def python_loop_chosen() -> bool:
    """Whether ``RMPCT_STEP_LOOP=python`` asks for the Python loop.

    Returns
    -------
    bool
    """
    return os.environ.get(LOOP_VARIABLE, "").strip().lower() == "python"


def _load() -> ctypes.CDLL:
    return ctypes.CDLL(str(cached_library("step_loop", {SOURCE.name: SOURCE.read_bytes()}, [SOURCE.name], CFLAGS)))


_LOOP = LoadedOnce(_load, "loop", "the master steps with its Python loop", LOOP_VARIABLE)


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
    return _LOOP.get(prepare)


def forget_library() -> None:
    """Forget the loaded library and any failure, so that the next use looks again (for tests)."""
    _LOOP.forget()
