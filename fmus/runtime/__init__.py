"""Run-time code: everything here is embedded in the FMUs, and nothing else is.

- :mod:`.robot`: the shared 5R model (parameter sets, kinematics, task-space dynamics);
- :mod:`.plant`, :mod:`.estimator`, :mod:`.reference`: the logic of Plant5R, TcpEstimator
  and Reference; :mod:`.monitor`, :mod:`.sensor_faults`: the estimator's plausibility
  monitor and fault injection; :mod:`.sampling`: the sample instants of the sampled-data
  blocks;
- :mod:`.control`: the controllers (condensed tube MPC on DAQP, CTC, feedback
  linearisation, the controlled stop, the delay prediction) and
  :mod:`.design_data`, the one reader of ``design.json``;
- :mod:`.fmi` (:mod:`.fmi.slave_base`, :mod:`.fmi.fmi_calls`, :mod:`.fmi.controller_slave`,
  :mod:`.fmi.tube_mpc_slave`): the FMI plumbing shared by the slaves;
- ``slaves/``: one thin slave script per FMU (the FMUs' entry modules).

The code imports only relative to this package (and numpy, daqp, pythonfmu), because the
builder copies it into each FMU under a package name of that FMU's own.
"""
