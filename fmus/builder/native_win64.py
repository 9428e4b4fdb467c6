"""The win64 binary of a native FMU: its C sources cross-compiled with MinGW-w64.

Beside ``binaries/linux64/<Model>.so`` every native FMU carries ``binaries/win64/<Model>.dll``
when the build machine has a MinGW-w64 cross compiler (``$MINGW_CC``, default
:data:`DEFAULT_MINGW`; Debian's package ``gcc-mingw-w64-x86-64``): the same sources, the same
flags (:data:`~.native_fmu.CFLAGS`; DAQP's C library for the MPCs, compiled by
:func:`~.native_fmu.compile_daqp` into a cache entry of its own, the cross compiler's version
line being part of the key) and libgcc linked in (:data:`WIN64_FLAGS`), so that the DLL needs
only ``KERNEL32.dll`` and the C runtime ``msvcrt.dll``. Without the cross compiler the FMU is
built for linux64 alone, and the build says so in one log line (once per process);
``RMPCT_WIN64=0`` turns the win64 build off. Which of the two happened, and with which cross
compiler, is part of the FMU's build hash (:func:`win64_identity`): a machine that gains
MinGW-w64 rebuilds its FMUs.
"""

from __future__ import annotations

import logging
import os
import shutil
import threading
import zipfile
from collections.abc import Sequence
from pathlib import Path

#: Names the cross compiler.
MINGW_VARIABLE = "MINGW_CC"
DEFAULT_MINGW = "x86_64-w64-mingw32-gcc"
#: ``0`` turns the win64 build off.
WIN64_VARIABLE = "RMPCT_WIN64"
#: Added to :data:`~.native_fmu.CFLAGS` for the DLL. ``-static-libgcc``: no ``libgcc_s_seh-1.dll``;
#: ``-s``: without the debugging sections of MinGW's static runtime; ``--no-insert-timestamp``:
#: the same inputs give the same DLL. ``-Wno-format``: GCC checks the ``format(printf, ...)``
#: attributes (``model.h``, ``reference_table.c``) against Microsoft's printf (no ``%zu``), while
#: the DLL formats with MinGW's C99 printf (``-D_POSIX_C_SOURCE`` selects it), which the linux64
#: build checks with the same flags and sources.
WIN64_FLAGS = ("-static-libgcc", "-s", "-Wl,--no-insert-timestamp", "-Wno-format")

_log = logging.getLogger(__name__)
_reported: set[str] = set()
_reported_lock = threading.Lock()


def cross_compiler() -> tuple[str | None, str]:
    """The MinGW-w64 cross compiler, or why there is none.

    Returns
    -------
    (str or None, str)
        Its path and ``""``; or ``None`` and the reason in a few words (``RMPCT_WIN64=0``, or
        no such compiler on ``PATH``).
    """
    if os.environ.get(WIN64_VARIABLE, "").strip() == "0":
        return None, f"{WIN64_VARIABLE}=0"
    name = os.environ.get(MINGW_VARIABLE) or DEFAULT_MINGW
    path = shutil.which(name)
    if path is None:
        return None, (f"no '{name}' on PATH (install gcc-mingw-w64-x86-64, or set {MINGW_VARIABLE} to a MinGW-w64 "
                      f"gcc; {WIN64_VARIABLE}=0 builds linux64 alone without this line)")
    return path, ""


def win64_identity() -> str:
    """What the native build hash records of the win64 build: the cross compiler's version line and flags, or none."""
    from .native_fmu import compiler_version

    cc, _ = cross_compiler()
    return f"win64 {compiler_version(cc)} {' '.join(WIN64_FLAGS)}" if cc else "win64 none"


def _report_once(reason: str) -> None:
    with _reported_lock:
        if reason in _reported:
            return
        _reported.add(reason)
    _log.warning("  native FMUs built for linux64 alone, win64 skipped: %s", reason)


def write_win64_binary(fmu: zipfile.ZipFile, model_name: str, src: Path, sources: Sequence[str], daqp: bool,
                       tmp: Path) -> Path | None:
    """Cross-compile a native FMU's DLL and write it into the FMU as ``binaries/win64/<model_name>.dll``.

    Parameters
    ----------
    fmu : zipfile.ZipFile
        The FMU being written.
    model_name : str
        The model identifier.
    src : Path
        The FMU's ``sources/`` folder (its headers, ``variables.h``, DAQP's files in ``daqp/``).
    sources : sequence of str
        The C files in ``src`` the linux64 binary is compiled from (DAQP's apart).
    daqp : bool
        Whether DAQP's C library is linked in.
    tmp : Path
        The build's temporary folder.

    Returns
    -------
    Path or None
        The DLL; ``None`` (after one log line per process and reason) without a cross compiler.

    Raises
    ------
    BuildError
        The cross compiler's first error line.
    """
    from .native_fmu import CFLAGS, compile_daqp, compile_or_fail

    cc, reason = cross_compiler()
    if cc is None:
        if not reason.startswith(f"{WIN64_VARIABLE}="):
            _report_once(reason)
        return None
    library = compile_daqp(cc, src / "daqp", tmp / "objects-win64") if daqp else []
    folder = tmp / "win64"
    folder.mkdir()
    dll = folder / f"{model_name}.dll"
    compile_or_fail(f"{model_name} (win64)", [cc, *CFLAGS, *WIN64_FLAGS, "-I", str(src), "-o", str(dll),
                                              *(str(src / s) for s in sources), *map(str, library), "-lm"])
    fmu.write(dll, f"binaries/win64/{model_name}.dll")
    return dll
