"""The controller's view of ``design.json``: matrices and sets as numpy arrays.

``design.json`` is written by the offline design (:mod:`fmus.design.pipeline`) and embedded
in every controller FMU; this module is the one reader of it, used by the FMUs, the design
package and the tests.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FmusError

SCHEMA = "rmpct-5r.design/1"
SET_NAMES = ("X", "V", "W", "U", "Phi", "Xbar", "Ubar", "Omega")
MATRIX_NAMES = ("A", "B", "K", "Q", "R", "P", "T", "M_x", "M_u")


@dataclass(frozen=True)
class HalfSpaces:
    """A set ``{z : H z <= h}`` as read from the design file."""

    H: np.ndarray
    h: np.ndarray

    def contains(self, z: np.ndarray, tol: float = 1e-9) -> bool:
        """True if ``z`` satisfies every row within ``tol``."""
        return bool(np.all(self.H @ np.asarray(z, dtype=float) <= self.h + tol))

    def violation(self, z: np.ndarray) -> float:
        """Largest row violation ``max(H z - h)`` (negative inside)."""
        return float(np.max(self.H @ np.asarray(z, dtype=float) - self.h))


@dataclass(frozen=True)
class ControllerDesign:
    """Everything a controller needs from the offline design."""

    Ts: float
    horizon: int
    lam: float
    tau_max: float
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    T: np.ndarray
    M_x: np.ndarray
    M_u: np.ndarray
    sets: Mapping[str, HalfSpaces]
    identified: Mapping[str, float]
    raw: Mapping[str, Any]


class DesignFileError(FmusError, ValueError):
    """The design file is missing, malformed, or of another schema."""


def design_from_dict(data: Mapping[str, Any]) -> ControllerDesign:
    """Build a :class:`ControllerDesign` from the parsed JSON of ``design.json``."""
    if data.get("schema") != SCHEMA:
        raise DesignFileError(f"design file schema is {data.get('schema')!r}, expected {SCHEMA!r}")
    try:
        mats = {name: np.array(data[name], dtype=float) for name in MATRIX_NAMES}
        sets = {name: HalfSpaces(np.array(data["sets"][name]["H"], dtype=float).reshape(len(data["sets"][name]["h"]), -1),
                                 np.array(data["sets"][name]["h"], dtype=float))
                for name in SET_NAMES}
        return ControllerDesign(Ts=float(data["Ts"]), horizon=int(data["horizon"]), lam=float(data["lambda"]),
                                tau_max=float(data["tau_max"]), sets=sets,
                                identified=dict(data["identified"]), raw=data, **mats)
    except KeyError as exc:
        raise DesignFileError(f"design file lacks the key {exc.args[0]!r}") from None


#: Designs read by this process, by the SHA-256 of the file's bytes (see :func:`load_design`).
_LOADED: dict[str, ControllerDesign] = {}


def load_design(path: str | Path) -> ControllerDesign:
    """Read ``design.json`` at ``path``.

    A file with the same bytes as one read before gives the same (shared, read-only)
    :class:`ControllerDesign`: FMU instances re-created by ``fmi2Reset`` or re-loaded from
    a fresh extraction then skip parsing it again.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DesignFileError(f"design file {path} does not exist; run 'python -m fmus design'") from None
    key = hashlib.sha256(raw).hexdigest()
    design = _LOADED.get(key)
    if design is not None:
        return design
    try:
        data = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DesignFileError(f"design file {path} is not valid JSON: {exc}") from None
    design = _LOADED[key] = design_from_dict(data)
    return design
