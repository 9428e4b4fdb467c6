"""Array fields of the design's frozen set types (:class:`~.polytope.Polytope`, :class:`~.zonotope.Zonotope`)."""

from __future__ import annotations

import numpy as np


def store_read_only(instance: object, message: str, **arrays: np.ndarray) -> None:
    """Store validated arrays, made read-only, as fields of a frozen dataclass instance.

    Parameters
    ----------
    instance : object
        The instance (its ``__post_init__`` calls this).
    message : str
        The message of the ``ValueError`` raised if an array holds NaN or inf.
    **arrays : np.ndarray
        The arrays by field name.

    Raises
    ------
    ValueError
        With ``message``, if any entry of the arrays is not finite.
    """
    if not all(np.all(np.isfinite(array)) for array in arrays.values()):
        raise ValueError(message)
    for name, array in arrays.items():
        array.setflags(write=False)
        object.__setattr__(instance, name, array)
