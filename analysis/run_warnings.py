"""What a run's reader must not miss: failed hypotheses of the guarantees and unchecked references.

:func:`run_warnings` reads the summaries of a run (:func:`analysis.metrics.summarise_run`)
and returns one line per variant whose MPC guarantee's hypotheses failed along the run
(shift steps outside Φ, realised disturbances w outside W, estimation errors x − x̂ outside
V) or whose reference the preflight warned of or could not check
(``settings.reference_check``, :mod:`robot_cosim.preflight`). ``python -m orchestrator run``
prints each as a ``warning:`` line, and the report opens with them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from . import signals as sig

__all__ = ["run_warnings"]


def _hypothesis_warning(summary: Mapping[str, Any]) -> str | None:
    if not summary.get("mpc"):
        return None
    hypotheses = summary.get("hypotheses") or {}
    samples = hypotheses.get("control_samples")
    parts = []
    shift = summary.get("shift_step_failures")
    if shift:
        parts.append(f"{shift} of {samples if samples is not None else '?'} shift steps outside Φ "
                     f"(largest gauge {summary.get('shift_step_gauge_max') or float('nan'):.3g})")
    if hypotheses.get("w_outside_W"):
        parts.append(f"{hypotheses['w_outside_W']} realised disturbance(s) w outside W (largest gauge "
                     f"{hypotheses.get('w_gauge_max') or float('nan'):.3g})")
    if hypotheses.get("v_outside_V"):
        parts.append(f"{hypotheses['v_outside_V']} estimation error(s) x − x̂ outside V (largest gauge "
                     f"{hypotheses.get('v_gauge_max') or float('nan'):.3g})")
    if not parts:
        return None
    return ("the guarantee's hypotheses failed along the run: " + "; ".join(parts)
            + " — its guarantees do not hold for this run (is the plant the one the design was made for?)")


def run_warnings(summaries: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """One line per problem a reader of the run must see, each naming its controller.

    Parameters
    ----------
    summaries : mapping of str to dict
        Controller name → summary.

    Returns
    -------
    list of str
        One line per problem, naming its controller (``"<label>: <what>"``; the preflight's
        own messages name their variant), in the summaries' order; empty when every
        hypothesis held and every reference was checked and admitted.
    """
    lines = []
    for name, summary in summaries.items():
        label = sig.label(name)
        check = (summary.get("settings") or {}).get("reference_check") or {}
        if check.get("status") in ("warning", "unchecked") and check.get("message"):
            lines.append(check["message"])  # it names its variant
        text = _hypothesis_warning(summary)
        if text:
            lines.append(f"{label}: {text}")
    return lines
