"""FMI slave ``Rmpc``: the baseline robust MPC for tracking (reference constant over the horizon)."""

from fmus.runtime.fmi.tube_mpc_slave import TubeMpcSlave


class Rmpc(TubeMpcSlave):
    """Robust MPC for tracking of Limon/Alvarado: one artificial reference, penalised against r(k).

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments.
    """

    description = ("RMPC: tube-based robust MPC for tracking with the reference held constant over "
                   "the horizon (N = 3 steps), feedback-linearised with the identified 5R model")
    uses_preview = False

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
