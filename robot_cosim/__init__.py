"""The 5R robot co-simulation application: the command line, the Python API and the robot-specific tooling.

It sits on top of the project's packages and ties them together:

- :mod:`fmus` builds the FMUs and the design they embed;
- :mod:`orchestrator` (generic) co-simulates the scenarios, exports SSPs, runs campaigns;
- :mod:`analysis` turns result files into metrics, figures and reports.

The Python API (:mod:`.api`, docs/api.md) is re-exported here: :func:`run`, :func:`load`,
:func:`run_system`, :func:`scenario_from_table`, :class:`Study`, :class:`VariantRun`, and
its errors (:mod:`.errors`): :data:`ERRORS`, the four packages' bases.

Here too: :mod:`.cli` (``python -m orchestrator``), :mod:`.system` (the robot system's
scenarios, build step and design), :mod:`.designs` (which design a command runs with),
:mod:`.tables` (a scenario's own trajectory), :mod:`.commands` (run, export, sweep, bench,
tune-ctc), :mod:`.preflight` (is a reference admissible for the design?), :mod:`.campaigns`
(the robot side of ``sweep``: perturbations, per-sample metrics, sensor faults, outputs),
:mod:`.bench` (the benchmark), :mod:`.ctc_tuning`, :mod:`.progress`, and
the shipped scenarios in ``scenarios/``. Every error derives from
:class:`.errors.RobotCosimError`.
"""

from typing import Any

_API = ("Study", "VariantRun", "load", "run", "run_system", "scenario_from_table")
_ERRORS = ("ERRORS", "AnalysisError", "FmusError", "OrchestratorError", "RobotCosimError")
__all__ = [*_API, *_ERRORS]


def __getattr__(name: str) -> Any:
    """The API's names, imported on first use (the command line does not pay for them)."""
    if name in _API:
        from . import api

        return getattr(api, name)
    if name in _ERRORS:
        from . import errors

        return getattr(errors, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
