"""Common FMI plumbing of every slave: variables with units, input checks, error state.

pythonfmu 0.7 maps a Python exception to ``fmi2Fatal`` and a ``False`` return of
``do_step`` to ``fmi2Discard``; it offers no way to return ``fmi2Error``, and its handling of
a Python exception corrupts the interpreter's heap (a process that sees a few dozen of them
crashes). So no exception ever leaves a slave: in ``do_step`` a bad input or a failing
computation is logged with status *error* and the step returns ``fmi2Discard``; in the
life-cycle calls (setup, initialisation, terminate, reset) the error is logged with status
*error* and the call returns, leaving the instance failed. A failed instance keeps its
outputs at their last valid values (never NaN) and refuses every later step the same way.
Hosts should treat an error logged during initialisation as a failed initialisation (the
project's orchestrator does).

Every FMU's slave class must define its own ``__init__`` (even one that only calls
``super().__init__``): pythonfmu 0.7's loader releases the slave module once too often when
the class inherits its constructor, and the next instance created in the same process then
meets a freed module (a crash or "bad argument to internal function"). The builder refuses
such a class.

FMU state (``fmi2GetFMUstate``/``fmi2SetFMUstate``/``fmi2SerializeFMUstate``): pythonfmu
0.7 keeps whatever ``_get_fmu_state`` returns as the FMU state and serialises it with the
class's ``_fmu_state_to_bytes``; its default covers the registered variables only. This base
class overrides all four so that a state is the WHOLE instance: every registered variable
(inputs, outputs, parameters), the failure flag and the slave's internal state from
:meth:`SlaveBase.get_internal_state` (e.g. the plant's integrated state, the MPC's previous
plan and working set). A state is a plain ``dict`` of JSON types (schema
:data:`STATE_SCHEMA`), a snapshot independent of later steps; serialised it is compact JSON
(floats written with ``repr``, so a round trip is exact; NaN/Infinity as JSON extensions).
Restoring sets the variables, then calls :meth:`SlaveBase.set_internal_state`, which
rebuilds the parameter-dependent objects from the restored parameters (so a state can be
restored into a fresh instance of the same FMU) and puts the dynamic state back.
"""

from __future__ import annotations

import functools
import json
import math
from abc import abstractmethod
from collections.abc import Iterable
from typing import Any

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

#: Identifies the layout of the FMU states written by :meth:`SlaveBase._get_fmu_state`.
STATE_SCHEMA = "rmpct-5r.fmu-state/1"

_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
}


_GUARDED_CALLS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode",
                  "terminate", "reset")


def _guarded(method, name: str):
    """``method`` with every exception turned into a logged error (see the module docstring)."""
    @functools.wraps(method)
    def call(self, *args, **kwargs):
        if self.failure is not None:
            return None
        try:
            return method(self, *args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu's C++ layer
            self.fail(f"{name}: {exc}")
            return None
    return call


class SlaveBase(Fmi2Slave):
    """Base class of the project's slaves.

    Subclasses declare variables with :meth:`add_real` / :meth:`add_integer` (each with an
    SI unit and a description, which the builder writes into modelDescription.xml), build
    their model in :meth:`exit_initialization_mode` and implement :meth:`step`.
    """

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        for name in _GUARDED_CALLS:
            if name in cls.__dict__:
                setattr(cls, name, _guarded(cls.__dict__[name], name))

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.variable_units: dict[str, str] = {}
        self.failure: str | None = None
        # value reference -> attribute name, per type: the fast paths of get/set below
        self._real_attributes: dict[int, str] = {}
        self._integer_attributes: dict[int, str] = {}

    def add_real(self, name: str, causality: str, unit: str, description: str,
                 start: float = 0.0) -> None:
        """Declare a Real variable (attribute ``name``) with its unit and description."""
        setattr(self, name, float(start))
        variability = Fmi2Variability.fixed if causality == "parameter" else Fmi2Variability.continuous
        self.register_variable(Real(name, causality=_CAUSALITY[causality], description=description,
                                    variability=variability))
        self._real_attributes[len(self.vars) - 1] = name
        self.variable_units[name] = unit

    def add_integer(self, name: str, causality: str, unit: str, description: str,
                    start: int = 0) -> None:
        """Declare an Integer variable (attribute ``name``) with its unit and description."""
        setattr(self, name, int(start))
        variability = Fmi2Variability.fixed if causality == "parameter" else Fmi2Variability.discrete
        self.register_variable(Integer(name, causality=_CAUSALITY[causality], description=description,
                                       variability=variability))
        self._integer_attributes[len(self.vars) - 1] = name
        self.variable_units[name] = unit

    # pythonfmu's get/set go through a lambda and a type check per variable; these read and
    # write the attributes directly (a value reference of another type falls back to
    # pythonfmu, which raises its TypeError). Every call of the 10 ms loop passes here.
    def get_real(self, vrs):
        attributes, values = self._real_attributes, self.__dict__
        try:
            return [values[attributes[vr]] for vr in vrs]
        except KeyError:
            return super().get_real(vrs)

    def set_real(self, vrs, values):
        attributes, target = self._real_attributes, self.__dict__
        try:
            for vr, value in zip(vrs, values):
                target[attributes[vr]] = value
        except KeyError:
            super().set_real(vrs, values)

    def get_integer(self, vrs):
        attributes, values = self._integer_attributes, self.__dict__
        try:
            return [values[attributes[vr]] for vr in vrs]
        except KeyError:
            return super().get_integer(vrs)

    def require_finite(self, names: Iterable[str], what: str = "input") -> None:
        """Raise ``ValueError`` naming the first of ``names`` whose value is NaN or infinite."""
        for name in names:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{what} {name} = {value} is not finite; the {self.modelName} "
                                 f"instance '{self.instance_name}' refuses to step")

    def fail(self, message: str) -> bool:
        """Log ``message`` with status error, mark the instance failed, return ``False``."""
        self.failure = message
        self.log(f"{self.modelName} '{self.instance_name}': {message}", Fmi2Status.error)
        return False

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.failure is not None:
            return self.fail(f"refusing to step after an earlier error ({self.failure})")
        try:
            self.step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - every failure becomes an FMI status
            return self.fail(f"t = {current_time:.6g} s: {exc}")
        return True

    @abstractmethod
    def step(self, current_time: float, step_size: float) -> None:
        """Compute one communication step; raise on any problem (it becomes ``fmi2Discard``)."""

    # ----------------------------------------------------------------------------------
    # FMU state (see the module docstring)

    def get_internal_state(self) -> dict[str, Any]:
        """The slave's state beyond its registered variables, as fresh JSON-type objects.

        Override in slaves that keep state in Python objects; the default has none.
        """
        return {}

    def set_internal_state(self, internal: dict[str, Any]) -> None:
        """Restore :meth:`get_internal_state`'s output; called after the variables are set."""

    def _get_fmu_state(self) -> dict[str, Any]:
        variables = {var.name: var.getter() for var in self.vars.values()}
        return {"schema": STATE_SCHEMA, "model": self.modelName, "variables": variables,
                "failure": self.failure, "internal": self.get_internal_state()}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        if not isinstance(state, dict) or state.get("schema") != STATE_SCHEMA:
            raise ValueError(f"{self.modelName}: not an FMU state of this FMU "
                             f"(expected schema {STATE_SCHEMA})")
        if state.get("model") != self.modelName:
            raise ValueError(f"{self.modelName}: the FMU state belongs to {state.get('model')!r}")
        by_name = {var.name: var for var in self.vars.values()}
        variables = state["variables"]
        unknown = [name for name in variables if name not in by_name]
        if unknown:
            raise ValueError(f"{self.modelName}: the FMU state names unknown variables {unknown}")
        for name, value in variables.items():
            var = by_name[name]
            if isinstance(var, Real):
                value = float(value)
            elif isinstance(var, Integer):
                value = int(value)
            setattr(self, name, value)
        self.failure = state["failure"]
        self.set_internal_state(state["internal"])

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return json.dumps(state, separators=(",", ":"), allow_nan=True).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return json.loads(bytes(state).decode("utf-8"))
