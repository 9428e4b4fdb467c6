"""``python -m robot_cosim``: the same command line as ``python -m orchestrator``."""

from .cli import run_and_exit

run_and_exit()
