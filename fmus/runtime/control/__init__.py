"""Run-time controllers: the tube MPC (RMPC-T, RMPC, the compensated RMPC-T), CTC, and their feedback linearisation.

Plain importable code, embedded in the controller FMUs.
"""
