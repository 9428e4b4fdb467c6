"""FMUs of the 5R RMPC-T co-simulation: robot model, block logic, slaves and builder."""
