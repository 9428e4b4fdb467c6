"""The bounded disturbance estimate of the disturbance-compensated RMPC-T.

d̂(k) = sat_D̄(B⁺ (x̂(k) − A x̂(k−1) − B u(k−1))): the disturbance the previous step met,
expressed as an input (B⁺ the pseudo-inverse of B) and clipped to the box |d̂_i| ≤ D̄_i that
the design's tube and input tightening were built for. It is zero before the first step
and whenever the controller resets it (after a fallback).
"""

from __future__ import annotations

import math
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
        A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
        B_pinv = np.linalg.pinv(B)
        # d = B+ (x_hat - A x_prev - B u_prev) = B+ x_hat - B+ A x_prev - u_prev (B+ B = I): one
        # product of [B+, -B+ A, -I] with the stacked (x_hat, x_prev, u_prev)
        #: That matrix (2 x 10): d = map (x_hat, x_prev, u_prev) before the clipping.
        self.map = np.hstack([B_pinv, -B_pinv @ A, -B_pinv @ B])
        self.bound = tuple(float(b) for b in bound)
        if len(self.bound) != B.shape[1] or not all(math.isfinite(b) and b > 0.0 for b in self.bound):
            raise ValueError(f"the disturbance bound must be {B.shape[1]} positive numbers, got {bound}")
        self._last: np.ndarray | None = None  # (x_prev, u_prev) stacked

    def estimate(self, x_hat: np.ndarray) -> tuple[float, ...]:
        """d̂ for the estimated state ``x_hat`` (4,) of this step; zeros without a last step."""
        if self._last is None:
            return (0.0,) * len(self.bound)
        d = self.map.dot(np.concatenate((x_hat, self._last)))
        return tuple(min(b, max(-b, v)) for v, b in zip(d.tolist(), self.bound))

    def record(self, x_hat: np.ndarray, u: Sequence[float]) -> None:
        """Remember this step's estimated state and applied input for the next estimate."""
        self._last = np.concatenate((np.asarray(x_hat, dtype=float), np.asarray(u, dtype=float)))

    def reset(self) -> None:
        """Forget the last step: the next estimate is zero."""
        self._last = None

    def get_state(self) -> list | None:
        """The last step ``[x_hat, u]`` as lists, or ``None``."""
        if self._last is None:
            return None
        n = (self.map.shape[1] - len(self.bound)) // 2  # the state's size: the map is n + n + m wide
        return [self._last[:n].tolist(), self._last[n:].tolist()]

    def set_state(self, state: list | None) -> None:
        """Restore :meth:`get_state`'s output."""
        self._last = None if state is None else np.array([*state[0], *state[1]], dtype=float)
