"""The a-priori check of the design envelope: W and V of perturbed plants against the design's own.

:func:`a_priori_envelope` (slow: one W sampling of the design per plant) re-runs the design's
sampling of the disturbance and estimation-error sets for perturbed robots
(``docs/campaign.md``); :mod:`robot_cosim.campaigns.samples` re-exports it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

__all__ = ["a_priori_envelope"]


def a_priori_envelope(real_overrides: Sequence[Mapping[str, float]],
                      config_path: str | os.PathLike | None = None) -> list[dict[str, list[float]]]:
    """W and V of the design's own sampling relative to the nominal design's, per perturbed plant.

    The sampling is :mod:`fmus.design.robot_sets`' (about 3 s per plant). A ratio above 1: the
    perturbed plant can produce, somewhere in X × U, a disturbance the design did not plan
    for. (:func:`analysis.guarantees.guarantee_checks` checks the disturbances a run actually meets, which is what
    the tube's invariance needs.)

    Parameters
    ----------
    real_overrides : sequence of mapping
        Parameter values of the real robot, one mapping per plant.
    config_path : path-like, optional
        A design configuration overlaid on the defaults.

    Returns
    -------
    list of dict
        One ``{"W_ratio": [x, y, vx, vy], "V_ratio": [...]}`` per override: the sampled
        max |w_i| over X × U / W_i (W with the design's margin) and V_i(perturbed) / V_i.
    """
    from fmus.design.config import load_design_config
    from fmus.design.robot_sets import disturbance_set, estimation_error_set, input_set

    base = load_design_config(config_path)
    U = input_set(base).U  # U depends on the identified model only
    W0, V0 = disturbance_set(base, U).half_widths, estimation_error_set(base).half_widths
    out = []
    for overrides in real_overrides:
        config = load_design_config(config_path, {"robot": {"real": dict(overrides)}})
        out.append({"W_ratio": (disturbance_set(config, U).raw_max / W0).tolist(),
                    "V_ratio": (estimation_error_set(config).half_widths / V0).tolist()})
    return out
