"""The slave all tube MPC FMUs share (RmpcT, RmpcTDC, Rmpc): the MPC step and its diagnostics.

The interface, the sample clock, the delay prediction and the controlled stop are the
controllers' common :class:`~fmus.runtime.fmi.controller_slave.ControllerSlave`; this module adds
the MPC (:class:`~fmus.runtime.control.tube_mpc.TubeMpcController` on the design for the
loop delay) and its diagnostic outputs.
"""

from __future__ import annotations

from typing import Any

from ..control.tube_mpc import STATUS_FALLBACK_LQR, STATUS_FALLBACK_SHIFTED, STATUS_OPTIMAL, TubeMpcController
from ..design_data import ControllerDesign, compensated
from .controller_slave import ControllerSlave

_MPC_OUTPUTS = (
    ("xbar_x", "m", "nominal initial state x*(0): x"), ("xbar_y", "m", "nominal initial state x*(0): y"),
    ("xbar_vx", "m/s", "nominal initial state x*(0): vx"), ("xbar_vy", "m/s", "nominal initial state x*(0): vy"),
    ("ubar_x", "m/s2", "nominal input u*(0): x"), ("ubar_y", "m/s2", "nominal input u*(0): y"),
    ("theta_x", "m", "artificial reference theta*(0): x"), ("theta_y", "m", "artificial reference theta*(0): y"),
    ("qp_cost", "1", "optimal value of the MPC cost (NaN-free: 0 on fallback)"),
    ("solve_time", "s", "wall time of the QP solver call"),
)


class TubeMpcSlave(ControllerSlave):
    """Common slave of RmpcT (``uses_preview = True``), Rmpc (``False``) and RmpcTDC.

    RmpcTDC (``compensated = True``) runs the disturbance-compensated RMPC-T on the design's
    ``compensated`` entry and publishes its disturbance estimate as ``dhat_x``, ``dhat_y``.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments, as for :class:`ControllerSlave`.
    """

    uses_preview = True
    compensated = False

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        if self.compensated:
            compensated(self.design)  # the file must have the variant's entry: fail at instantiation
        for name, unit, text in _MPC_OUTPUTS:
            self.add_real(name, "output", unit, text)
        if self.compensated:
            self.add_real("dhat_x", "output", "m/s2", "disturbance estimate d (clipped to the design's bound), x")
            self.add_real("dhat_y", "output", "m/s2", "disturbance estimate d (clipped to the design's bound), y")
        self.add_integer("qp_status", "output", "1",
                         f"{STATUS_OPTIMAL}: QP solved; {STATUS_FALLBACK_SHIFTED}: infeasible/failed, shifted "
                         f"previous plan used; {STATUS_FALLBACK_LQR}: no plan yet, LQR used")
        self.add_integer("qp_iterations", "output", "1", "active-set iterations of the QP solver")
        self.add_integer("infeasible_steps", "output", "1", "steps on which the QP failed and a fallback was used")
        if self.uses_preview:
            self.add_integer("feedforward", "parameter", "1",
                             "1: previewed velocity/acceleration as stage targets; 0: steady-state targets only", 1)

    def control_design(self) -> ControllerDesign:
        """The design for the loop delay; its compensated view for RmpcTDC."""
        return compensated(self.loop_design) if self.compensated else self.loop_design

    def build_controller(self) -> None:
        """Build the MPC from the parameters."""
        self.controller = TubeMpcController(self.control_design(), preview=self.uses_preview,
                                            feedforward=bool(getattr(self, "feedforward", 0)))

    def controller_state(self) -> dict[str, Any]:
        """The MPC's dynamic state (previous plan, DAQP working set, fallback count)."""
        return self.controller.get_state()

    def restore_controller(self, state: dict[str, Any]) -> None:
        """Rebuild the MPC if its variant changed and put its dynamic state back."""
        feedforward = bool(getattr(self, "feedforward", 0)) and self.uses_preview
        if (self.controller is None or self.controller.feedforward != feedforward
                or self.controller.design is not self.control_design()):
            self.controller = TubeMpcController(self.control_design(), preview=self.uses_preview,
                                                feedforward=feedforward)
        self.controller.set_state(state)

    def control_step(self, apply_time: float, x: tuple[float, float, float, float], started: float) -> None:
        """One MPC step on the state at the application instant: solve, publish torques and diagnostics.

        Parameters
        ----------
        apply_time : float
            The application instant [s] (the preview's and the stop's time; the log's).
        x : (float, float, float, float)
            The (predicted) state.
        started : float
            ``time.perf_counter()`` at the start of the step.
        """
        result = self.controller.make_step(x, self.reference_preview(apply_time, x))
        self.xbar_x, self.xbar_y, self.xbar_vx, self.xbar_vy = result.x_bar0
        self.ubar_x, self.ubar_y = result.u_bar0
        self.theta_x, self.theta_y = result.theta0
        solved = result.status == STATUS_OPTIMAL
        self.qp_cost = result.cost if solved else 0.0
        self.solve_time = result.solve_time
        self.qp_status, self.qp_iterations = result.status, result.iterations
        if self.compensated:
            self.dhat_x, self.dhat_y = result.disturbance
        if not solved:
            self.infeasible_steps += 1
            self.log(f"t = {apply_time:.6g} s: QP failed (DAQP exit flag {result.solver_exitflag}); "
                     f"fallback {result.status} used")
        self.apply_torque(x, result.u[0], result.u[1], started)
