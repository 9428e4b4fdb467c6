"""Configuration of the offline robust design: loaded from TOML and validated.

:func:`load_design_config` reads ``default_design.toml`` (beside this file; every default
is documented there), overlays an optional user TOML file and an optional mapping of
overrides, and returns a validated, immutable :class:`DesignConfig`. Any problem (unknown
section or key, wrong type, value out of range, unreadable file) raises
:class:`DesignError` naming the key. (A little over 400 lines: one frozen dataclass per
configuration section, with its attributes documented, beside the one loader that validates
them all; split, the sections would lose the loader that checks their keys together.)
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ..runtime.errors import FmusError
from ..runtime.robot import IDENTIFIED, REAL, RobotParameters

#: The default configuration file.
DEFAULT_CONFIG_PATH = Path(__file__).with_name("default_design.toml")

#: Working modes by name: sign of beta_i per chain (docs/architecture.md, 'Conventions').
WORKING_MODES: dict[str, tuple[int, int]] = {"elbows_out": (1, -1), "elbows_in": (-1, 1)}
#: Assembly modes by name: +1 puts the TCP above the elbows (docs/architecture.md, 'Conventions').
ASSEMBLY_MODES: dict[str, int] = {"tcp_up": 1, "tcp_down": -1}
#: ``[sets] guarantee``: the state the tube's guarantee holds on, and what X̄ is tightened by.
GUARANTEES: dict[str, str] = {"true_state": "X - (Phi + V): the true state stays in X",
                              "estimate": "X - Phi (the paper's): the estimate stays in X"}


class DesignError(FmusError, ValueError):
    """The design cannot be made as configured (bad configuration or an infeasible set)."""


@dataclass(frozen=True)
class SamplingConfig:
    """Sampling densities of the sampled bounds (each documented in ``default_design.toml``).

    Attributes
    ----------
    singularity_grid, estimation_grid, input_grid, disturbance_grid : (int, int)
        Position grids over the workspace polygon's bounding box (x, y) of the singularity
        check and of V, U and W.
    singularity_edge_points : int
        Points per polygon edge of the singularity check.
    estimation_velocity_grid, input_velocity_grid, disturbance_velocity_grid : int
        Velocity grid points per axis of V, U and W.
    disturbance_input_directions : int
        Directions whose maximising vertices of U are the inputs of W (0: every vertex).
    plant_substeps : int
        RK4 sub-steps of the real plant over one Ts in W.
    """

    singularity_grid: tuple[int, int]
    singularity_edge_points: int
    estimation_grid: tuple[int, int]
    estimation_velocity_grid: int
    input_grid: tuple[int, int]
    input_velocity_grid: int
    disturbance_grid: tuple[int, int]
    disturbance_velocity_grid: int
    disturbance_input_directions: int
    plant_substeps: int


@dataclass(frozen=True)
class CompensatedConfig:
    """The disturbance-compensated RMPC-T's own settings (section ``[compensated]``).

    Attributes
    ----------
    Q, R, T : tuple of float
        Stage and offset weights (diagonals); the tube gain is K = −dlqr(A, B, Q, R).
    Q_Omega, R_Omega : tuple of float
        Weights of the terminal gain K_Ω = −dlqr(A, B, Q_Omega, R_Omega).
    K_Omega : tuple of (float, float) or None
        A given terminal gain ``(kp, kd)`` per axis (u = kp x + kd v) instead; ``None``: from
        the weights.
    disturbance_bound : tuple of float
        D̄ [m/s²] per axis: the box the disturbance estimate is clipped to.
    """

    Q: tuple[float, ...]
    R: tuple[float, ...]
    T: tuple[float, ...]
    Q_Omega: tuple[float, ...]
    R_Omega: tuple[float, ...]
    K_Omega: tuple[float, float] | None
    disturbance_bound: tuple[float, ...]


@dataclass(frozen=True)
class MonitorConfig:
    """The sensor-fault monitor's and the controlled stop's design (section ``[monitor]``).

    Attributes
    ----------
    jerk_samples : int
        Samples (position in the polygon, velocity in the speed box, torque in the
        τ_max box) of the joint jerk under held torque.
    jerk_margin : float
        Factor (>= 1) on the sampled maximum: the bound J the estimator's monitor uses.
    stop_fraction : float
        The controlled stop decelerates at this fraction (0, 1] of Ū's inner box.
    hold_kp : float
        Position gain [1/s²] of the standstill hold after the stop (>= 0).
    hold_after : float
        Seconds from the braking reference's rest to the standstill hold (>= 0).
    seed : int
        Seed of the jerk sampling.
    """

    jerk_samples: int
    jerk_margin: float
    stop_fraction: float
    hold_kp: float
    hold_after: float
    seed: int


@dataclass(frozen=True)
class DelayConfig:
    """The loop delays the design makes sets for besides zero (section ``[delay]``).

    Attributes
    ----------
    loop_delays : tuple of float
        Delays d [s], each in (0, Ts]: the estimate's age plus the actuation delay of a
        loop under a master that exchanges after every FMU stepped (2 communication steps).
    previous_input_directions : int
        Inputs held over the delay in the W sampling: 0 and the maximisers of this many
        directions over U.
    """

    loop_delays: tuple[float, ...]
    previous_input_directions: int


@dataclass(frozen=True)
class DesignConfig:
    """Validated design configuration (SI units; weights are diagonals).

    Attributes mirror the TOML keys; ``Q_K``/``R_K`` are already resolved (an empty list
    in the file means "same as Q/R"), ``real``/``identified`` are the parameter sets with
    the overrides applied; ``V_widening`` is ``[sets] V_widening`` ([x, y, vx, vy], added to
    V's sampled half-widths); ``guarantee`` is ``[sets] guarantee`` (:data:`GUARANTEES`: X̄ =
    X ⊖ (Φ ⊕ V) for the true state, X ⊖ Φ for the estimate).
    """

    Ts: float
    working_mode: str
    assembly_mode: str
    real: RobotParameters
    identified: RobotParameters
    polygon: tuple[tuple[float, float], ...]
    speed_max: float
    min_singularity_margin: float
    tau_max: float
    Q: tuple[float, ...]
    R: tuple[float, ...]
    T: tuple[float, ...]
    horizon: int
    Q_K: tuple[float, ...]
    R_K: tuple[float, ...]
    lam: float
    epsilon: float
    w_margin: float
    sampling: SamplingConfig
    compensated: CompensatedConfig
    monitor: MonitorConfig
    delay: DelayConfig
    V_widening: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    guarantee: str = "true_state"

    @property
    def working_mode_signs(self) -> tuple[int, int]:
        """Signs of beta_i for :func:`fmus.runtime.robot.inverse_kinematics`."""
        return WORKING_MODES[self.working_mode]

    @property
    def assembly_mode_sign(self) -> int:
        """Sign for :func:`fmus.runtime.robot.forward_kinematics`."""
        return ASSEMBLY_MODES[self.assembly_mode]

    def to_dict(self) -> dict[str, Any]:
        """The configuration as plain TOML-like nested data (for the design file's echo).

        Returns
        -------
        dict
            Sections and keys as in ``default_design.toml``.
        """
        s = self.sampling
        sets = {"lambda": self.lam, "epsilon": self.epsilon, "w_margin": self.w_margin,
                "V_widening": list(self.V_widening), "guarantee": self.guarantee}
        return {
            "model": {"Ts": self.Ts, "working_mode": self.working_mode, "assembly_mode": self.assembly_mode},
            "robot": {"real": self.real.as_dict(), "identified": self.identified.as_dict()},
            "workspace": {"polygon": [list(v) for v in self.polygon], "speed_max": self.speed_max,
                          "min_singularity_margin": self.min_singularity_margin},
            "limits": {"tau_max": self.tau_max},
            "cost": {"Q": list(self.Q), "R": list(self.R), "T": list(self.T), "horizon": self.horizon},
            "ancillary": {"Q_K": list(self.Q_K), "R_K": list(self.R_K)},
            "sets": sets,
            "sampling": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(s).items()},
            "compensated": {k: [] if v is None else list(v) for k, v in asdict(self.compensated).items()},
            "monitor": asdict(self.monitor),
            "delay": {"loop_delays": list(self.delay.loop_delays),
                      "previous_input_directions": self.delay.previous_input_directions},
        }


def canonical_json(data: Any) -> str:
    """``data`` as canonical JSON: keys sorted, no whitespace, floats by ``repr``, no NaN.

    Parameters
    ----------
    data : JSON-type data
        Plain nested data (dicts, lists, strings, numbers, booleans, None).

    Returns
    -------
    str
        The same text for equal data, whatever the dicts' order.
    """
    return json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def design_config_sha256(config: DesignConfig) -> str:
    """The design's identity: SHA-256 of the canonical JSON of the resolved configuration.

    Computed from :meth:`DesignConfig.to_dict` (every value resolved: defaults, the user's
    file and overrides), so an empty configuration file and none give the same hash, the
    same values written otherwise (``2`` or ``2.0``, another order, comments) too, and any
    changed value another. Cheap: the design is not run.

    Parameters
    ----------
    config : DesignConfig
        A loaded configuration (:func:`load_design_config`).

    Returns
    -------
    str
        64 lowercase hex digits; ``design.json`` records it as ``config_sha256``.
    """
    return config_dict_sha256(config.to_dict())


def config_dict_sha256(data: Mapping[str, Any]) -> str:
    """:func:`design_config_sha256` of a configuration already as plain data (``to_dict``'s, or its JSON echo)."""
    return hashlib.sha256(canonical_json(data).encode("ascii")).hexdigest()


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as stream:
            return tomllib.load(stream)
    except FileNotFoundError:
        raise DesignError(f"configuration file {path} does not exist") from None
    except OSError as exc:
        raise DesignError(f"cannot read configuration file {path}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise DesignError(f"configuration file {path} is not valid TOML: {exc}") from None


def _overlay(base: dict[str, Any], update: Mapping[str, Any], where: str, free: tuple[str, ...]) -> None:
    """Deep-merge ``update`` into ``base``; keys not in ``base`` are errors unless under ``free``."""
    for key, value in update.items():
        name = f"{where}.{key}" if where else str(key)
        if "." in str(key) and not where:  # dotted override "section.key"
            head, rest = str(key).split(".", 1)
            _overlay(base, {head: {rest: value}}, "", free)
            continue
        if key not in base and where not in free:
            raise DesignError(f"unknown configuration key '{name}'")
        if isinstance(base.get(key), dict) and name not in free:
            if not isinstance(value, Mapping):
                raise DesignError(f"configuration key '{name}' must be a table, got {value!r}")
            _overlay(base[key], value, name, free)
        elif isinstance(base.get(key), dict):  # a free table (robot overrides): merge as is
            if not isinstance(value, Mapping):
                raise DesignError(f"configuration key '{name}' must be a table, got {value!r}")
            base[key].update(value)
        else:
            base[key] = value


def _number(data: dict, section: str, key: str, low: float | None = None, high: float | None = None,
            low_open: bool = False, high_open: bool = False) -> float:
    value = data[section][key]
    name = f"{section}.{key}"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DesignError(f"configuration key '{name}' must be a finite number, got {value!r}")
    if low is not None and (value < low or (low_open and value == low)):
        raise DesignError(f"configuration key '{name}' = {value} must be {'>' if low_open else '>='} {low}")
    if high is not None and (value > high or (high_open and value == high)):
        raise DesignError(f"configuration key '{name}' = {value} must be {'<' if high_open else '<='} {high}")
    return float(value)


def _integer(data: dict, section: str, key: str, low: int) -> int:
    value = data[section][key]
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise DesignError(f"configuration key '{section}.{key}' must be an integer >= {low}, got {value!r}")
    return int(value)


def _vector(data: dict, section: str, key: str, size: int, positive: bool, allow_empty: bool = False):
    value = data[section][key]
    name = f"{section}.{key}"
    if allow_empty and isinstance(value, list) and not value:
        return None
    if (not isinstance(value, list) or len(value) != size
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in value)):
        raise DesignError(f"configuration key '{name}' must be a list of {size} finite numbers "
                          f"(the diagonal), got {value!r}")
    if any(v < 0 or (positive and v == 0) for v in value):
        raise DesignError(f"configuration key '{name}' must be {'positive' if positive else 'non-negative'}, "
                          f"got {value!r}")
    return tuple(float(v) for v in value)


def _compensated(data: dict) -> CompensatedConfig:
    """The ``[compensated]`` section, validated."""
    section = "compensated"
    weights = {key: _vector(data, section, key, size, positive)
               for key, size, positive in (("Q", 4, False), ("R", 2, True), ("T", 2, True),
                                           ("Q_Omega", 4, False), ("R_Omega", 2, True))}
    for key in ("Q", "Q_Omega"):
        if weights[key][0] == 0.0 or weights[key][1] == 0.0:
            raise DesignError(f"configuration key '{section}.{key}' must weight both positions (> 0): "
                              "the LQR needs a detectable cost")
    value = data[section]["disturbance_bound"]
    if (not isinstance(value, list) or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0
                   for v in value)):
        raise DesignError(f"configuration key '{section}.disturbance_bound' must be two positive numbers [m/s^2] "
                          f"(D, the box of the disturbance estimate whose image B D the tube absorbs), got {value!r}")
    gain = data[section]["K_Omega"]
    if not (isinstance(gain, list) and (not gain or (len(gain) == 2 and all(
            not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) for v in gain)))):
        raise DesignError(f"configuration key '{section}.K_Omega' must be [] (dlqr of Q_Omega, R_Omega) or "
                          f"[kp, kd], the terminal gain per axis, got {gain!r}")
    return CompensatedConfig(K_Omega=tuple(float(v) for v in gain) if gain else None,
                             disturbance_bound=tuple(float(v) for v in value), **weights)


def _widening(data: dict) -> tuple[float, ...]:
    """``[sets] V_widening``, validated: four finite non-negative numbers."""
    value = data["sets"]["V_widening"]
    if (not isinstance(value, list) or len(value) != 4
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0
                   for v in value)):
        raise DesignError("configuration key 'sets.V_widening' must be a list of 4 finite non-negative numbers "
                          f"[x, y, vx, vy] (m, m, m/s, m/s, added to V's sampled half-widths), got {value!r}")
    return tuple(float(v) for v in value)


def _delay(data: dict, Ts: float) -> DelayConfig:
    """The ``[delay]`` section, validated against the sampling time."""
    value = data["delay"]["loop_delays"]
    if (not isinstance(value, list)
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in value)):
        raise DesignError(f"configuration key 'delay.loop_delays' must be a list of delays [s], got {value!r}")
    for v in value:
        if not 0.0 < v <= Ts:
            raise DesignError(f"configuration key 'delay.loop_delays' has {v}: each delay must be in "
                              f"(0, Ts = {Ts:g}] s (zero is always designed)")
    if len(set(value)) != len(value):
        raise DesignError(f"configuration key 'delay.loop_delays' repeats a delay: {value!r}")
    return DelayConfig(tuple(float(v) for v in value),
                       _integer(data, "delay", "previous_input_directions", 0))


def _grid(data: dict, key: str) -> tuple[int, int]:
    value = data["sampling"][key]
    if (not isinstance(value, list) or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int) or v < 2 for v in value)):
        raise DesignError(f"configuration key 'sampling.{key}' must be two integers >= 2, got {value!r}")
    return int(value[0]), int(value[1])


def _parameters(base: RobotParameters, overrides: Mapping[str, Any], name: str) -> RobotParameters:
    values = base.as_dict()
    for key, value in overrides.items():
        if key not in values:
            raise DesignError(f"unknown configuration key 'robot.{name}.{key}' (not a robot parameter)")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DesignError(f"configuration key 'robot.{name}.{key}' must be a number, got {value!r}")
        values[key] = float(value)
    try:
        return RobotParameters(**values)
    except ValueError as exc:
        raise DesignError(f"robot.{name}: {exc}") from None


def _polygon(value: Any) -> tuple[tuple[float, float], ...]:
    if (not isinstance(value, list) or len(value) < 3
            or any(not isinstance(v, list) or len(v) != 2 for v in value)
            or any(isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c)
                   for v in value for c in v)):
        raise DesignError("configuration key 'workspace.polygon' must be a list of at least three "
                          f"[x, y] vertices, got {value!r}")
    vertices = tuple((float(x), float(y)) for x, y in value)
    n = len(vertices)
    edges = [(vertices[(i + 1) % n][0] - vertices[i][0], vertices[(i + 1) % n][1] - vertices[i][1])
             for i in range(n)]
    turning = 0.0
    for i in range(n):
        (ex, ey), (fx, fy) = edges[i], edges[(i + 1) % n]
        cross, dot = ex * fy - ey * fx, ex * fx + ey * fy
        if cross <= 0.0:
            raise DesignError("configuration key 'workspace.polygon' must be a convex polygon with "
                              f"counter-clockwise vertices; the turn at vertex {(i + 1) % n} "
                              f"{vertices[(i + 1) % n]} is {'clockwise' if cross < 0 else 'straight'}")
        turning += math.atan2(cross, dot)
    if abs(turning - 2.0 * math.pi) > 1e-6:  # all turns left: simple iff they sum to 2 pi
        raise DesignError("configuration key 'workspace.polygon' winds around more than once")
    return vertices


def _choice(data: dict, key: str, choices: Mapping[str, Any], section: str = "model") -> str:
    value = data[section][key]
    if not isinstance(value, str) or value not in choices:
        raise DesignError(f"configuration key '{section}.{key}' must be one of {', '.join(choices)}, got {value!r}")
    return str(value)


def load_design_config(path: str | Path | None = None,
                       overrides: Mapping[str, Any] | None = None) -> DesignConfig:
    """Load the default design configuration, overlay a user file and overrides, validate.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file with some of the sections and keys of ``default_design.toml``.
    overrides : mapping, optional
        Further values, applied last: nested (``{"limits": {"tau_max": 150.0}}``) or with
        dotted keys (``{"limits.tau_max": 150.0}``).

    Returns
    -------
    DesignConfig

    Raises
    ------
    DesignError
        For an unreadable file, an unknown key (named), a wrong type or a value out of range.
    """
    data = _read_toml(DEFAULT_CONFIG_PATH)
    free = ("robot.real", "robot.identified")
    if path is not None:
        _overlay(data, _read_toml(Path(path)), "", free)
    if overrides:
        _overlay(data, copy.deepcopy(dict(overrides)), "", free)

    Q = _vector(data, "cost", "Q", 4, positive=False)
    R = _vector(data, "cost", "R", 2, positive=True)
    Q_K = _vector(data, "ancillary", "Q_K", 4, positive=False, allow_empty=True) or Q
    R_K = _vector(data, "ancillary", "R_K", 2, positive=True, allow_empty=True) or R
    for name, weights in (("cost.Q", Q), ("ancillary.Q_K", Q_K)):
        if weights[0] == 0.0 or weights[1] == 0.0:
            raise DesignError(f"configuration key '{name}' must weight both positions (> 0): "
                              "the LQR needs a detectable cost")
    sampling = SamplingConfig(
        singularity_grid=_grid(data, "singularity_grid"),
        singularity_edge_points=_integer(data, "sampling", "singularity_edge_points", 2),
        estimation_grid=_grid(data, "estimation_grid"),
        estimation_velocity_grid=_integer(data, "sampling", "estimation_velocity_grid", 2),
        input_grid=_grid(data, "input_grid"),
        input_velocity_grid=_integer(data, "sampling", "input_velocity_grid", 2),
        disturbance_grid=_grid(data, "disturbance_grid"),
        disturbance_velocity_grid=_integer(data, "sampling", "disturbance_velocity_grid", 2),
        disturbance_input_directions=_integer(data, "sampling", "disturbance_input_directions", 0),
        plant_substeps=_integer(data, "sampling", "plant_substeps", 1),
    )
    Ts = _number(data, "model", "Ts", 0.0, 1.0, low_open=True)
    return DesignConfig(
        Ts=Ts,
        working_mode=_choice(data, "working_mode", WORKING_MODES),
        assembly_mode=_choice(data, "assembly_mode", ASSEMBLY_MODES),
        real=_parameters(REAL, data["robot"]["real"], "real"),
        identified=_parameters(IDENTIFIED, data["robot"]["identified"], "identified"),
        polygon=_polygon(data["workspace"]["polygon"]),
        speed_max=_number(data, "workspace", "speed_max", 0.0, 100.0, low_open=True),
        min_singularity_margin=_number(data, "workspace", "min_singularity_margin", 0.0, 1.0, high_open=True),
        tau_max=_number(data, "limits", "tau_max", 0.0, low_open=True),
        Q=Q, R=R, T=_vector(data, "cost", "T", 2, positive=True),
        horizon=_integer(data, "cost", "horizon", 1),
        Q_K=Q_K, R_K=R_K,
        lam=_number(data, "sets", "lambda", 0.0, 1.0, low_open=True),
        epsilon=_number(data, "sets", "epsilon", 0.0, low_open=True),
        w_margin=_number(data, "sets", "w_margin", 1.0),
        sampling=sampling,
        compensated=_compensated(data),
        monitor=MonitorConfig(
            jerk_samples=_integer(data, "monitor", "jerk_samples", 100),
            jerk_margin=_number(data, "monitor", "jerk_margin", 1.0),
            stop_fraction=_number(data, "monitor", "stop_fraction", 0.0, 1.0, low_open=True),
            hold_kp=_number(data, "monitor", "hold_kp", 0.0),
            hold_after=_number(data, "monitor", "hold_after", 0.0, 10.0),
            seed=_integer(data, "monitor", "seed", 0)),
        delay=_delay(data, Ts),
        V_widening=_widening(data),
        guarantee=_choice(data, "guarantee", GUARANTEES, "sets"),
    )
