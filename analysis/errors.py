"""The base of every error the ``analysis`` package raises."""


class AnalysisError(Exception):
    """Base class of the errors of the ``analysis`` package: catch it to catch any of them."""
