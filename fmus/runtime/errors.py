"""The base of every error the ``fmus`` package raises (run-time code, design and builder)."""


class FmusError(Exception):
    """Base class of the errors of the ``fmus`` package: catch it to catch any of them."""
