"""FMI slave ``Plant5R``: the real 5R robot (thin wrapper of :mod:`fmus.runtime.plant`).

The real robot's parameters start at the embedded ``design.json``'s ``real`` set (the robot
the design was made for: Table 1 by default, ``[robot.real]`` of a design configuration
otherwise); a scenario may still set each of them.
"""

import os
from typing import Any

from fmus.runtime.design_data import DesignFileError, load_design
from fmus.runtime.fmi.slave_base import SlaveBase
from fmus.runtime.plant import RobotPlant
from fmus.runtime.robot import PARAMETER_INFO, REAL, RobotParameters
from fmus.runtime.start_values import REST_POSE

_OUTPUTS = (
    ("q1", "rad", "actuated angle of joint 1 (encoder 1)"),
    ("q2", "rad", "actuated angle of joint 2 (encoder 2)"),
    ("dq1", "rad/s", "angular rate of joint 1"),
    ("dq2", "rad/s", "angular rate of joint 2"),
    ("x", "m", "true TCP x position (for analysis only)"),
    ("y", "m", "true TCP y position (for analysis only)"),
    ("vx", "m/s", "true TCP x velocity (for analysis only)"),
    ("vy", "m/s", "true TCP y velocity (for analysis only)"),
)


class Plant5R(SlaveBase):
    """The real 5R parallel robot: task-space dynamics integrated by RK4, torque held per step.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments; the real robot's parameters default to the embedded
        ``design.json``'s ``real`` set. Without a readable ``design.json`` the instance is
        created with Table 1's values and fails its initialisation with the reason
        (:attr:`design_problem`, one line logged with status error).
    """

    description = ("5R parallel robot with the real parameters of its design (default: Table 1); task-space "
                   "dynamics tau = D(c) c'' + H(c, c') (c = (x, y), the TCP position) integrated by RK4 with the "
                   "torque held over each step")

    #: The outputs are the state at the communication point: no direct feedthrough of the torques.
    independent_outputs = tuple(name for name, _, _ in _OUTPUTS)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        try:
            real = load_design(os.path.join(self.resources or ".", "design.json")).robot_parameters("real")
            self.design_problem: str | None = None
        except DesignFileError as exc:  # reported by the initialisation (FMI status error), not raised here
            real, self.design_problem = REAL, f"the embedded design: {exc}"
        self.add_real("tau1", "input", "N.m", "torque of actuated joint 1")
        self.add_real("tau2", "input", "N.m", "torque of actuated joint 2")
        for name, unit, text in _OUTPUTS:
            self.add_real(name, "output", unit, text)
        self.add_real("x0", "parameter", "m", "initial TCP x position (robot at rest)", REST_POSE[0])
        self.add_real("y0", "parameter", "m", "initial TCP y position (robot at rest)", REST_POSE[1])
        for name, value in real.as_dict().items():
            unit, text = PARAMETER_INFO[name]
            self.add_real(name, "parameter", unit, f"real robot: {text}", value)
        self.add_integer("substeps", "parameter", "1", "RK4 sub-steps per communication step", 1)
        self.plant = None

    def enter_initialization_mode(self) -> None:
        """Build the plant at the initial pose, so the outputs are valid during initialisation."""
        self._build()

    def exit_initialization_mode(self) -> None:
        """Build the plant from the final parameter values."""
        self._build()

    def _build(self) -> None:
        if self.design_problem is not None:
            raise ValueError(self.design_problem)
        self.require_finite(("x0", "y0"), what="parameter")
        params = RobotParameters.from_mapping({n: getattr(self, n) for n in REAL.as_dict()})
        self.plant = RobotPlant(params, self.x0, self.y0, substeps=self.substeps)
        self._publish()

    def _publish(self):
        self.x, self.y, self.vx, self.vy = self.plant.state
        self.q1, self.q2, self.dq1, self.dq2 = self.plant.joint_measurements()

    def get_internal_state(self) -> dict[str, Any]:
        """The integrated TCP state.

        Returns
        -------
        dict
            ``{"plant_state": [x, y, vx, vy]}``, ``None`` before initialisation.
        """
        return {"plant_state": None if self.plant is None else [float(v) for v in self.plant.state]}

    def set_internal_state(self, internal: dict[str, Any]) -> None:
        """Rebuild the plant from the restored parameters and put its integrated state back.

        Parameters
        ----------
        internal : dict
            ``{"plant_state": [x, y, vx, vy] or None}``, from :meth:`get_internal_state`.
        """
        state = internal["plant_state"]
        if state is None:
            self.plant = None
            return
        # rebuilt from the restored parameters (cheap), so a fresh instance can take the state
        params = RobotParameters.from_mapping({n: getattr(self, n) for n in REAL.as_dict()})
        self.plant = RobotPlant(params, self.x0, self.y0, substeps=self.substeps)
        self.plant.state = tuple(float(v) for v in state)

    def step(self, current_time: float, step_size: float) -> None:
        """Integrate one communication step with the input torques held.

        Parameters
        ----------
        current_time : float
            Unused: the plant is time-invariant.
        step_size : float
            The interval integrated [s].
        """
        self.require_finite(("tau1", "tau2"))
        self.plant.step(self.tau1, self.tau2, step_size)
        self._publish()
