"""The FMI side the slave scripts share: the plumbing of every slave and the controllers' slave.

- :mod:`.slave_base`: :class:`~.slave_base.SlaveBase`, variables with units, input checks, error
  state, FMU state; :mod:`.fmi_calls`: the FMI 2.0 calling sequence it keeps;
- :mod:`.controller_slave`: :class:`~.controller_slave.ControllerSlave`, the interface every
  controller FMU shares; :mod:`.tube_mpc_slave`: the slave of the tube MPC FMUs.
"""
