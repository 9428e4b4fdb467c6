"""DAQP's C library for the native MPC FMUs: the pinned source distribution, hash-checked.

The native RmpcT, Rmpc and RmpcTDC solve their QP with DAQP's C code, the same version as
the Python binding the pythonfmu FMUs use (``daqp`` in ``pyproject.toml``). No copy of it
is kept in this repository: the build takes ``csrc/`` from PyPI's source distribution of
:data:`DAQP_VERSION`, checks its SHA-256 against :data:`DAQP_SHA256`, and compiles it with
the flags of DAQP's own Python build (:data:`DAQP_CFLAGS`), so that both kinds of FMU run
the solver the same way. The archive is downloaded once into a cache folder
(``$XDG_CACHE_HOME/rmpct-5r``, default ``~/.cache/rmpct-5r``); ``RMPCT_DAQP_SDIST`` names an
archive to use instead (a machine without network access).
"""

from __future__ import annotations

import hashlib
import http.client
import os
import tarfile
import tempfile
import urllib.request
from pathlib import Path

from .specs import BuildError

#: The DAQP release the native MPCs are built from (equal to the Python binding's pin).
DAQP_VERSION = "0.11.0"
DAQP_SDIST = f"daqp-{DAQP_VERSION}.tar.gz"
DAQP_URL = ("https://files.pythonhosted.org/packages/c2/5d/6ae925a74c02e68a1356a49261dc42af98fa1cda75c16428e49cb7b1f0f9/"
            f"{DAQP_SDIST}")
DAQP_SHA256 = "2f27baf18d2acca14186498e651b34e0bed455627e777d3fd8ba655e7e40f920"
#: The C files of DAQP's Python extension (its setup.py), in ``csrc/src``.
DAQP_SOURCES = ("api.c", "avi.c", "auxiliary.c", "bnb.c", "daqp.c", "daqp_prox.c", "eq_elim.c", "factorization.c",
                "hierarchical.c", "presolve.c", "utils.c")
#: DAQP's own compile flags (its setup.py's ``extra_compile_args``).
DAQP_CFLAGS = ("-O3", "-DPROFILING", "-fassociative-math", "-fno-signed-zeros", "-fno-trapping-math")
#: Names the archive to use instead of the download.
SDIST_VARIABLE = "RMPCT_DAQP_SDIST"


def cache_dir() -> Path:
    """Where the downloaded archive is kept."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rmpct-5r"


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def daqp_sdist() -> Path:
    """The hash-checked source distribution of DAQP :data:`DAQP_VERSION` (downloaded once).

    Returns
    -------
    Path
        The archive: ``$RMPCT_DAQP_SDIST`` if set, else the cached download.

    Raises
    ------
    BuildError
        In one line, if the archive cannot be had or its SHA-256 is not :data:`DAQP_SHA256`.
    """
    given = os.environ.get(SDIST_VARIABLE)
    if given:
        path = Path(given)
        if not path.is_file():
            raise BuildError(f"{SDIST_VARIABLE}={given} is not a file; point it at {DAQP_SDIST} or unset it")
        if _sha256(path) != DAQP_SHA256:
            raise BuildError(f"{SDIST_VARIABLE}={given}: SHA-256 {_sha256(path)} is not {DAQP_SDIST}'s "
                             f"{DAQP_SHA256}; use the archive from PyPI")
        return path
    path = cache_dir() / DAQP_SDIST
    if path.is_file() and _sha256(path) == DAQP_SHA256:
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix=f".{DAQP_SDIST}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as out, urllib.request.urlopen(DAQP_URL, timeout=60) as response:
            out.write(response.read())
        digest = _sha256(Path(partial))
        if digest != DAQP_SHA256:
            raise BuildError(f"the downloaded {DAQP_SDIST} has SHA-256 {digest}, not {DAQP_SHA256}: "
                             f"refusing to build with it (download {DAQP_URL} by hand and set {SDIST_VARIABLE})")
        os.replace(partial, path)
    except (OSError, http.client.HTTPException) as exc:
        raise BuildError(f"the native MPC FMUs need DAQP's C sources: downloading {DAQP_URL} failed ({exc}); "
                         f"download it where you can and set {SDIST_VARIABLE} to the file") from None
    finally:
        if os.path.exists(partial):
            os.remove(partial)
    return path


def extract_daqp(folder: Path) -> list[Path]:
    """Unpack DAQP's C sources, headers and licence flat into ``folder``.

    Parameters
    ----------
    folder : Path
        An existing folder (the FMU's ``sources/daqp``).

    Returns
    -------
    list of Path
        The C files to compile (:data:`DAQP_SOURCES`, in that order).

    Raises
    ------
    BuildError
        If the archive cannot be had or lacks a file the build needs.
    """
    prefix = f"daqp-{DAQP_VERSION}/"
    wanted = {f"{prefix}csrc/src/{name}": name for name in DAQP_SOURCES}
    wanted[f"{prefix}LICENSE"] = "LICENSE"
    with tarfile.open(daqp_sdist(), "r:gz") as archive:
        for member in archive.getmembers():
            name = member.name
            target = wanted.get(name)
            if target is None and name.startswith(f"{prefix}csrc/include/") and name.endswith(".h"):
                target = Path(name).name
            if target is None or not member.isfile():
                continue
            (Path(folder) / target).write_bytes(archive.extractfile(member).read())
    missing = [name for name in (*DAQP_SOURCES, "LICENSE", "api.h") if not (Path(folder) / name).is_file()]
    if missing:
        raise BuildError(f"{DAQP_SDIST} lacks {', '.join(missing)}: not the archive this build is made for")
    return [Path(folder) / name for name in DAQP_SOURCES]
