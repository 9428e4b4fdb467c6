"""Common FMI plumbing of every slave: variables with units, input checks, error state, FMU state.

See docs/architecture.md, section 'Errors and statuses' (how pythonfmu's error handling
shapes the slaves) and section 'FMU interfaces' (the FMU state); the calling sequence the
slaves keep, as the native FMUs do, is :mod:`fmus.runtime.fmi.fmi_calls`.
"""

from __future__ import annotations

import json
import math
from abc import abstractmethod
from collections.abc import Iterable
from typing import Any

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from . import fmi_calls
from .fmi_calls import ERROR, INSTANTIATED, STEP_COMPLETE, STEP_FAILED, CallSequence

#: Identifies the layout of the FMU states written by :meth:`SlaveBase._get_fmu_state`.
STATE_SCHEMA = "rmpct-5r.fmu-state/3"

_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
}


class SlaveBase(CallSequence, Fmi2Slave):
    """Base class of the project's slaves.

    Subclasses declare variables with :meth:`add_real` / :meth:`add_integer` (each with an
    SI unit and a description, which the builder writes into modelDescription.xml), build
    their model in :meth:`exit_initialization_mode` and implement :meth:`step`.

    No exception leaves a slave (pythonfmu 0.7 turns one into ``fmi2Fatal`` and corrupts
    the interpreter's heap): an exception of :meth:`step` is logged with status *error* and
    :meth:`do_step` returns ``False`` (``fmi2Discard``); one of the life-cycle calls (setup,
    initialisation, terminate, reset) is logged likewise and the call returns. Either leaves
    the instance failed: its outputs keep their last valid values and every later step is
    refused the same way. The slave keeps the FMI 2.0 calling sequence as the native FMUs do
    (:class:`~fmus.runtime.fmi.fmi_calls.CallSequence`: life cycle, settable variables by state and
    causality, value references, step arguments), and a step that leaves a Real output
    non-finite fails.

    Every FMU's slave class must define its own ``__init__`` (even one that only calls
    ``super().__init__``): pythonfmu 0.7's loader mishandles a class that inherits its
    constructor, and the builder refuses one.

    An FMU state (``fmi2GetFMUstate`` and its kin) is the whole instance, a plain ``dict``
    of JSON types (schema :data:`STATE_SCHEMA`): every registered variable, the failure
    flag, the state of the calling sequence and :meth:`get_internal_state`. Restoring sets the variables, then calls
    :meth:`set_internal_state`, which must rebuild the parameter-dependent objects from the
    restored parameters (so a state can be restored into a fresh instance of the same FMU).
    Serialised, a state is compact JSON with floats written by ``repr`` (an exact round trip).

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments (``instance_name``, ``resources``, ...).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.variable_units: dict[str, str] = {}
        self.failure: str | None = None
        self._refusal_logged = False  # a step after the failure was refused and logged (once)
        #: The state in the FMI 2.0 calling sequence (:data:`~fmus.runtime.fmi.fmi_calls.STATES`).
        self.fmi_state = INSTANTIATED
        # value reference -> attribute name, per type: the fast paths of get/set below; the
        # settable ones by causality (the state picks which: enter_state)
        self._real_attributes: dict[int, str] = {}
        self._integer_attributes: dict[int, str] = {}
        self._causalities: dict[str, str] = {}
        self._settable: dict[str, dict[int, str]] = {"r": {}, "i": {}}
        self._outputs_checked: list[str] = []  # the Real outputs do_step checks (filled at the first step)

    def add_real(self, name: str, causality: str, unit: str, description: str,
                 start: float = 0.0) -> None:
        """Declare a Real variable (attribute ``name``) with its unit and description.

        Parameters
        ----------
        name : str
            Variable and attribute name.
        causality : str
            ``"parameter"`` (fixed), ``"input"`` or ``"output"`` (continuous).
        unit : str
            SI unit, as written into modelDescription.xml.
        description : str
            What the variable is.
        start : float
            Start value.
        """
        self._add_variable(Real, Fmi2Variability.continuous, self._real_attributes,
                           name, causality, unit, description, float(start))

    def add_integer(self, name: str, causality: str, unit: str, description: str,
                    start: int = 0) -> None:
        """Declare an Integer variable (attribute ``name``) with its unit and description.

        Parameters
        ----------
        name, causality, unit, description
            As for :meth:`add_real`; inputs and outputs are discrete, and counts and flags
            have the unit ``"1"``.
        start : int
            Start value.
        """
        self._add_variable(Integer, Fmi2Variability.discrete, self._integer_attributes,
                           name, causality, unit, description, int(start))

    #: Outputs that depend on no input (constants, counters of time, analysis-only truths).
    independent_outputs: tuple[str, ...] = ()

    def output_dependencies(self) -> dict[str, tuple[str, ...]]:
        """The inputs each output depends on, for modelDescription.xml's ModelStructure.

        An output is computed by ``doStep(t)`` from the inputs set at ``t`` and read after
        it (no output changes between two steps): it depends on every input, except the
        outputs named in :attr:`independent_outputs`, which depend on none.

        Returns
        -------
        dict
            Output name -> input names (empty: no dependency).
        """
        inputs = tuple(v.name for v in self.vars.values() if v.causality == Fmi2Causality.input)
        return {v.name: (() if v.name in self.independent_outputs else inputs)
                for v in self.vars.values() if v.causality == Fmi2Causality.output}

    def _add_variable(self, kind: type, variability: Fmi2Variability, attributes: dict[int, str],
                      name: str, causality: str, unit: str, description: str, start: float | int) -> None:
        """Set the attribute, register the variable (fixed if a parameter) and note its unit."""
        setattr(self, name, start)
        if causality == "parameter":
            variability = Fmi2Variability.fixed
        self.register_variable(kind(name, causality=_CAUSALITY[causality], description=description,
                                    variability=variability))
        attributes[len(self.vars) - 1] = name
        self.variable_units[name] = unit
        self._causalities[name] = causality
        if causality != "output":  # settable in the instantiated state
            self._settable["r" if kind is Real else "i"][len(self.vars) - 1] = name

    # pythonfmu's get/set go through a lambda and a type check per variable; these read and
    # write the attributes directly (a value reference of no variable of the type, or a set the
    # state or the causality does not allow, is refused by CallSequence, logged, instead of
    # pythonfmu's exception, fmi2Fatal). Every call of the 10 ms loop passes here, so
    # get_real and get_integer are written out, alike but for the attribute map and the
    # fallback: a shared helper costs a call more, and one body made for both (a closure
    # holding the map's name) reads the map by a dict lookup, 2-3 % slower than the
    # attribute access ``self._real_attributes``.
    def get_real(self, vrs: Iterable[int]) -> list[float]:
        """Values of Real variables.

        Parameters
        ----------
        vrs : iterable of int
            Value references.

        Returns
        -------
        list of float
            Their values.
        """
        attributes, values = self._real_attributes, self.__dict__
        try:
            return [values[attributes[vr]] for vr in vrs]
        except KeyError:
            return self._refused_get(list(vrs), attributes, "fmi2GetReal", math.nan)

    def set_real(self, vrs: Iterable[int], values: Iterable[float]) -> None:
        """Set Real variables.

        Parameters
        ----------
        vrs : iterable of int
            Value references.
        values : iterable of float
            Their new values.
        """
        attributes, target = self._settable["r"], self.__dict__
        try:
            for vr, value in zip(vrs, values):
                target[attributes[vr]] = value
        except KeyError:
            self._refused_set(list(vrs), self._real_attributes, "fmi2SetReal")

    def set_integer(self, vrs: Iterable[int], values: Iterable[int]) -> None:
        """Set Integer variables (value references ``vrs``) to ``values``; see :meth:`set_real`."""
        attributes, target = self._settable["i"], self.__dict__
        try:
            for vr, value in zip(vrs, values):
                target[attributes[vr]] = value
        except KeyError:
            self._refused_set(list(vrs), self._integer_attributes, "fmi2SetInteger")

    def get_integer(self, vrs: Iterable[int]) -> list[int]:
        """Values (a list of int) of the Integer variables of value references ``vrs``; see :meth:`get_real`."""
        attributes, values = self._integer_attributes, self.__dict__
        try:
            return [values[attributes[vr]] for vr in vrs]
        except KeyError:
            return self._refused_get(list(vrs), attributes, "fmi2GetInteger", 0)

    def require_finite(self, names: Iterable[str], what: str = "input") -> None:
        """Check that the variables ``names`` hold finite values.

        Parameters
        ----------
        names : iterable of str
            Variable names.
        what : str
            What they are, for the message (``"input"``, ``"parameter"``).

        Raises
        ------
        ValueError
            Naming the first of ``names`` whose value is NaN or infinite.
        """
        for name in names:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{what} {name} = {value} is not finite; the {self.modelName} "
                                 f"instance '{self.instance_name}' refuses to step")

    def fail(self, message: str, state: str = ERROR) -> bool:
        """Log ``message`` with status error and mark the instance failed.

        Parameters
        ----------
        message : str
            What went wrong (the model and instance names are prefixed).
        state : str
            The state of the calling sequence it leaves the instance in: ``"error"``, or
            ``"step failed"`` after a step that could not be made.

        Returns
        -------
        bool
            ``False``, the return value of a discarded step.
        """
        self.failure = message
        self.enter_state(state)
        self.log(f"{self.modelName} '{self.instance_name}': {message}", Fmi2Status.error)
        return False

    def do_step(self, current_time: float, step_size: float) -> bool:
        """FMI ``fmi2DoStep``: :meth:`step`, with any exception turned into a failed instance.

        Parameters
        ----------
        current_time : float
            Time at the start of the step [s].
        step_size : float
            Communication step [s].

        Returns
        -------
        bool
            ``True`` if the step was made, ``False`` (``fmi2Discard``) if it failed now or
            the instance had failed before; a call out of the calling sequence, or a step that
            is not positive, finite and within the time bound, fails the instance too (the
            native FMU's ``fmi2Error``, with the same log line). A non-finite output fails the step.
            A failed step leaves the outputs of the last completed step.
        """
        if self.failure is not None:  # logged once, as the native glue does
            if not self._refusal_logged:
                self._refusal_logged = True
                self.log(f"{self.modelName} '{self.instance_name}': refusing to step after an earlier error "
                         f"({self.failure})", Fmi2Status.error)
            return False
        if self.fmi_state != STEP_COMPLETE:
            return self.fail(fmi_calls.not_allowed("fmi2DoStep", self.fmi_state))
        problem = fmi_calls.step_problem(current_time, step_size)
        if problem is not None:
            return self.fail(problem)
        values = self.__dict__
        outputs = self._outputs_checked = self._outputs_checked or self.real_outputs()
        before = [values[name] for name in outputs]
        try:
            self.step(current_time, step_size)
            total = sum(values[name] for name in outputs)
            if total - total != 0.0:  # NaN or inf somewhere (or an overflowing sum: then checked one by one)
                self.require_finite(outputs, what="output")
        except Exception as exc:  # noqa: BLE001 - every failure becomes an FMI status
            values.update(zip(outputs, before))  # the outputs of the last completed step, as the native glue
            return self.fail(f"t = {current_time:.6g} s: {exc}", STEP_FAILED)
        return True

    @abstractmethod
    def step(self, current_time: float, step_size: float) -> None:
        """Compute one communication step; raise on any problem (it becomes ``fmi2Discard``).

        ``current_time`` and ``step_size`` are those of :meth:`do_step`.
        """

    # ----------------------------------------------------------------------------------
    # FMU state (see the class docstring)

    def get_internal_state(self) -> dict[str, Any]:
        """The slave's state beyond its registered variables, as fresh JSON-type objects.

        Override in slaves that keep state in Python objects; the default has none.

        Returns
        -------
        dict
            JSON types only, not shared with the slave (a snapshot).
        """
        return {}

    def set_internal_state(self, internal: dict[str, Any]) -> None:
        """Restore :meth:`get_internal_state`'s output; called after the variables are set.

        Parameters
        ----------
        internal : dict
            As returned by :meth:`get_internal_state`.
        """

    def _get_fmu_state(self) -> dict[str, Any]:
        variables = {var.name: var.getter() for var in self.vars.values()}
        return {"schema": STATE_SCHEMA, "model": self.modelName, "variables": variables,
                "failure": self.failure, "fmi_state": self.fmi_state, "internal": self.get_internal_state()}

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
        fmi_state = state.get("fmi_state", STEP_COMPLETE if state["failure"] is None else STEP_FAILED)
        if fmi_state not in fmi_calls.STATES:
            raise ValueError(f"{self.modelName}: the FMU state's state {fmi_state!r} is not one of the calling "
                             "sequence's")
        self.failure = state["failure"]
        self._refusal_logged = False
        self.enter_state(fmi_state)
        self.set_internal_state(state["internal"])

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return json.dumps(state, separators=(",", ":"), allow_nan=True).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return json.loads(bytes(state).decode("utf-8"))
