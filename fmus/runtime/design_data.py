"""The controller's view of ``design.json``: matrices and sets as numpy arrays.

``design.json`` is written by the offline design (:mod:`fmus.design.pipeline.run`) and embedded
in every FMU; this module is the one reader of it, used by the FMUs, the design package,
the application and the tests. It is over 400 lines because it is that one reader: the
sets, the design with its loop-delay and compensated views, and the checks of every key
read are the file's schema in one place.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FmusError
from .robot.parameters import RobotParameters

#: The schema of design.json (4: ``config_sha256`` and ``config_source``, the design's identity).
SCHEMA = "rmpct-5r.design/4"
#: :attr:`ControllerDesign.variant` of the paper's controllers and of the compensated RMPC-T.
PAPER, COMPENSATED = "paper", "compensated"
#: The sets the compensated variant has of its own (X, V, W, U are shared).
COMPENSATED_SETS = ("Phi", "Xbar", "Ubar", "Omega")
SET_NAMES = ("X", "V", "W", "U", "Phi", "Xbar", "Ubar", "Omega")
#: The sets a design for a loop delay has of its own (X and U are shared; V becomes the
#: error of the predicted state).
DELAY_SETS = ("V", "W", "Phi", "Xbar", "Ubar", "Omega")
#: Loop delays closer than this [s] are the same.
DELAY_TOLERANCE = 1e-9
MATRIX_NAMES = ("A", "B", "K", "Q", "R", "P", "T", "M_x", "M_u")
#: The refusal of a loop delay without a design and an item of its list of the designed delays,
#: ``str.format`` templates shared by every kind of FMU (the native ``CONTROLLER_MESSAGE_<NAME>``,
#: with the other controller modules' ``MESSAGES``: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "no_design": "the loop delay {delay_ms:.6g} ms (measurement_delay + actuation_delay) has no design: design.json "
                 "is made for {made}; add {delay:.9g} to [delay] loop_delays of a design configuration (delays up "
                 "to Ts) and rebuild (python -m fmus build --design-config FILE)",
    "designed_delay": "{delay_ms:g} ms",
}


@dataclass(frozen=True)
class HalfSpaces:
    """A set ``{z : H z <= h}`` as read from the design file.

    Parameters
    ----------
    H : np.ndarray
        Row normals, shape (m, n).
    h : np.ndarray
        Offsets, shape (m,).
    """

    H: np.ndarray
    h: np.ndarray

    def contains(self, z: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether ``z`` satisfies every row within ``tol``.

        Parameters
        ----------
        z : np.ndarray
            The point, shape (n,).
        tol : float
            Accepted violation per row.

        Returns
        -------
        bool
            ``H z <= h + tol`` row by row.
        """
        return bool(np.all(self.H @ np.asarray(z, dtype=float) <= self.h + tol))

    def violation(self, z: np.ndarray) -> float:
        """Largest row violation of ``z``.

        Parameters
        ----------
        z : np.ndarray
            The point, shape (n,).

        Returns
        -------
        float
            ``max(H z - h)`` (negative inside).
        """
        return float(np.max(self.H @ np.asarray(z, dtype=float) - self.h))


@dataclass(frozen=True)
class ControllerDesign:
    """Everything a controller needs from the offline design (docs/architecture.md, 'design.json schema').

    Attributes
    ----------
    Ts : float
        Sampling time [s].
    horizon : int
        MPC horizon N [steps].
    lam : float
        Contraction λ of the invariant set for tracking.
    tau_max : float
        Torque limit [N.m].
    A, B, K, Q, R, P, T, M_x, M_u : np.ndarray
        Model, gain (``u = K x``), weights and steady-state parametrisation.
    sets : mapping of str to HalfSpaces
        The sets of :data:`SET_NAMES`.
    identified : mapping of str to float
        The identified model's parameters.
    raw : mapping
        The parsed file.
    variant : str
        :data:`PAPER` (the paper's RMPC-T and RMPC) or :data:`COMPENSATED` (the
        disturbance-compensated RMPC-T: its own K, weights and Φ, X̄, Ū, Ω; see
        :func:`compensated`).
    disturbance_bound : tuple of float or None
        D̄ [m/s²] per axis of the compensated variant's disturbance estimate; ``None`` for the
        paper's controllers.
    monitor_jerk_bound : float
        J [rad/s³], the joint jerk bound of the estimator's plausibility monitor.
    stop_deceleration : float
        Deceleration [m/s²] of the controllers' controlled stop on a sensor fault.
    hold_kp, hold_after : float
        Position gain [1/s²] of the standstill hold after the stop, and its delay [s] after
        the braking reference's rest.
    loop_delay : float
        The loop delay [s] the sets are made for (:meth:`for_delay`).
    config_sha256 : str
        The design's identity: SHA-256 of its resolved configuration
        (:func:`fmus.design.config.design_config_sha256`); every FMU built for it records it.
    config_source : str
        Where the configuration came from: its file's name, or ``"default"``.
    root : ControllerDesign or None
        The design file's own design this one is a view of (None: this is it).
    views : dict
        The root's views for other loop delays, made once (filled by :meth:`for_delay`).
    """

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
    variant: str = PAPER
    disturbance_bound: tuple[float, ...] | None = None
    monitor_jerk_bound: float = math.nan
    stop_deceleration: float = math.nan
    hold_kp: float = math.nan
    hold_after: float = math.nan
    loop_delay: float = 0.0
    config_sha256: str = ""
    config_source: str = ""
    root: ControllerDesign | None = dataclasses.field(default=None, repr=False, compare=False)
    views: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    @property
    def guarantee(self) -> str:
        """The state the tube's guarantee holds on: ``"true_state"`` (X̄ = X ⊖ (Φ ⊕ V)) or ``"estimate"``.

        ``"estimate"`` (X̄ = X ⊖ Φ, the paper's) for a design file made before the choice existed.
        """
        return str((self.raw.get("info") or {}).get("guarantee", "estimate"))

    @property
    def loop_delays(self) -> list[float]:
        """The loop delays [s] the design file has designs for, the file's own (0) first."""
        root = self._root()
        return [root.loop_delay] + [float(e["loop_delay"]) for e in root.raw.get("delay_designs", ())]

    def _root(self) -> ControllerDesign:
        """The file's own design (the paper variant, for its own loop delay) this design comes from."""
        return self.root if self.root is not None else self

    def for_delay(self, delay: float) -> ControllerDesign:
        """The design for the loop delay ``delay``: its own V, W, Φ, X̄, Ū, Ω and compensated variant.

        Parameters
        ----------
        delay : float
            measurement_delay + actuation_delay [s].

        Returns
        -------
        ControllerDesign
            This design when it is made for ``delay``, else the file's design for it (one
            shared object per delay).

        Raises
        ------
        DesignFileError
            If the file has no design for ``delay``, naming the delays it has.
        """
        if abs(delay - self.loop_delay) <= DELAY_TOLERANCE:
            return self
        root = self._root()
        if self.variant == COMPENSATED:  # the same variant for the other delay
            return compensated(root.for_delay(delay))
        if abs(delay - root.loop_delay) <= DELAY_TOLERANCE:
            return root
        key = round(delay / DELAY_TOLERANCE)
        cached = root.views.get(key)
        if cached is not None:
            return cached
        for entry in root.raw.get("delay_designs", ()):
            if abs(float(entry["loop_delay"]) - delay) <= DELAY_TOLERANCE:
                break
        else:
            made = ", ".join(MESSAGES["designed_delay"].format(delay_ms=d * 1000) for d in root.loop_delays)
            raise DesignFileError(MESSAGES["no_design"].format(delay_ms=delay * 1000, made=made, delay=delay))
        try:
            sets = {**root.sets, **{name: _half_spaces(entry["sets"][name], f"delay_designs.sets.{name}")
                                    for name in DELAY_SETS}}
            raw = {**root.raw, "loop_delay": float(entry["loop_delay"]), "compensated": entry["compensated"],
                   "info": {**root.raw["info"], **entry["info"]},
                   "sets": {**root.raw["sets"], **entry["sets"]}}
        except KeyError as exc:
            raise DesignFileError(f"the design for the loop delay {delay:g} s lacks the key {exc.args[0]!r}") from None
        view = dataclasses.replace(root, sets=sets, raw=raw, loop_delay=float(entry["loop_delay"]), root=root, views={})
        root.views[key] = view
        return view

    def robot_parameters(self, which: str) -> RobotParameters:
        """A parameter set of the robot the design was made for: ``design.json``'s ``real`` or ``identified``.

        The plant's start values are the ``real`` set, the estimator's geometry the
        ``identified`` one; with the default design they are exactly
        :data:`~fmus.runtime.robot.REAL` and :data:`~fmus.runtime.robot.IDENTIFIED`.

        Parameters
        ----------
        which : str
            ``"real"`` or ``"identified"``.

        Returns
        -------
        RobotParameters
            The set (validated: every parameter present, finite and in its range).

        Raises
        ------
        DesignFileError
            If the entry is missing, not a table of numbers, lacks a parameter or holds a
            value out of range (in one line, naming the entry).
        """
        if which not in ("real", "identified"):
            raise ValueError(f"robot parameter set {which!r}: expected 'real' or 'identified'")
        entry = self.raw.get(which)
        if not isinstance(entry, Mapping):
            raise DesignFileError(f"design file lacks the robot parameter table {which!r}")
        try:
            return RobotParameters.from_mapping(entry)
        except (TypeError, ValueError) as exc:
            raise DesignFileError(f"design file's {which!r} robot parameters: {exc}") from None

    @property
    def axis_gains(self) -> tuple[float, float]:
        """``(kp, kd)`` of the tube gain per axis: u_x = −kp x − kd vx (K is decoupled, the same on both axes)."""
        return -float(self.K[0][0]), -float(self.K[0][2])


class DesignFileError(FmusError, ValueError):
    """The design file is missing, malformed, or of another schema."""


def design_from_dict(data: Mapping[str, Any]) -> ControllerDesign:
    """Build a :class:`ControllerDesign` from the parsed JSON of ``design.json``.

    Parameters
    ----------
    data : mapping
        The parsed file.

    Returns
    -------
    ControllerDesign
        The design (``raw`` is ``data`` itself).

    Raises
    ------
    DesignFileError
        If the schema is another, a key is missing, or a number is not a finite number (or
        ``Ts``, ``tau_max`` not positive, ``horizon`` not a positive integer), naming it.
    """
    if data.get("schema") != SCHEMA:
        raise DesignFileError(f"design file schema is {data.get('schema')!r}, expected {SCHEMA!r}; re-run "
                              f"'python -m fmus design' (or 'python -m fmus build')")
    try:
        mats = {name: _finite_array(data[name], name) for name in MATRIX_NAMES}
        sets = {name: _half_spaces(data["sets"][name], f"sets.{name}") for name in SET_NAMES}
        monitor = data["monitor"]
        horizon = _finite(data["horizon"], "horizon")
        if horizon != int(horizon) or horizon < 1:
            raise DesignFileError(f"design file's 'horizon' is {data['horizon']!r}, not a positive integer")
        design = ControllerDesign(Ts=_finite(data["Ts"], "Ts", positive=True), horizon=int(horizon),
                                lam=_finite(data["lambda"], "lambda"),
                                tau_max=_finite(data["tau_max"], "tau_max", positive=True), sets=sets,
                                identified=dict(data["identified"]), raw=data,
                                monitor_jerk_bound=_finite(monitor["joint_jerk_bound"], "monitor.joint_jerk_bound"),
                                stop_deceleration=_finite(monitor["stop_deceleration"], "monitor.stop_deceleration"),
                                hold_kp=_finite(monitor["hold_kp"], "monitor.hold_kp"),
                                hold_after=_finite(monitor["hold_after"], "monitor.hold_after"),
                                loop_delay=_finite(data["loop_delay"], "loop_delay"),
                                config_sha256=str(data["config_sha256"]), config_source=str(data["config_source"]),
                                **mats)
    except KeyError as exc:
        raise DesignFileError(f"design file lacks the key {exc.args[0]!r}") from None
    if not is_sha256(design.config_sha256):
        raise DesignFileError(f"design file's config_sha256 {design.config_sha256!r} is not a SHA-256 (64 hex digits)")
    return design


def is_sha256(text: Any) -> bool:
    """Whether ``text`` is a SHA-256 written as 64 lowercase hex digits (a design's ``config_sha256``)."""
    return isinstance(text, str) and len(text) == 64 and all(c in "0123456789abcdef" for c in text)


def _finite(value: Any, what: str, positive: bool = False) -> float:
    """The design file's number ``what`` as a float; a :class:`DesignFileError` unless finite (and > 0)."""
    try:
        number = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number) or (positive and number <= 0.0):
        wanted = "a positive finite number" if positive else "a finite number"
        raise DesignFileError(f"design file's {what!r} is {value!r}, not {wanted}")
    return number


def _finite_array(value: Any, what: str) -> np.ndarray:
    """The design file's matrix or vector ``what``; a :class:`DesignFileError` unless all finite numbers."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise DesignFileError(f"design file's {what!r} is not an array of numbers") from None
    if not np.all(np.isfinite(array)):
        raise DesignFileError(f"design file's {what!r} has a value that is not a finite number")
    return array


def _half_spaces(entry: Mapping[str, Any], what: str) -> HalfSpaces:
    """The set ``what`` of a design file's ``{"H": [[...]], "h": [...]}`` entry (finite numbers)."""
    h = _finite_array(entry["h"], f"{what}.h")
    H = _finite_array(entry["H"], f"{what}.H")
    if h.ndim != 1 or not len(h) or H.size % len(h):
        raise DesignFileError(f"design file's {what!r}: H has {H.size} values, not a row per entry of h ({h.size})")
    return HalfSpaces(H.reshape(len(h), -1), h)



#: Compensated views made by this process: ``id(design) -> (design, view)`` (the design is kept,
#: so its id is not reused).
_COMPENSATED: dict[int, tuple[ControllerDesign, ControllerDesign]] = {}


def compensated(design: ControllerDesign) -> ControllerDesign:
    """The disturbance-compensated RMPC-T's view of a design (its ``compensated`` entry).

    Parameters
    ----------
    design : ControllerDesign
        The design as :func:`load_design` reads it (variant :data:`PAPER`).

    Returns
    -------
    ControllerDesign
        The same design with the variant's K, Q, R, P, T, its sets Φ, X̄, Ū, Ω (X, V, W, U
        unchanged), ``variant`` :data:`COMPENSATED` and ``disturbance_bound`` D̄; one shared
        object per design.

    Raises
    ------
    DesignFileError
        If the design has no ``compensated`` entry or it lacks a key.
    """
    if design.variant == COMPENSATED:
        return design
    cached = _COMPENSATED.get(id(design))
    if cached is not None and cached[0] is design:
        return cached[1]
    entry = design.raw.get("compensated")
    if not isinstance(entry, Mapping):
        raise DesignFileError("the design file has no 'compensated' entry (the disturbance-compensated "
                              "RMPC-T's sets): rebuild the FMUs with 'python -m fmus build'")
    try:
        mats = {name: _finite_array(entry[name], f"compensated.{name}") for name in ("K", "Q", "R", "P", "T")}
        sets = {**design.sets, **{name: _half_spaces(entry["sets"][name], f"compensated.sets.{name}")
                                  for name in COMPENSATED_SETS}}
        bound = tuple(float(v) for v in entry["disturbance_bound"])
        if len(bound) != 2 or not all(math.isfinite(b) and b > 0.0 for b in bound):
            raise DesignFileError(f"the design file's compensated.disturbance_bound must be two positive "
                                  f"numbers, got {list(bound)}")
    except KeyError as exc:
        raise DesignFileError(f"the design file's 'compensated' entry lacks the key {exc.args[0]!r}") from None
    view = dataclasses.replace(design, sets=sets, variant=COMPENSATED, disturbance_bound=bound,
                               root=design.root if design.root is not None else design, views={}, **mats)
    _COMPENSATED[id(design)] = (design, view)
    return view


#: Designs read by this process, by the SHA-256 of the file's bytes (see :func:`load_design`).
_LOADED: dict[str, ControllerDesign] = {}


def load_design(path: str | Path) -> ControllerDesign:
    """Read ``design.json`` at ``path``.

    A file with the same bytes as one read before gives the same (shared, read-only)
    :class:`ControllerDesign`: FMU instances re-created by ``fmi2Reset`` or re-loaded from
    a fresh extraction then skip parsing it again.

    Parameters
    ----------
    path : str or Path
        The design file.

    Returns
    -------
    ControllerDesign
        The design.

    Raises
    ------
    DesignFileError
        If the file does not exist, is not JSON, or is not a design file of this schema.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DesignFileError(f"design file {path} does not exist; build it with 'python -m fmus build'") from None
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
