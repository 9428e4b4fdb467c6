"""FMI slave ``Reference``: the trajectory generator with preview (thin wrapper of :mod:`fmus.runtime.reference`)."""

import math
from typing import Any

from fmus.runtime.reference import PREVIEW_STEPS, SinusoidalReference, preview_names
from fmus.runtime.slave_base import SlaveBase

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


class Reference(SlaveBase):
    """Sinusoidal XY reference; outputs r(t_k + L + j Ts), j = 0..3, with velocity and acceleration.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments.
    """

    description = "Sinusoidal TCP reference in the XY plane with a preview of the next 3 samples"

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
            self.add_real(name, "parameter", unit, text, getattr(defaults, name))
        self.add_real("preview_step", "parameter", "s", "time between preview samples", 0.01)
        self.add_real("preview_lead", "parameter", "s", "lead L of the preview: at t it publishes r(t + L + j "
                      "preview_step), for a receiver that acts L later (the loop delay; 0 under our Gauss-Seidel "
                      "master)", 0.0)
        self.reference = None

    def exit_initialization_mode(self) -> None:
        """Build the reference from the parameters and publish the preview at t = 0 (plus the lead)."""
        self._configure()
        self._publish(0.0)

    def _configure(self):
        self.reference = SinusoidalReference(**{n: getattr(self, n) for n, _, _ in _PARAMETERS})
        if not self.preview_step > 0:
            raise ValueError(f"preview_step must be positive, got {self.preview_step}")
        if not (math.isfinite(self.preview_lead) and self.preview_lead >= 0.0):
            raise ValueError(f"preview_lead = {self.preview_lead} must be a non-negative time [s]")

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

        Parameters
        ----------
        internal : dict
            ``{"initialised": bool}``, from :meth:`get_internal_state`.
        """
        self.reference = None
        if internal["initialised"]:
            self._configure()  # rebuilt from the restored parameters; outputs were restored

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
