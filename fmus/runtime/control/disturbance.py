"""The bounded disturbance estimate of the disturbance-compensated RMPC-T.

d̂(k) = sat_D̄(B⁺ (x̂(k) − A x̂(k−1) − B u(k−1))): the disturbance the previous step met,
expressed as an input (B⁺ the pseudo-inverse of B) and clipped to the box |d̂_i| ≤ D̄_i that
the design's tube and input tightening were built for. It is zero before the first step
and whenever the controller resets it (after a fallback).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class DisturbanceEstimate:
    """The estimate d̂ from the last step's estimated state and applied input.

    Parameters
    ----------
    A, B : np.ndarray
        The double integrators (4, 4) and (4, 2).
    bound : sequence of float
        D̄ (2,) [m/s²].
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, bound: Sequence[float]) -> None:
        self._A = np.asarray(A, dtype=float)
        self._B = np.asarray(B, dtype=float)
        self._B_pinv = np.linalg.pinv(self._B)
        self.bound = tuple(float(b) for b in bound)
        if len(self.bound) != self._B.shape[1] or min(self.bound) <= 0.0:
            raise ValueError(f"the disturbance bound must be {self._B.shape[1]} positive numbers, got {bound}")
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def estimate(self, x_hat: np.ndarray) -> tuple[float, ...]:
        """d̂ for the estimated state ``x_hat`` (4,) of this step; zeros without a last step."""
        if self._last is None:
            return (0.0,) * len(self.bound)
        x_prev, u_prev = self._last
        w = x_hat - self._A.dot(x_prev) - self._B.dot(u_prev)
        return tuple(min(b, max(-b, d)) for d, b in zip(self._B_pinv.dot(w).tolist(), self.bound))

    def record(self, x_hat: np.ndarray, u: Sequence[float]) -> None:
        """Remember this step's estimated state and applied input for the next estimate."""
        self._last = (np.array(x_hat, dtype=float), np.array(u, dtype=float))

    def reset(self) -> None:
        """Forget the last step: the next estimate is zero."""
        self._last = None

    def get_state(self) -> list | None:
        """The last step ``[x_hat, u]`` as lists, or ``None``."""
        return None if self._last is None else [self._last[0].tolist(), self._last[1].tolist()]

    def set_state(self, state: list | None) -> None:
        """Restore :meth:`get_state`'s output."""
        self._last = None if state is None else (np.array(state[0], dtype=float), np.array(state[1], dtype=float))
