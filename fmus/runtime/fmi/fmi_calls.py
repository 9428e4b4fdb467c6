"""The FMI 2.0 calling sequence as the pythonfmu slaves keep it: their twins of the native glue's checks.

The native FMUs enforce the FMI 2.0 calling-sequence table (``fmus/native/fmi2_sequence.c``);
a pythonfmu slave keeps the part it sees (pythonfmu forwards the life cycle, the values and the
steps to it) with the same words: a call out of the table, a step that is not positive, finite
and within :data:`~fmus.runtime.sampling.TIME_BOUND`, a start time beyond it. pythonfmu can return
no ``fmi2Error``, so the slave logs the refusal with status *error*, fails the instance (every
later step is ``fmi2Discard``) and returns; the native FMU returns ``fmi2Error`` with the same log
line. See :class:`~fmus.runtime.fmi.slave_base.SlaveBase`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from typing import Any

from ..sampling import beyond_time_bound

#: The states a slave can be in (the native glue's names; no Model Exchange in pythonfmu).
INSTANTIATED, INITIALIZATION, STEP_COMPLETE, STEP_FAILED, TERMINATED, ERROR = (
    "instantiated", "initialization mode", "step complete", "step failed", "terminated", "error")
STATES = (INSTANTIATED, INITIALIZATION, STEP_COMPLETE, STEP_FAILED, TERMINATED, ERROR)

#: Life-cycle call -> (its FMI name, the states it is allowed in, the state it leads to).
LIFE_CYCLE = {
    "setup_experiment": ("fmi2SetupExperiment", (INSTANTIATED,), INSTANTIATED),
    "enter_initialization_mode": ("fmi2EnterInitializationMode", (INSTANTIATED,), INITIALIZATION),
    "exit_initialization_mode": ("fmi2ExitInitializationMode", (INITIALIZATION,), STEP_COMPLETE),
    "terminate": ("fmi2Terminate", (STEP_COMPLETE, STEP_FAILED), TERMINATED),
}
#: The states fmi2SetReal and fmi2SetInteger are allowed in (Co-Simulation).
SETTABLE_IN = (INSTANTIATED, INITIALIZATION, STEP_COMPLETE)
#: The calls wrapped by :func:`life_cycle_call` where a slave class defines them.
GUARDED_CALLS = (*LIFE_CYCLE, "reset")


def not_allowed(function: str, state: str) -> str:
    """The refusal of a call out of the table (the native glue's words).

    Parameters
    ----------
    function : str
        The FMI function (``fmi2Terminate``).
    state : str
        The state it was called in.

    Returns
    -------
    str
        ``"<function> is not allowed in state <state> (the FMI 2.0 calling sequence)"``.
    """
    return f"{function} is not allowed in state {state} (the FMI 2.0 calling sequence)"


def start_time_problem(start_time: float) -> str | None:
    """The refusal of ``fmi2SetupExperiment``'s start time, or ``None`` (finite, within the time bound)."""
    if not math.isfinite(start_time):
        return f"fmi2SetupExperiment: startTime = {start_time:g} s is not finite"
    problem = beyond_time_bound("startTime", start_time)
    return None if problem is None else f"fmi2SetupExperiment: {problem}"


def step_problem(t: float, h: float) -> str | None:
    """The refusal of ``fmi2DoStep(t, h)``'s arguments, or ``None``.

    Parameters
    ----------
    t : float
        The communication point [s].
    h : float
        The communication step [s].

    Returns
    -------
    str or None
        Why the step is refused: not positive and finite, or beyond the time bound.
    """
    if not (math.isfinite(t) and math.isfinite(h) and h > 0.0):
        return f"fmi2DoStep: t = {t:g} s, step {h:g} s: a step must be positive and finite"
    problem = beyond_time_bound("t", t) or beyond_time_bound("t + step", t + h)
    return None if problem is None else f"fmi2DoStep: {problem}"


def reference_problem(function: str, vr: int) -> str:
    """The refusal of a value reference that names no variable of the call's type."""
    return f"{function}: value reference {vr} is not a variable of that type"


def setting_problem(function: str, name: str, causality: str) -> str:
    """The refusal of setting a variable that is not settable now (a fixed parameter, an output)."""
    why = "after initialisation (a fixed parameter)" if causality == "parameter" else "(not an input or parameter)"
    return f"{function}: {name} cannot be set {why}"


def life_cycle_call(method, name: str):
    """``method`` in the calling sequence, every exception turned into a logged error that fails the instance.

    A call out of the table (:data:`LIFE_CYCLE`) fails the instance with the native glue's log
    line; an allowed call on a failed instance (fmi2Terminate after a failed step) only changes
    the state; a non-finite Real output after ``exit_initialization_mode`` fails the instance.

    Parameters
    ----------
    method : callable
        The slave's method.
    name : str
        Its name (``"exit_initialization_mode"``).

    Returns
    -------
    callable
        The wrapped method (it returns ``None``).
    """
    function, allowed, after = LIFE_CYCLE.get(name, (name, None, None))

    @functools.wraps(method)
    def call(self, *args, **kwargs):
        if allowed is not None and self.fmi_state not in allowed:
            self.fail(not_allowed(function, self.fmi_state))
            return None
        if self.failure is None:
            try:
                method(self, *args, **kwargs)
                if name == "exit_initialization_mode":  # no non-finite output with fmi2OK
                    self.require_finite(self.real_outputs(), what="output")
            except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu's C++ layer
                self.fail(f"{name}: {exc}")
        if after is not None and (self.failure is None or self.fmi_state == STEP_FAILED):
            self.enter_state(after)
        return None
    return call


class CallSequence:
    """The calling sequence of :class:`~fmus.runtime.fmi.slave_base.SlaveBase` (a mixin of it).

    The life-cycle calls (:data:`GUARDED_CALLS`) of every subclass are wrapped by
    :func:`life_cycle_call`; a set that the state, the type or the causality does not allow,
    and a value reference of no variable, are logged and fail the instance instead of raising
    (pythonfmu would turn an exception into ``fmi2Fatal``). It uses the slave's ``fail``,
    ``failure``, ``require_finite`` and its maps of value references (``_real_attributes``,
    ``_integer_attributes``, ``_causalities``, ``_settable``).
    """

    #: The state in the FMI 2.0 calling sequence (:data:`STATES`).
    fmi_state = INSTANTIATED

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        for name in GUARDED_CALLS:
            if name in cls.__dict__:
                setattr(cls, name, life_cycle_call(cls.__dict__[name], name))

    def enter_state(self, state: str) -> None:
        """Move to ``state`` of the calling sequence (one of :data:`STATES`).

        Inputs and parameters are settable until the initialisation ends, inputs alone while
        stepping, nothing in the other states.

        Parameters
        ----------
        state : str
            The new state.
        """
        self.fmi_state = state
        keep = ("input", "parameter") if state in (INSTANTIATED, INITIALIZATION) else \
            ("input",) if state == STEP_COMPLETE else ()
        for kind, attributes in (("r", self._real_attributes), ("i", self._integer_attributes)):
            self._settable[kind] = {vr: name for vr, name in attributes.items() if self._causalities[name] in keep}

    def real_outputs(self) -> list[str]:
        """The names of the Real outputs."""
        return [name for name in self._real_attributes.values() if self._causalities[name] == "output"]

    def _refused_get(self, vrs: list[int], attributes: dict[int, str], function: str, missing: Any) -> list:
        """A get with a value reference of no variable of the type: logged and failed, ``missing`` for it."""
        self.fail(reference_problem(function, next(vr for vr in vrs if vr not in attributes)))
        return [getattr(self, attributes[vr]) if vr in attributes else missing for vr in vrs]

    def _refused_set(self, vrs: list[int], attributes: dict[int, str], function: str) -> None:
        """A set the calling sequence, the type or the causality refuses: logged and failed (nothing raised)."""
        if self.fmi_state not in SETTABLE_IN:
            self.fail(not_allowed(function, self.fmi_state))
            return
        unknown = [vr for vr in vrs if vr not in attributes]
        if unknown:
            self.fail(reference_problem(function, unknown[0]))
            return
        settable = self._settable["r" if attributes is self._real_attributes else "i"]
        name = next(attributes[vr] for vr in vrs if vr not in settable)
        self.fail(setting_problem(function, name, self._causalities[name]))

    def get_boolean(self, vrs: Iterable[int]) -> list[bool]:
        """No Boolean variables: any value reference is refused (logged, the instance failed)."""
        vrs = list(vrs)
        return self._refused_get(vrs, {}, "fmi2GetBoolean", False) if vrs else []

    def get_string(self, vrs: Iterable[int]) -> list[str]:
        """No String variables: any value reference is refused (logged, the instance failed)."""
        vrs = list(vrs)
        return self._refused_get(vrs, {}, "fmi2GetString", "") if vrs else []

    def set_boolean(self, vrs: Iterable[int], values: Iterable[bool]) -> None:
        """No Boolean variables: any value reference is refused (logged, the instance failed)."""
        vrs = list(vrs)
        if vrs:
            self._refused_set(vrs, {}, "fmi2SetBoolean")

    def set_string(self, vrs: Iterable[int], values: Iterable[str]) -> None:
        """No String variables: any value reference is refused (logged, the instance failed)."""
        vrs = list(vrs)
        if vrs:
            self._refused_set(vrs, {}, "fmi2SetString")

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        """FMI ``fmi2SetupExperiment``: a start time not finite or beyond the time bound fails the instance.

        Parameters
        ----------
        start_time : float
            The start time [s].
        stop_time, tolerance : float, optional
            Unused.
        """
        problem = start_time_problem(start_time)
        if problem is not None:
            self.fail(problem)

    def enter_initialization_mode(self) -> None:
        """FMI ``fmi2EnterInitializationMode`` (a slave builds what it needs here or at the exit)."""

    def exit_initialization_mode(self) -> None:
        """FMI ``fmi2ExitInitializationMode`` (a slave builds its model from the parameters here)."""

    def terminate(self) -> None:
        """FMI ``fmi2Terminate``: nothing to release."""


for _name in LIFE_CYCLE:  # the defaults keep the calling sequence too
    setattr(CallSequence, _name, life_cycle_call(CallSequence.__dict__[_name], _name))
