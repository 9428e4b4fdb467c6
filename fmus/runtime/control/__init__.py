"""Run-time controllers: tube MPC (RMPC-T, RMPC, compensated RMPC-T), CTC, linearisation, stop, delay prediction.

Plain importable code, embedded in the controller FMUs.
"""
