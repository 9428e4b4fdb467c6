"""The errors of the application: one base, and the one-line error of a command."""


class RobotCosimError(Exception):
    """Base class of the errors of the ``robot_cosim`` package: catch it to catch any of them."""


class CommandError(RobotCosimError):
    """A user-facing error of a command: printed as one line, exit code 1."""
