"""Generic fixed-step co-simulation master for FMI 2.0 Co-Simulation FMUs (via fmpy).

The package knows FMI and block diagrams, nothing of the models it runs:

- :mod:`orchestrator.scenario`: the TOML scenario format (components, parameters,
  connections, master settings, named variants) and its two-stage validation
  (:mod:`orchestrator.validation` on its own, :mod:`orchestrator.fmu_validation` against
  the FMUs).
- :mod:`orchestrator.fmu`: :class:`FMUInstance`, a thin wrapper of one FMU instance over
  ``fmpy.fmi2.FMU2Slave`` (extraction into a folder that is always removed, per-instance
  log capture, errors that name the instance and the FMI call); :mod:`orchestrator.fmi`
  names the FMI statuses.
- :mod:`orchestrator.master`: the Gauss-Seidel and Jacobi masters, :class:`CoSimulation`
  (open / initialise / step / reset / close) and :func:`simulate`; the bus and the
  stepping loop are in :mod:`orchestrator.stepping` (:mod:`~orchestrator.stepping.layout`,
  :mod:`~orchestrator.stepping.stepper`).
- :mod:`orchestrator.results`: :class:`SimulationResult` and atomic CSV files.
- :mod:`orchestrator.ssp`: SSP 1.0 export and import; :mod:`orchestrator.campaigns`
  (:mod:`~orchestrator.campaigns.sweep`): Monte-Carlo campaigns on Dask, built on the rest of
  the package, which never imports it.

Typical use, with a scenario file of your own whose FMU paths resolve (relative to the file,
or to its ``[simulation] fmu_dir``)::

    from orchestrator import simulate, write_csv
    result = simulate("my_system.toml", variant="fast")
    write_csv(result, "results/fast.csv")

The robot system's shipped scenarios name their FMUs relative to the build folder, which
the robot application supplies: run them with ``robot_cosim.run`` (docs/api.md), which
builds the FMUs, checks the design and the reference, and summarises.
"""

import logging as _logging

from .fmu import FMUError, FMUInstance
from .master import CoSimulation, SimulationError, simulate
from .results import SimulationResult, read_csv, write_csv
from .scenario import (
    Component,
    Connection,
    Scenario,
    ScenarioError,
    checked_model_descriptions,
    expand_connections,
    load_scenario,
    read_model_descriptions,
    scenario_from_dict,
    validate_against_fmus,
    validate_scenario,
)

# FMU log messages go to the logger "orchestrator.fmu"; silent unless the application
# configures logging (errors also appear in the exceptions).
_logging.getLogger("orchestrator").addHandler(_logging.NullHandler())

__all__ = [
    "CoSimulation",
    "Component",
    "Connection",
    "FMUError",
    "FMUInstance",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "SimulationResult",
    "checked_model_descriptions",
    "expand_connections",
    "load_scenario",
    "read_csv",
    "read_model_descriptions",
    "scenario_from_dict",
    "simulate",
    "validate_against_fmus",
    "validate_scenario",
    "write_csv",
]
