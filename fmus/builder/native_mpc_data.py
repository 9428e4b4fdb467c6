"""The condensed QP data a native MPC FMU embeds as its resource ``tube_mpc_qp.bin``.

The native RmpcT, Rmpc and RmpcTDC carry out the on-line step only; their QP matrices are
built here, at FMU build time, by the same code the pythonfmu FMUs run
(:class:`~fmus.runtime.control.condensed_qp.CondensedTubeMpc` on ``design.json``), for every
loop delay the design file has a design for and, for the previewed variants, with and
without the feedforward. ``fmus/native/tube_mpc_data.c`` reads the file.

Layout: the 32-byte magic :data:`MAGIC` (zero-padded), then little-endian float64 values
(counts as exact integers):

- the header ``1.0`` (a byte-order check), designs, ``nz``, ``n_preview``, horizon N,
  feedforward variants (2: with, then without; 1: RMPC), compensated (0 or 1);
- per design: loop delay, rows ``m`` of ``A_c``, rows of Φ; ``H`` (nz × nz), ``A_c``
  (m × nz), ``b_c`` (m), ``E`` (Φ rows × 4: the rows of ``b(x̂) = b_c − E x̂`` that depend
  on x̂), ``K`` (2 × 4), ``A`` (4 × 4), ``B`` (4 × 2); per variant ``G`` (nz × n_preview) and
  ``C`` (n_preview × n_preview); if compensated the disturbance estimate's map (2 × 10) and
  its bound D̄ (2). Matrices row by row.
"""

from __future__ import annotations

import numpy as np

from fmus.runtime.control.condensed_qp import CondensedTubeMpc
from fmus.runtime.control.disturbance import DisturbanceEstimate
from fmus.runtime.design_data import ControllerDesign, compensated

#: The file's first bytes (zero-padded to 32).
MAGIC = b"rmpct-5r.tube-mpc-qp/1"
#: The resource's file name.
RESOURCE_NAME = "tube_mpc_qp.bin"


def tube_mpc_qp_data(design: ControllerDesign, preview: bool, compensate: bool) -> bytes:
    """The resource of one MPC variant: its condensed QP for every designed loop delay.

    Parameters
    ----------
    design : ControllerDesign
        ``design.json`` as :func:`~fmus.runtime.design_data.load_design` reads it.
    preview : bool
        RMPC-T and RMPC-T+DC (True) or RMPC (False).
    compensate : bool
        The disturbance-compensated variant (its ``compensated`` entry and estimate).

    Returns
    -------
    bytes
        The file's contents (layout in the module docstring).
    """
    variants = (True, False) if preview else (False,)
    values: list[np.ndarray] = []
    first = None
    for delay in design.loop_delays:
        view = design.for_delay(delay)
        if compensate:
            view = compensated(view)
        qps = [CondensedTubeMpc(view, preview, feedforward) for feedforward in variants]
        qp = qps[0]
        phi_rows = view.sets["Phi"].H.shape[0]
        if first is None:
            first = qp
        values += [np.array([view.loop_delay, qp.A_c.shape[0], phi_rows]), qp.H, qp.A_c, qp.b_c,
                   qp.E_x_hat[:phi_rows], view.K, view.A, view.B]
        for each in qps:
            values += [each.G, each.C]
        if compensate:
            estimate = DisturbanceEstimate(view.A, view.B, view.disturbance_bound)
            values += [estimate.map, np.array(estimate.bound)]
    header = np.array([1.0, len(design.loop_delays), first.H.shape[0], first.G.shape[1], first.horizon,
                       len(variants), int(compensate)])
    body = np.concatenate([header, *(np.asarray(v, dtype=float).reshape(-1) for v in values)])
    return MAGIC.ljust(32, b"\0") + body.astype("<f8").tobytes()
