"""Run-time controllers: the tube MPC (RMPC-T and RMPC), computed torque control, and the
feedback linearisation they share. Plain importable code, embedded in the controller FMUs.
"""
