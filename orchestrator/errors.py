"""The base of every error the ``orchestrator`` package raises."""


class OrchestratorError(Exception):
    """Base class of the errors of the ``orchestrator`` package: catch it to catch any of them."""
