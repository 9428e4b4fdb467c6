"""FMI slave ``RmpcTDC``: the disturbance-compensated RMPC-T (beyond the paper)."""

from fmus.runtime.fmi.tube_mpc_slave import TubeMpcSlave


class RmpcTDC(TubeMpcSlave):
    """RMPC-T with a terminal gain of its own and a bounded disturbance estimate.

    Its tube, tightened sets and terminal set are the design's ``compensated`` entry
    (:mod:`fmus.design.pipeline.compensated`): u = ū + K(x̂ − x̄) − d̂ with d̂ the previous step's
    realised disturbance as an input, clipped to the bound D̄ the tube was built for.

    Parameters
    ----------
    **kwargs
        pythonfmu's slave arguments.
    """

    description = ("RMPC-T with disturbance compensation: tube MPC for tracking with the previewed reference, "
                   "terminal set built for its own gain, bounded estimate of the last disturbance subtracted, "
                   "feedback-linearised with the identified 5R model")
    uses_preview = True
    compensated = True

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
