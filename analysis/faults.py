"""Sensor faults in a recorded run: what was injected, when it was detected, how the robot stopped.

:func:`fault_summary` reads the estimator's fault status (``fault_code``,
``fault_joint_detected``, ``fault_time``, ``fault_angle_bound``, ``fault_injected_time``)
and the controller's ``stop_time`` and measures the stop on the TRUE TCP (``plant.*``):

==========================  ========================================================
key                         meaning
==========================  ========================================================
``injected_time_s``         first time an injected fault acted (null: none injected)
``detected``                whether the monitor reported a fault
``kind``                    ``inconsistent``, ``non-finite``, ``lost`` (null: none)
``joint``                   the faulty joint (1, 2; 0: both, a lost measurement)
``detection_time_s``        time of the detection (null: none)
``detection_delay_s``       detection minus injection [s] (null unless both)
``stop_time_s``             time the controller started its stop (null: none)
``rest_time_s``             first time after the detection from which the true speed
                            stays below :data:`REST_SPEED` to the end (null: never)
``time_to_rest_s``          rest minus detection [s]
``stopping_distance_m``     true TCP from the detection to the last row [m]
``max_excursion_m``         largest true-TCP distance from the detection point after it [m]
``estimate_error_max_m``    largest |p − p̂| (true vs estimated position) after the
                            detection: the degraded estimate's error [m]
``angle_bound_rad``         the monitor's bound on the carried-on angle at the end [rad]
``final_speed``             true TCP speed at the last row [m/s]
==========================  ========================================================
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fmus.runtime.monitor import FAULT_NAMES, FAULT_NONE
from orchestrator.results import SimulationResult

from . import signals as sig
from .samples import stack_columns

__all__ = ["REST_SPEED", "fault_lines", "fault_summary", "has_fault_columns"]

#: The robot is at rest below this true TCP speed [m/s] (1 mm/s).
REST_SPEED = 1e-3


def has_fault_columns(result: Any) -> bool:
    """Whether a result (anything supporting ``in``) records the estimator's fault status."""
    return sig.FAULT_TIME in result and sig.FAULT_CODE in result


def _last_time(result: SimulationResult, name: str) -> float | None:
    if name not in result:
        return None
    value = float(result.column(name)[-1])
    return value if value >= 0.0 else None


def fault_summary(result: SimulationResult) -> dict[str, Any] | None:
    """The fault figures of a run (table in the module docstring).

    Parameters
    ----------
    result : SimulationResult
        The recorded run, with the true TCP state and the estimator's fault columns.

    Returns
    -------
    dict or None
        None if the run has no fault columns.
    """
    if not has_fault_columns(result) or len(result) == 0:
        return None
    t = result.time
    code = int(round(float(result.column(sig.FAULT_CODE)[-1])))
    detected = code != FAULT_NONE
    injected = _last_time(result, sig.FAULT_INJECTED_TIME)
    detection = _last_time(result, sig.FAULT_TIME) if detected else None
    summary: dict[str, Any] = {
        "injected_time_s": injected, "detected": detected,
        "kind": FAULT_NAMES.get(code, str(code)) if detected else None,
        "joint": int(round(float(result.column(sig.FAULT_JOINT)[-1]))) if detected and sig.FAULT_JOINT in result
        else None,
        "detection_time_s": detection,
        "detection_delay_s": None if detection is None or injected is None else detection - injected,
        "stop_time_s": _last_time(result, sig.STOP_TIME),
        "rest_time_s": None, "time_to_rest_s": None, "stopping_distance_m": None, "max_excursion_m": None,
        "estimate_error_max_m": None,
        "angle_bound_rad": float(result.column(sig.FAULT_ANGLE_BOUND)[-1]) if sig.FAULT_ANGLE_BOUND in result
        else None,
    }
    position = stack_columns(result, sig.TRUE_POSITION)
    velocity = stack_columns(result, (sig.TRUE_VX, sig.TRUE_VY))
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    summary["final_speed"] = float(speed[-1])
    if detection is None:
        return summary
    k = int(np.searchsorted(t, detection - 1e-9))
    after = slice(k, None)
    moving = np.flatnonzero(~(speed[after] < REST_SPEED))  # NaN counts as moving
    if moving.size == 0:
        rest = float(t[k])
    elif k + moving[-1] + 1 < len(t):
        rest = float(t[k + moving[-1] + 1])
    else:
        rest = None
    summary["rest_time_s"] = rest
    summary["time_to_rest_s"] = None if rest is None else rest - detection
    offsets = position[after] - position[k]
    summary["stopping_distance_m"] = float(np.hypot(*offsets[-1]))
    summary["max_excursion_m"] = float(np.max(np.hypot(offsets[:, 0], offsets[:, 1])))
    if all(n in result for n in sig.EST_POSITION):
        error = position[after] - stack_columns(result, sig.EST_POSITION)[after]
        summary["estimate_error_max_m"] = float(np.max(np.hypot(error[:, 0], error[:, 1])))
    return summary


def fault_lines(summaries: dict[str, dict[str, Any]]) -> list[str]:
    """One line per run whose monitor detected a sensor fault: when, and how the robot stopped.

    Parameters
    ----------
    summaries : dict of str to dict
        Controller name → summary (its ``fault`` entry, :func:`fault_summary`).

    Returns
    -------
    list of str
        Empty when no run detected a fault.
    """
    lines = []
    for name, summary in summaries.items():
        fault = summary.get("fault") or {}
        if not fault.get("detected"):
            continue
        joint = {0: "both joints", 1: "joint 1", 2: "joint 2"}.get(fault.get("joint"), "a joint")
        injected = fault.get("injected_time_s")
        line = (f"{sig.label(name)}: sensor fault ({fault.get('kind')}, {joint}) detected at "
                f"{fault['detection_time_s']:g} s" + (f", injected at {injected:g} s" if injected is not None else ""))
        if fault.get("time_to_rest_s") is not None:
            line += (f"; at rest {fault['time_to_rest_s']:.2f} s later, "
                     f"{1000 * fault['stopping_distance_m']:.1f} mm from where it was detected")
        else:
            line += "; not at rest by the end of the run"
        lines.append(line)
    return lines
