"""The 5R robot co-simulation application: the command line and the robot-specific tooling.

It sits on top of the project's packages and ties them together:

- :mod:`fmus` builds the FMUs and the design they embed;
- :mod:`orchestrator` (generic) co-simulates the scenarios, exports SSPs, runs campaigns;
- :mod:`analysis` turns result files into metrics, figures and reports.

Here: :mod:`.cli` (``python -m orchestrator``), :mod:`.system` (the robot system's
scenarios, build step and design), :mod:`.commands` (run, export, sweep, bench, tune-ctc),
:mod:`.preflight` (is a reference admissible for the design?), :mod:`.campaign` (the
robot's perturbations and per-sample metrics), :mod:`.benchmark` (with :mod:`.bench_report`
and :mod:`.bench_sweep`), :mod:`.ctc_tuning`, :mod:`.progress`, and
the shipped scenarios in ``scenarios/``. Every error derives from
:class:`.errors.RobotCosimError`.
"""
