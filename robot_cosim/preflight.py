"""Checks made before a co-simulation starts: is the scenario's reference admissible.

The tube MPC can only promise its guarantees for a reference whose state stays in the
tightened set X̄, whose acceleration stays in Ū and whose positions are admissible steady
states ((x_s(θ), θ) ∈ Ω). :func:`check_reference` samples the reference of a scenario (the
component running ``Reference.fmu``, with the trajectory model of :mod:`fmus.runtime.reference`)
over the whole run and the last preview's reach (its lead and span) at the communication
step and raises :class:`InadmissibleReferenceError` naming the first violation.
"""

from __future__ import annotations

import math

import numpy as np

from fmus.runtime.control.design_data import ControllerDesign
from fmus.runtime.reference import PREVIEW_STEPS, SinusoidalReference

from .errors import RobotCosimError

REFERENCE_FMU = "Reference.fmu"


class InadmissibleReferenceError(RobotCosimError, ValueError):
    """The scenario's reference leaves the admissible set of the design."""


def reference_of(scenario) -> SinusoidalReference | None:
    """The reference trajectory of ``scenario`` (``None`` if it has no Reference component)."""
    for component in scenario.components.values():
        if component.fmu.name == REFERENCE_FMU:
            fields = SinusoidalReference.__dataclass_fields__
            unknown = [k for k in component.parameters if k not in fields and k not in ("preview_step", "preview_lead")]
            if unknown:
                raise InadmissibleReferenceError(f"component '{component.name}': unknown reference parameter(s) "
                                            f"{', '.join(unknown)}")
            values = {k: float(v) for k, v in component.parameters.items() if k in fields}
            try:
                return SinusoidalReference(**values)
            except ValueError as exc:
                raise InadmissibleReferenceError(f"component '{component.name}': {exc}") from None
    return None


def check_reference(scenario, design: ControllerDesign, tol: float = 1e-9) -> int:
    """Check that the scenario's reference stays in X̄, Ū and Ω's steady states.

    Parameters
    ----------
    scenario : Scenario
        Its component running ``Reference.fmu`` is sampled at every communication point.
    design : ControllerDesign
        Supplies X̄, Ū and Ω.
    tol : float
        Tolerance on every row.

    Returns
    -------
    int
        The number of samples checked (0 if the scenario has no reference component).

    Raises
    ------
    InadmissibleReferenceError
        Naming the first violation (time, set, value).
    """
    reference = reference_of(scenario)
    if reference is None:
        return 0
    step = scenario.step_size
    parameters = next(c.parameters for c in scenario.components.values() if c.fmu.name == REFERENCE_FMU)
    # the last preview point published: the stop time, plus the lead, plus the preview's span
    reach = float(parameters.get("preview_lead", 0.0)) + PREVIEW_STEPS * float(parameters.get("preview_step", 0.01))
    n = scenario.n_steps + math.ceil(reach / step - 1e-9)
    xbar, ubar, omega = design.sets["Xbar"], design.sets["Ubar"], design.sets["Omega"]
    for k in range(n + 1):
        t = scenario.start_time + k * step
        x, y, vx, vy, ax, ay = reference.sample(t)
        state = np.array([x, y, vx, vy])
        checks = (
            ("state (x, y, vx, vy)", state, xbar, "the tightened state set X̄"),
            ("acceleration (ax, ay)", np.array([ax, ay]), ubar, "the tightened input set Ū"),
            ("steady state at (x, y)", np.array([x, y, 0.0, 0.0, x, y]), omega,
             "the invariant set for tracking Ω (λ-contracted steady states)"),
        )
        for what, z, halfspaces, name in checks:
            excess = halfspaces.violation(z)
            if excess > tol:
                values = ", ".join(f"{v:.4g}" for v in (z[:4] if z.size == 6 else z))
                raise InadmissibleReferenceError(
                    f"the reference leaves the admissible set at t = {t:.3f} s: {what} = ({values}) "
                    f"violates {name} by {excess:.3g}; reduce its amplitude or frequency")
    return n + 1
