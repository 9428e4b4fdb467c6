"""Column names of a result CSV, in one place.

A result CSV (:func:`orchestrator.results.write_csv`) has a ``time`` column and one
``component.variable`` column per recorded signal. The component names are fixed by the
paper scenario: ``reference``, ``estimator``, ``controller`` and ``plant``. Every row
belongs to the same communication point t_k; the controller's own samples and instants
are read by :mod:`analysis.samples`.
"""

from __future__ import annotations

from fmus.runtime.control.tube_mpc import STATUS_OPTIMAL
from fmus.runtime.reference import PREVIEW_QUANTITIES, PREVIEW_STEPS


def columns(component: str, variables: tuple[str, ...]) -> tuple[str, ...]:
    """The columns ``component.variable`` of ``variables``, in their order.

    Parameters
    ----------
    component : str
        The component name in the scenario.
    variables : tuple of str
        FMU variable names.

    Returns
    -------
    tuple of str
    """
    return tuple(f"{component}.{v}" for v in variables)


def reference(quantity: str, j: int = 0) -> str:
    """Column of the reference preview: ``reference.{quantity}_ref_{j}``.

    Parameters
    ----------
    quantity : str
        One of :data:`PREVIEW_QUANTITIES`.
    j : int
        Preview step; ``j = 0`` is r(t_k).

    Returns
    -------
    str
        The column name.
    """
    if quantity not in PREVIEW_QUANTITIES or not 0 <= j <= PREVIEW_STEPS:
        raise ValueError(f"no reference column for quantity {quantity!r}, step {j}")
    return f"reference.{quantity}_ref_{j}"


# Reference at t_k + lead (j = 0), and the time it is for (t_k + lead; t_k without a lead).
REF_X = reference("x")
REF_Y = reference("y")
REF_POSITION = (REF_X, REF_Y)
PREVIEW_TIME = "reference.preview_time"

# Estimated TCP state x̂ (TcpEstimator, identified geometry).
EST_STATE = EST_X, EST_Y, EST_VX, EST_VY = columns("estimator", ("x_hat", "y_hat", "vx_hat", "vy_hat"))
EST_POSITION = (EST_X, EST_Y)

# Controller outputs shared by every controller.
TAU1 = "controller.tau1"
TAU2 = "controller.tau2"
TAUS = (TAU1, TAU2)
U_X = "controller.u_x"
U_Y = "controller.u_y"
SATURATION_COUNT = "controller.saturation_count"  # running count of clipped steps
COMPUTE_TIME = "controller.compute_time"  # [s] wall time of the step's control computation
# The controller's samples (analysis.samples): the state it acted on, their count and instants.
PRED_STATE = columns("controller", ("x_pred", "y_pred", "vx_pred", "vy_pred"))
SAMPLE_COUNT = "controller.sample_count"
APPLICATION_TIME = "controller.application_time"  # [s] sample instant + actuation delay
LOOP_DELAY = "controller.loop_delay"  # [s] measurement + actuation delay the controller compensates

# The controlled stop on a sensor fault (every controller).
STOPPING = "controller.stopping"  # fmus.runtime.control.stop.STOP_*: 0 tracking, 1 braking, 2 holding
STOP_TIME = "controller.stop_time"  # [s] start of the stop, -1 none

# The estimator's fault status (TcpEstimator; analysis.faults).
FAULT_CODE = "estimator.fault_code"  # fmus.runtime.monitor.FAULT_* codes
FAULT_JOINT = "estimator.fault_joint_detected"
FAULT_TIME = "estimator.fault_time"  # [s] detection, -1 none
FAULT_ANGLE_BOUND = "estimator.fault_angle_bound"  # [rad]
FAULT_INJECTED_TIME = "estimator.fault_injected_time"  # [s] first act of an injected fault, -1 none

# MPC-only controller outputs (RmpcT, RmpcTDC, Rmpc).
XBAR_STATE = XBAR_X, XBAR_Y, XBAR_VX, XBAR_VY = columns("controller", ("xbar_x", "xbar_y", "xbar_vx", "xbar_vy"))
UBAR = UBAR_X, UBAR_Y = columns("controller", ("ubar_x", "ubar_y"))
THETA_X = "controller.theta_x"
THETA_Y = "controller.theta_y"
QP_COST = "controller.qp_cost"
SOLVE_TIME = "controller.solve_time"  # [s] wall time of the QP solver call
QP_STATUS = "controller.qp_status"  # QP_SOLVED, or a negative fallback code
QP_ITERATIONS = "controller.qp_iterations"
INFEASIBLE_STEPS = "controller.infeasible_steps"  # running count
#: ``qp_status`` of a step whose QP was solved (the controllers' own code).
QP_SOLVED = STATUS_OPTIMAL

# The disturbance-compensated RMPC-T's estimate d (RmpcTDC only).
DHAT = DHAT_X, DHAT_Y = columns("controller", ("dhat_x", "dhat_y"))

# Plant: actuated joints and the TRUE TCP state (analysis only).
Q1 = "plant.q1"
Q2 = "plant.q2"
DQ1 = "plant.dq1"
DQ2 = "plant.dq2"
TRUE_STATE = TRUE_X, TRUE_Y, TRUE_VX, TRUE_VY = columns("plant", ("x", "y", "vx", "vy"))
TRUE_POSITION = (TRUE_X, TRUE_Y)

#: Columns every result must have for :func:`analysis.metrics.summarise_run`.
REQUIRED = (REF_X, REF_Y, *TRUE_STATE, *TAUS)

#: Known controller folder names of a run directory, in report order, and their labels.
CONTROLLERS = ("rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc")
LABELS = {"rmpct": "RMPC-T", "rmpc": "RMPC", "ctc": "CTC", "ctc-nff": "CTC w/o ff", "rmpct-dc": "RMPC-T+DC"}
#: The controller the others are compared against.
REFERENCE_CONTROLLER = "rmpct"


def label(controller: str) -> str:
    """Display name of a controller folder name (``rmpct`` → ``RMPC-T``; others unchanged)."""
    return LABELS.get(controller, controller)


def is_mpc(result_names: object) -> bool:
    """True if a result (anything supporting ``in``) has the MPC diagnostics columns."""
    return QP_STATUS in result_names and XBAR_X in result_names  # type: ignore[operator]


def is_compensated(result_names: object) -> bool:
    """True if a result (anything supporting ``in``) is a run of the disturbance-compensated RMPC-T."""
    return DHAT_X in result_names  # type: ignore[operator]
