"""FMI slave ``TcpEstimator``: TCP state from the encoders (thin wrapper of :mod:`fmus.estimator`)."""

from fmus.estimator import TcpStateEstimator
from fmus.robot import GEOMETRY_NAMES, IDENTIFIED, PARAMETER_INFO
from fmus.slave_base import SlaveBase

_INPUTS = (("q1", "rad", "measured angle of joint 1"), ("q2", "rad", "measured angle of joint 2"),
           ("dq1", "rad/s", "measured rate of joint 1"), ("dq2", "rad/s", "measured rate of joint 2"))
_OUTPUTS = (("x_hat", "m", "estimated TCP x position"), ("y_hat", "m", "estimated TCP y position"),
            ("vx_hat", "m/s", "estimated TCP x velocity"), ("vy_hat", "m/s", "estimated TCP y velocity"))


class TcpEstimator(SlaveBase):
    """Forward kinematics and Jacobian with the identified geometry; optional encoder quantisation."""

    description = ("TCP position and velocity estimated from the actuated joints by forward "
                   "kinematics and the Jacobian of the identified geometry")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, unit, text in _INPUTS:
            self.add_real(name, "input", unit, text)
        for name, unit, text in _OUTPUTS:
            self.add_real(name, "output", unit, text)
        for name in GEOMETRY_NAMES:
            unit, text = PARAMETER_INFO[name]
            self.add_real(name, "parameter", unit, f"identified geometry: {text}", getattr(IDENTIFIED, name))
        self.add_integer("counts_per_revolution", "parameter", "1",
                         "encoder resolution in counts per revolution (0: ideal, no quantisation)", 0)
        self.estimator = None

    def exit_initialization_mode(self):
        self.require_finite(GEOMETRY_NAMES, what="parameter")
        geometry = IDENTIFIED.with_values(**{n: getattr(self, n) for n in GEOMETRY_NAMES})
        self.estimator = TcpStateEstimator(geometry, self.counts_per_revolution)

    def step(self, current_time, step_size):
        self.require_finite(("q1", "q2", "dq1", "dq2"))
        self.x_hat, self.y_hat, self.vx_hat, self.vy_hat = self.estimator.estimate(
            self.q1, self.q2, self.dq1, self.dq2)
