"""FMI slave ``Reference``: the trajectory generator with preview (thin wrapper of :mod:`fmus.runtime.reference`).

With the resource ``reference_table.csv`` the trajectory is that table
(:mod:`fmus.runtime.reference_table`) and the sinusoid's parameters are ignored.
"""

import math
import os
from typing import Any

from fmus.runtime.fmi.slave_base import SlaveBase
from fmus.runtime.reference import (
    MAX_FREQUENCY,
    MAX_LENGTH,
    MIN_RAMP,
    PREVIEW_STEPS,
    SinusoidalReference,
    preview_names,
)
from fmus.runtime.reference_table import REFERENCE_TABLE_RESOURCE, TableReference, read_reference_table
from fmus.runtime.sampling import beyond_time_bound
from fmus.runtime.start_values import DEFAULT_PREVIEW_STEP

_UNITS = {"x": "m", "y": "m", "vx": "m/s", "vy": "m/s", "ax": "m/s2", "ay": "m/s2"}
_TEXT = {"x": "x position", "y": "y position", "vx": "x velocity", "vy": "y velocity",
         "ax": "x acceleration", "ay": "y acceleration"}
_PARAMETERS = (
    ("center_x", "m", "centre of the x sinusoid"), ("center_y", "m", "centre of the y sinusoid"),
    ("amplitude_x", "m", "amplitude of the x sinusoid"), ("amplitude_y", "m", "amplitude of the y sinusoid"),
    ("frequency_x", "Hz", "frequency of the x sinusoid"), ("frequency_y", "Hz", "frequency of the y sinusoid"),
    ("phase_x", "rad", "phase of the x sinusoid"), ("phase_y", "rad", "phase of the y sinusoid"),
    ("ramp_time", "s", "duration of the smooth start-up envelope (0: none)"),
)
_IGNORED = f" (ignored with a table: the resource {REFERENCE_TABLE_RESOURCE})"
#: The sinusoid's bounds (name, largest magnitude, unit): with them and a ramp of 0 or at least
#: ``MIN_RAMP`` r, r' and r'' stay finite (at most ~4e10 m/s2) at any time within the time bound.
_BOUNDS = (("center_x", MAX_LENGTH, "m"), ("center_y", MAX_LENGTH, "m"), ("amplitude_x", MAX_LENGTH, "m"),
           ("amplitude_y", MAX_LENGTH, "m"), ("frequency_x", MAX_FREQUENCY, "Hz"), ("frequency_y", MAX_FREQUENCY, "Hz"))
#: The preview's, the sinusoid's bounds' and the restored trajectory's checks' messages, ``str.format``
#: templates shared by every kind of FMU (the native ``REFERENCE_MESSAGE_<NAME>`` are generated from
#: them and from the sinusoid module's ``MESSAGES`` by the builder's ``native_data``).
MESSAGES = {
    "preview_step": "preview_step must be positive, got {step}",
    "preview_lead": "preview_lead = {lead} must be a non-negative time [s]",
    "out_of_range": "{name} = {value:g} {unit} is out of range: give |{name}| <= {bound:g} {unit}",
    "ramp_range": "ramp_time = {ramp_time:g} s is out of range: give 0 (no ramp) or at least {min_ramp:g} s",
    "table_rows": "table_rows = {table_rows} (restored) but this FMU's trajectory has {rows} table rows: the FMU "
                  "state is of another Reference",
}


class Reference(SlaveBase):
    """XY reference; outputs r(t_k + L + j Ts), j = 0..3, with velocity and acceleration.

    The sinusoid of the parameters, or the table of the resource ``reference_table.csv``
    when the FMU has one (read at instantiation; a bad one fails the initialisation).

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments.
    """

    description = ("TCP reference in the XY plane with a preview of the next 3 samples: a sinusoid, or the table "
                   f"of the resource {REFERENCE_TABLE_RESOURCE} if the FMU has one (then the sinusoid's parameters "
                   "are ignored)")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.names = preview_names()
        for name in self.names:
            quantity, _, j = name.rsplit("_", 2)
            self.add_real(name, "output", _UNITS[quantity],
                          f"reference TCP {_TEXT[quantity]} at t + {j} preview steps")
        self.add_real("preview_time", "output", "s", "time the preview's first point is for: t + preview_lead")
        defaults = SinusoidalReference()
        for name, unit, text in _PARAMETERS:
            self.add_real(name, "parameter", unit, text + _IGNORED, getattr(defaults, name))
        self.add_real("preview_step", "parameter", "s", "time between preview samples", DEFAULT_PREVIEW_STEP)
        self.add_real("preview_lead", "parameter", "s", "lead L of the preview: at t it publishes r(t + L + j "
                      "preview_step), for a receiver that acts L later (the loop delay; 0 under our Gauss-Seidel "
                      "master)", 0.0)
        self.add_integer("table_rows", "output", "1", f"rows of the trajectory table {REFERENCE_TABLE_RESOURCE} "
                         "(0: the sinusoid of the parameters); published at initialisation")
        self.reference = None
        self._table, self._table_error = None, None
        path = os.path.join(self.resources, REFERENCE_TABLE_RESOURCE) if self.resources else None
        if path is not None and os.path.exists(path):
            try:
                self._table = TableReference(read_reference_table(path))
            except Exception as exc:  # noqa: BLE001 - reported at initialisation, never raised into pythonfmu
                self._table_error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__

    def enter_initialization_mode(self) -> None:
        """Fail on a bad table; publish ``table_rows``."""
        if self._table_error is not None:
            raise ValueError(self._table_error)
        self.table_rows = self._table.rows if self._table is not None else 0

    def exit_initialization_mode(self) -> None:
        """Build the reference from the parameters and publish the preview at t = 0 (plus the lead)."""
        self._configure()
        self._publish(0.0)

    def _configure(self):
        if self._table_error is not None:
            raise ValueError(self._table_error)
        rows = self._table.rows if self._table is not None else 0
        if self.table_rows != rows:
            raise ValueError(MESSAGES["table_rows"].format(table_rows=self.table_rows, rows=rows))
        if self._table is not None:
            self.reference = self._table
        else:
            self.reference = SinusoidalReference(**{n: getattr(self, n) for n, _, _ in _PARAMETERS})
        if not self.preview_step > 0:
            raise ValueError(MESSAGES["preview_step"].format(step=self.preview_step))
        if not (math.isfinite(self.preview_lead) and self.preview_lead >= 0.0):
            raise ValueError(MESSAGES["preview_lead"].format(lead=self.preview_lead))
        sinusoid = self._table is None
        for name, bound, unit in _BOUNDS if sinusoid else ():
            if abs(getattr(self, name)) > bound:
                raise ValueError(MESSAGES["out_of_range"].format(name=name, value=getattr(self, name), unit=unit,
                                                                 bound=bound))
        if sinusoid and 0.0 < self.ramp_time < MIN_RAMP:
            raise ValueError(MESSAGES["ramp_range"].format(ramp_time=self.ramp_time, min_ramp=MIN_RAMP))
        for name, value in (("ramp_time", self.ramp_time if sinusoid else 0.0), ("preview_step", self.preview_step),
                            ("preview_lead", self.preview_lead)):
            if beyond_time_bound(name, value):
                raise ValueError(beyond_time_bound(name, value))

    def get_internal_state(self) -> dict[str, Any]:
        """Stateless between steps (the preview is a function of time): only whether it was built.

        Returns
        -------
        dict
            ``{"initialised": bool}``.
        """
        return {"initialised": self.reference is not None}

    def set_internal_state(self, internal: dict[str, Any]) -> None:
        """Rebuild the reference from the restored parameters if it had been built.

        A state it cannot be rebuilt from (bad parameters, or a state of a Reference with
        another trajectory: ``table_rows`` differs) fails the instance; nothing is raised.

        Parameters
        ----------
        internal : dict
            ``{"initialised": bool}``, from :meth:`get_internal_state`.
        """
        self.reference = None
        if internal["initialised"]:
            try:  # rebuilt from the restored parameters; outputs were restored
                self._configure()
            except ValueError as exc:  # a state of another Reference: fails the instance, raises nothing
                self.fail(f"set_fmu_state: {exc}")

    def _publish(self, t):
        t = self.preview_time = t + self.preview_lead
        self.__dict__.update(zip(self.names, self.reference.preview(t, self.preview_step, PREVIEW_STEPS)))

    def step(self, current_time: float, step_size: float) -> None:
        """Publish the preview for the start of the step, ``current_time`` (plus the lead).

        Parameters
        ----------
        current_time : float
            The time whose preview is published [s].
        step_size : float
            Unused: the preview's spacing is the parameter ``preview_step``.
        """
        self._publish(current_time)
