"""How many processes may draw figures at once: the usable cores, capped by ``RMPCT_FIGURE_WORKERS``.

Light on purpose (no matplotlib): a command asks before it forks the processes that draw
(:mod:`analysis.figures.render` for a run's report, :mod:`robot_cosim.campaigns.worst_drawer`
for a campaign's worst samples).
"""

from __future__ import annotations

import os

from ..errors import AnalysisError

__all__ = ["WORKERS_VARIABLE", "figure_processes"]

#: The environment variable that caps the processes drawing figures (``1``: the calling one only).
WORKERS_VARIABLE = "RMPCT_FIGURE_WORKERS"


def figure_processes(groups: int) -> int:
    """How many processes draw the figures: the usable cores, at most one per group.

    Parameters
    ----------
    groups : int
        The number of figure groups.

    Returns
    -------
    int
        At least 1; at most :data:`WORKERS_VARIABLE` when it is set.

    Raises
    ------
    AnalysisError
        If :data:`WORKERS_VARIABLE` is set to anything but a positive integer.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    cap = os.environ.get(WORKERS_VARIABLE, "").strip()
    if cap:
        if not cap.isdigit() or int(cap) < 1:
            raise AnalysisError(f"{WORKERS_VARIABLE} must be a positive integer, not {cap!r}")
        cores = min(cores, int(cap))
    return max(1, min(cores, groups))
