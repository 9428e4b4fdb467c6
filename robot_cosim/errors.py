"""The errors of the application: one base, the one-line error of a command, and every error a command reports."""

from analysis.errors import AnalysisError
from fmus.runtime.errors import FmusError
from orchestrator.errors import OrchestratorError

__all__ = ["ERRORS", "AnalysisError", "CommandError", "FmusError", "OrchestratorError", "RobotCosimError"]


class RobotCosimError(Exception):
    """Base class of the errors of the ``robot_cosim`` package: catch it to catch any of them."""


class CommandError(RobotCosimError):
    """A user-facing error of a command: printed as one line, exit code 1."""


#: The bases of every error the command line reports as one line and the API raises for bad
#: input or a failed run, one per package (a bad table is an ``FmusError``, a failed
#: co-simulation an ``OrchestratorError``): ``except robot_cosim.ERRORS`` catches them all.
ERRORS = (RobotCosimError, FmusError, OrchestratorError, AnalysisError)
