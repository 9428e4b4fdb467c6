"""The stepping loop unpacks the named per-component records in the order they declare."""

from __future__ import annotations

import ast
import inspect

from orchestrator.stepping import stepper as stepping
from orchestrator.stepping.layout import ExtraOutputs, StepPlan


def _loop_targets() -> dict[str, list[str]]:
    """The names the loops of ``Stepper.advance`` unpack, by the name of what they iterate."""
    tree = ast.parse(inspect.getsource(stepping))
    found = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.For) and isinstance(node.target, ast.Tuple) and isinstance(node.iter, ast.Name):
            found[node.iter.id] = [elt.id for elt in node.target.elts]
    return found


def test_the_loop_locals_are_the_step_plan_fields():
    assert _loop_targets()["rows"] == list(StepPlan.LOOP_FIELDS)


def test_the_extra_outputs_locals_are_their_fields():
    renamed = {"bus_start": "extra_start", "bus_end": "extra_end"}  # the component's own stay bound
    assert _loop_targets()["extras"] == [renamed.get(name, name) for name in ExtraOutputs.LOOP_FIELDS]
