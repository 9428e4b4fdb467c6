"""The native FMUs' win64 DLLs under Wine, against their linux64 binaries on the same recorded inputs.

With MinGW-w64 on the build machine every native FMU carries ``binaries/win64/<Model>.dll``
(``fmus/builder/native_win64.py``). ``fmi2_host.c``, cross-compiled, runs each of the seven
DLLs under Wine on the paper run's recorded closed-loop inputs (those ``test_c_host.py`` feeds
the linux host), and the Linux host runs the ``.so`` of the same FMU on the same inputs; the
outputs after initialisation and after every step are compared (not the wall-clock
diagnostics). The MPCs read their QP from ``resources/`` through a ``file:///Z:/...`` URI, the
form Windows hosts give: its drive letter is decoded as Windows expects.

The DLL links MinGW-w64's libm (libmingwex; only acos comes from msvcrt.dll), whose sin, cos,
sincos, atan2, log and pow are not glibc's: on 200 000 random arguments in [-4, 4] about one in
a thousand results differs from glibc's, nearly always by one unit in the last place. Measured
over the paper run (Wine 8.0, MinGW-w64 GCC 12, glibc 2.36), largest difference over the run's
outputs and steps: absolute, relative to the value, and relative to the output's range:

=============  ========  ========  ========
FMU            absolute  relative  of range
=============  ========  ========  ========
Plant5R        6.7e-15   8.0e-13   1.6e-15
Reference      3.6e-15   8.7e-05   3.1e-16 (relative: at a value below 5e-11)
TcpEstimator   0         0         0 (bit for bit: its paths meet no differing result)
Ctc            5.7e-14   6.9e-14   1.2e-16
RmpcT          2.8e-14   2.7e-14   1.0e-16
RmpcTDC        4.6e-13   1.8e-14   2.8e-15
Rmpc           2.3e-13   2.9e-14   9.6e-15
=============  ========  ========  ========

The test holds TcpEstimator to bit for bit and the others to :data:`LIBM_TOLERANCE` (1e-12) of
each output's range: every discrete output (counts, statuses, stop and fault times) equal, and
only the continuous ones apart, in their last bits (the MPCs' QPs make the same choices). The
DLLs export exactly the ``.so``'s fmi2 functions and import from ``KERNEL32.dll`` and the C
runtime alone.

Skipped, with the reason, without MinGW-w64 (or with ``RMPCT_WIN64=0``) or without Wine. Wine's
prefix (its C: drive, about 0.7 GB, made once in about 10 s) is kept in the test build cache.
"""

from __future__ import annotations

import copy
import os
import re
import shutil
import subprocess
from pathlib import Path, PurePosixPath, PureWindowsPath

import numpy as np
import pytest

from fmus.builder.native_fmu import NATIVE_MODELS
from fmus.builder.native_win64 import cross_compiler
from tests.conftest import TEST_BUILD, _fresh, cache_lock
from tests.native.test_c_host import (
    Unpacked,
    compile_host,
    controller_rows,
    paper_torques,
    parse,
    run_host,
)
from tests.native.test_closed_loop import WALL_TIME
from tests.native.test_differential import outputs_of, paper_parameters

#: Where Debian's ``wine64`` package puts its loader (``/usr/bin/wine`` comes with ``wine``).
DEBIAN_WINE64 = Path("/usr/lib/wine/wine64")
#: How far a DLL's output may be from the ``.so``'s, as a fraction of the output's range over the
#: run (100 times the largest measured: 9.6e-15, Rmpc); a constant output must be equal.
LIBM_TOLERANCE = 1e-12
#: The FMUs whose DLL gives the ``.so``'s outputs bit for bit on these inputs.
BIT_FOR_BIT = ("TcpEstimator",)
MINGW, NO_MINGW = cross_compiler()
pytestmark = pytest.mark.skipif(MINGW is None, reason=f"no MinGW-w64 cross compiler, no win64 DLLs: {NO_MINGW}")
#: What a DLL may import: Windows itself and the C runtime (msvcrt, or the UCRT's API sets).
ALLOWED_IMPORTS = re.compile(r"(?i)(kernel32|msvcrt|ucrtbase|api-ms-win-crt-[a-z0-9-]+)\.dll")


def wine_loader() -> str | None:
    """Wine's loader: ``wine`` or ``wine64`` on PATH, else Debian's :data:`DEBIAN_WINE64`."""
    found = shutil.which("wine") or shutil.which("wine64")
    return found or (str(DEBIAN_WINE64) if DEBIAN_WINE64.is_file() else None)


@pytest.fixture(scope="module")
def wine(tmp_path_factory) -> tuple[str, dict]:
    """Wine's loader and the environment of its runs (a prefix of the test cache, no debug output)."""
    loader = wine_loader()
    if loader is None:
        pytest.skip("no Wine to run the win64 DLLs (Debian: apt-get install wine64)")
    prefix = tmp_path_factory.mktemp("wine") / "prefix" if _fresh() else TEST_BUILD / "wine-prefix"
    env = {"WINEPREFIX": str(prefix), "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml=",
           "PATH": os.environ.get("PATH", os.defpath)}  # Debian's /usr/bin/wine is a shell script
    ready = prefix / ".rmpct-ready"
    with cache_lock("wine"):
        if not ready.is_file():  # Wine's first start makes its C: drive
            shutil.rmtree(prefix, ignore_errors=True)
            subprocess.run([loader, "wineboot", "--init"], env=env, stdin=subprocess.DEVNULL,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600, check=True)
            ready.touch()
    return loader, env


@pytest.fixture(scope="module")
def linux_host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("host") / "fmi2_host")


@pytest.fixture(scope="module")
def win64_host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("win64_host") / "fmi2_host.exe", cc=MINGW, libraries=())


def on_windows(fmu: Unpacked, model: str) -> Unpacked:
    """The unpacked FMU as Wine sees it: its DLL and its resources on drive ``Z:`` (Wine's ``/``)."""
    root = PureWindowsPath("Z:/", *PurePosixPath(fmu.folder.resolve()).parts[1:])
    windows = copy.copy(fmu)
    windows.binary = root / "binaries" / "win64" / f"{model}.dll"
    windows.resources = (root / "resources").as_uri()
    return windows


def recorded_case(model: str, project_fmus: Path, closed_loop) -> tuple[dict, list[str], np.ndarray | None]:
    """Parameters, input names and input rows of ``model`` over the paper run (as test_c_host.py's runs)."""
    if model == "Plant5R":
        return paper_parameters(project_fmus, "plant"), ["tau1", "tau2"], paper_torques(closed_loop)
    if model == "Reference":
        return paper_parameters(project_fmus, "reference"), [], None
    if model == "TcpEstimator":
        joints = ["q1", "q2", "dq1", "dq2"]
        parameters = {**paper_parameters(project_fmus, "estimator"), "fault_stuck_after": 2.37, "fault_joint": 2}
        return parameters, joints, np.column_stack([closed_loop.column(f"plant.{n}") for n in joints])
    names, rows = controller_rows(closed_loop, fault_from=3.0)
    return {"actuation_delay": 0.002}, names, rows


def objdump_private_headers(dll: Path) -> str:
    objdump = re.sub(r"gcc(-[\w.]+)?$", "objdump", MINGW)
    return subprocess.run([objdump, "-p", str(dll)], capture_output=True, text=True, check=True).stdout


@pytest.mark.parametrize("model", list(NATIVE_MODELS))
def test_the_dll_exports_the_fmi2_functions_and_needs_only_windows_and_its_c_runtime(native_fmus, model, tmp_path):
    fmu = Unpacked(native_fmus / f"{model}.fmu", tmp_path / model)
    dll = fmu.folder / "binaries" / "win64" / f"{model}.dll"
    assert dll.is_file(), f"the build had {MINGW} but wrote no {dll.name}"
    headers = objdump_private_headers(dll)
    exports = set(re.findall(r"^\s*\[\s*\d+\]\s+(\S+)$", headers.split("[Ordinal/Name Pointer] Table")[1], re.M))
    so = subprocess.run(["nm", "-D", "--defined-only", str(fmu.binary)], capture_output=True, text=True, check=True)
    assert exports == {line.split()[-1] for line in so.stdout.splitlines()}
    assert "fmi2DoStep" in exports and all(name.startswith("fmi2") for name in exports), exports
    imports = re.findall(r"DLL Name: (\S+)", headers)
    assert imports and all(ALLOWED_IMPORTS.fullmatch(name) for name in imports), imports


@pytest.mark.parametrize("model", list(NATIVE_MODELS))
def test_the_dll_under_wine_gives_the_outputs_of_the_linux_binary(project_fmus, native_fmus, closed_loop, wine,
                                                                  linux_host, win64_host, model, tmp_path):
    loader, env = wine
    parameters, inputs, rows = recorded_case(model, project_fmus, closed_loop)
    fmu = Unpacked(native_fmus / f"{model}.fmu", tmp_path / model)
    names = [n for n in outputs_of(native_fmus / f"{model}.fmu") if fmu.types[n] == "Real" and n not in WALL_TIME]
    linux = run_host(fmu.command(linux_host, parameters, inputs, names, steps=600), rows)
    assert linux.returncode == 0, linux.stderr
    windows = run_host([loader, *on_windows(fmu, model).command(win64_host, parameters, inputs, names, steps=600)],
                       rows, env)
    assert windows.returncode == 0, windows.stderr
    expected, got = parse(linux.stdout), parse(windows.stdout)
    assert got.shape == expected.shape == (601 if rows is None else len(rows) + 1, len(names))
    if model in BIT_FOR_BIT:
        np.testing.assert_array_equal(got, expected)
    else:
        tolerance = LIBM_TOLERANCE * (np.nanmax(expected, axis=0) - np.nanmin(expected, axis=0))
        close = (got == expected) | (np.abs(got - expected) <= tolerance) | (np.isnan(got) & np.isnan(expected))
        rows, columns = np.nonzero(~close)
        assert not len(rows), [(names[c], int(r), got[r, c], expected[r, c]) for r, c in zip(rows[:5], columns[:5])]
