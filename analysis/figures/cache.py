"""Figures of the design alone, kept between runs: the set figure is drawn once per design.

The set figure (``sets.png``, :func:`analysis.figures.plots.plot_sets`) depends on nothing but the
design's sets, the code that draws it and the libraries it draws with; every run and every
report of the same design draws the same bytes. :func:`draw_or_reuse` keeps those bytes in
``$XDG_CACHE_HOME/rmpct-5r/figures`` (default ``~/.cache/rmpct-5r/figures``) under a key
that hashes all of these (:func:`figure_key`) and, when the key is there, copies the file
instead of drawing it. A cache folder that cannot be read or written is no cache: the
figure is drawn. :data:`CACHE_VARIABLE` ``= 0`` turns the cache off.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import os
import sys
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import numpy as np

from fmus.runtime.design_data import HalfSpaces
from orchestrator.files import write_atomic

__all__ = ["CACHE_VARIABLE", "KEPT_FIGURES", "cache_dir", "draw_or_reuse", "figure_key", "kept_file"]

#: The environment variable that turns the cache off (``0``).
CACHE_VARIABLE = "RMPCT_FIGURE_CACHE"
#: How many figures the cache keeps (the most recently used).
KEPT_FIGURES = 32
#: The modules whose code the figures of the design are drawn with (their sources are in the key).
_CODE = ("analysis.figures.plots", "analysis.figures.styles", "analysis.figures.set_views", "analysis.figures.cache",
         "fmus.design.sets.polytope", "fmus.design.sets.lp", "fmus.runtime.design_data")
#: The distributions whose versions are in the key (drawing, LPs, PNG encoding).
_LIBRARIES = ("matplotlib", "numpy", "scipy", "pillow", "contourpy", "kiwisolver", "pyparsing", "fonttools")


def cache_dir() -> Path | None:
    """The folder of the kept figures; ``None`` when :data:`CACHE_VARIABLE` turns the cache off.

    Returns
    -------
    Path or None
    """
    if os.environ.get(CACHE_VARIABLE, "").strip() == "0":
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rmpct-5r" / "figures"


def _version(distribution: str) -> str:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "-"


def figure_key(name: str, sets: Mapping[str, HalfSpaces], settings: Iterable[object] = ()) -> str:
    """The hex SHA-256 that names a figure drawn from ``sets``.

    Parameters
    ----------
    name : str
        The figure's file name.
    sets : mapping of str to HalfSpaces
        The sets it is drawn from (their rows and right-hand sides, bit for bit).
    settings : iterable
        Anything else it is drawn with (their ``repr``; e.g. the DPI).

    Returns
    -------
    str
        Also covers the sources of the drawing code, the library versions, the Python
        version and matplotlib's settings (``rcParams``).
    """
    import matplotlib

    digest = hashlib.sha256(f"{name}\0{sys.version_info[:2]}\0".encode())
    for set_name in sorted(sets):
        H, h = (np.ascontiguousarray(a, dtype=float) for a in (sets[set_name].H, sets[set_name].h))
        digest.update(f"{set_name}{H.shape}".encode())
        digest.update(H.tobytes())
        digest.update(h.tobytes())
    for module in _CODE:
        digest.update(Path(sys.modules[module].__file__ or "").read_bytes() if module in sys.modules
                      else f"{module} not loaded".encode())
    digest.update(repr([(d, _version(d)) for d in _LIBRARIES]).encode())
    digest.update(repr(sorted((k, str(v)) for k, v in matplotlib.rcParams.items())).encode())
    digest.update(repr(list(settings)).encode())
    return digest.hexdigest()


def kept_file(name: str, key: str) -> Path | None:
    """Where the cache keeps the figure ``name`` of ``key`` (there or not); ``None`` without a cache.

    Parameters
    ----------
    name : str
        The figure's file name.
    key : str
        Its :func:`figure_key`.

    Returns
    -------
    Path or None
    """
    folder = cache_dir()
    return None if folder is None else folder / f"{Path(name).stem}-{key}{Path(name).suffix}"


def draw_or_reuse(path: str | os.PathLike, key: str, draw: Callable[[Path], Path]) -> Path:
    """Copy the kept figure of ``key`` to ``path``, or draw it there with ``draw`` and keep it.

    Parameters
    ----------
    path : path-like
        The figure file to write.
    key : str
        Its :func:`figure_key`.
    draw : callable
        Draws the figure into the path it is given.

    Returns
    -------
    Path
        ``path``.
    """
    kept = kept_file(Path(path).name, key)
    if kept is not None:
        with contextlib.suppress(OSError):
            data = kept.read_bytes()
            os.utime(kept)  # recently used
            return write_atomic(path, data)
    written = draw(Path(path))
    if kept is not None:
        with contextlib.suppress(OSError):
            kept.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(kept, written.read_bytes())
            _forget_the_oldest(kept.parent)
    return written


def _forget_the_oldest(folder: Path) -> None:
    """Remove all but the :data:`KEPT_FIGURES` most recently used files of ``folder``."""
    files = sorted((p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")),
                   key=lambda p: p.stat().st_mtime, reverse=True)
    for old in files[KEPT_FIGURES:]:
        with contextlib.suppress(OSError):
            old.unlink()
