"""The base of every error the ``orchestrator`` package raises, and one-line messages."""

__all__ = ["OrchestratorError", "one_line"]


class OrchestratorError(Exception):
    """Base class of the errors of the ``orchestrator`` package: catch it to catch any of them."""


def one_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name if it has none).

    Parameters
    ----------
    exc : BaseException
        The exception.

    Returns
    -------
    str
    """
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
