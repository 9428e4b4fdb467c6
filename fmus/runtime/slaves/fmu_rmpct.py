"""FMI slave ``RmpcT``: the paper's robust MPC for trajectory tracking."""

from fmus.runtime.fmi.tube_mpc_slave import TubeMpcSlave


class RmpcT(TubeMpcSlave):
    """Robust MPC for trajectory tracking (the paper): previewed, changing reference.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments.
    """

    description = ("RMPC-T: tube-based robust MPC for tracking with the previewed reference "
                   "(horizon N = 3 steps), feedback-linearised with the identified 5R model")
    uses_preview = True

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
