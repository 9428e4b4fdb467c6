"""Run-time controllers: the tube MPC (RMPC-T and RMPC), CTC, and their feedback linearisation.

Plain importable code, embedded in the controller FMUs.
"""
