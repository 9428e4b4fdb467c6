"""FMI slave ``RmpcT``: the paper's robust MPC for trajectory tracking."""

from fmus.runtime.controller_slave import TubeMpcSlave


class RmpcT(TubeMpcSlave):
    """Robust MPC for trajectory tracking (the paper): previewed, changing reference."""

    description = ("RMPC-T: tube-based robust MPC for tracking with the previewed reference "
                   "(h = 3), feedback-linearised with the identified 5R model")
    uses_preview = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
