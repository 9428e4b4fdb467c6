"""The connection table of a system, for a person wiring its FMUs in another tool.

:func:`connection_table` lists every connection of a scenario (an SSP read back, or a TOML
scenario) as a Markdown table: the output, the input it feeds, the unit and what the input
is (from the FMUs' model descriptions), and the input's start value; ``export`` writes it
beside the archives (``connections.md``) and docs/other-tools.md shows the shipped one.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..scenario import Scenario, checked_model_descriptions, expand_connections

__all__ = ["connection_table"]


def connection_table(scenario: Scenario, model_descriptions: Mapping[str, Any] | None = None) -> str:
    """Every connection of ``scenario`` as a Markdown table, in the scenario's connection order.

    Parameters
    ----------
    scenario : Scenario
        The system (a variant applied, if any).
    model_descriptions : mapping, optional
        Component -> fmpy ModelDescription (read from the FMUs without).

    Returns
    -------
    str
        The table: ``| from | to | unit | start | the input |`` (component.variable, with the
        component's FMU model), one row per connected input, and a final newline.

    Raises
    ------
    ScenarioError
        If the scenario does not fit its FMUs.
    """
    mds = model_descriptions if model_descriptions is not None else checked_model_descriptions(scenario)
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in mds.items()}
    lines = ["| from (output) | to (input) | unit | start | the input |", "|---|---|---|---|---|"]
    for src, out, dst, inp in expand_connections(scenario, mds):
        var = variables[dst][inp]
        unit = getattr(var, "unit", None) or ("1" if var.type != "Real" else "")
        lines.append(f"| `{src}.{out}` ({mds[src].modelName}) | `{dst}.{inp}` ({mds[dst].modelName}) | {unit} "
                     f"| {var.start} | {var.description or ''} |")
    return "\n".join(lines) + "\n"
