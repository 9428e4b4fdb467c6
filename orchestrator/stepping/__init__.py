"""The master's data plane: the tables of an open co-simulation and the stepping loop.

- :mod:`.layout`: the bus and the per-component tables, built once when a co-simulation opens;
- :mod:`.stepper`: :class:`~.stepper.Stepper`, the initial exchange, the macro steps, the records;
- :mod:`.step_loop`, :mod:`.step_loop_build`: the same loop compiled from ``step_loop.c``
  (beside them), and its cached library.

:mod:`orchestrator.master` drives it; it builds on :mod:`orchestrator.fmu` and
:mod:`orchestrator.results`.
"""
