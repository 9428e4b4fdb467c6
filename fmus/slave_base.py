"""Common FMI plumbing of every slave: variables with units, input checks, error state.

pythonfmu 0.7 maps a Python exception to ``fmi2Fatal`` and a ``False`` return of
``do_step`` to ``fmi2Discard``; it offers no way to return ``fmi2Error``. The slaves
therefore never let an exception escape ``do_step``: a bad input or a failing computation
is logged with status *error*, the step returns ``fmi2Discard``, the outputs keep their last
valid values (never NaN) and every later step is refused the same way, since the instance
can no longer be trusted. Errors during initialisation (bad parameters) raise, so
``fmi2ExitInitializationMode`` fails with the message in the log.

Every FMU's slave class must define its own ``__init__`` (even one that only calls
``super().__init__``): pythonfmu 0.7's loader releases the slave module once too often when
the class inherits its constructor, and the next instance created in the same process then
meets a freed module (a crash or "bad argument to internal function"). The builder refuses
such a class.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Iterable, Optional

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
}


class SlaveBase(Fmi2Slave):
    """Base class of the project's slaves.

    Subclasses declare variables with :meth:`add_real` / :meth:`add_integer` (each with an
    SI unit and a description, which the builder writes into modelDescription.xml), build
    their model in :meth:`exit_initialization_mode` and implement :meth:`step`.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.variable_units: dict[str, str] = {}
        self.failure: Optional[str] = None

    def add_real(self, name: str, causality: str, unit: str, description: str,
                 start: float = 0.0) -> None:
        """Declare a Real variable (attribute ``name``) with its unit and description."""
        setattr(self, name, float(start))
        variability = Fmi2Variability.fixed if causality == "parameter" else Fmi2Variability.continuous
        self.register_variable(Real(name, causality=_CAUSALITY[causality], description=description,
                                    variability=variability))
        self.variable_units[name] = unit

    def add_integer(self, name: str, causality: str, unit: str, description: str,
                    start: int = 0) -> None:
        """Declare an Integer variable (attribute ``name``) with its unit and description."""
        setattr(self, name, int(start))
        variability = Fmi2Variability.fixed if causality == "parameter" else Fmi2Variability.discrete
        self.register_variable(Integer(name, causality=_CAUSALITY[causality], description=description,
                                       variability=variability))
        self.variable_units[name] = unit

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
