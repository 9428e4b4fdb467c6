"""The sensor-fault family of a campaign (``sweep --faults``): one encoder fault per sample.

On top of a perturbation model, each sample draws from its own random stream (the fifth of
the sample's seed sequence, so the other groups' draws do not change) one fault of the
TcpEstimator's fault injection (:mod:`fmus.runtime.sensor_faults`):

- the kind, uniformly from stuck, dropped, noisy and jumping (or from the kinds given:
  ``--faults stuck``);
- the joint, 1 or 2 (a dropped measurement is both);
- the time, uniform in [0.5, 5.5] s, capped 0.5 s before the scenario's stop time (for dropped
  measurements the period N with N·Ts in it: the first loss at N·Ts, then every N steps);
- a noisy encoder's standard deviation, log-uniform in [1e-3, 3e-2] rad, and a jump's size,
  uniform in [0.01, 0.1] rad with a random sign.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: The fault kinds, in the order they are drawn from.
KINDS = ("stuck", "drop", "noise", "jump")


@dataclass(frozen=True)
class FaultModel:
    """Bounds of the injected fault of one sample (see the module docstring).

    Attributes
    ----------
    time_range : (float, float)
        Fault times [s], uniform.
    noise_std_range, jump_size_range : (float, float)
        Noise level (log-uniform) and jump size (uniform, random sign) [rad].
    step_size : float
        The scenario's step [s] (the drop period in steps).
    kinds : tuple of str
        The kinds drawn from, uniformly (:data:`KINDS` or some of them).

    Raises
    ------
    ValueError
        For an unknown or no kind.
    """

    time_range: tuple[float, float] = (0.5, 5.5)
    noise_std_range: tuple[float, float] = (1e-3, 3e-2)
    jump_size_range: tuple[float, float] = (0.01, 0.1)
    step_size: float = 0.01
    kinds: tuple[str, ...] = KINDS

    def __post_init__(self) -> None:
        unknown = [k for k in self.kinds if k not in KINDS]
        if unknown or not self.kinds:
            raise ValueError(f"unknown fault kind(s) {', '.join(unknown) or '(none given)'}; "
                             f"give 'all' or some of {', '.join(KINDS)}")

    def bounds(self) -> dict[str, Any]:
        """The bounds as plain data (for campaign.json and the docs)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    def draw(self, rng: np.random.Generator) -> dict[str, Any]:
        """The TcpEstimator parameters of one fault.

        Parameters
        ----------
        rng : numpy.random.Generator
            The sample's fault stream.

        Returns
        -------
        dict
            Every ``fault_*`` parameter of the injection (the same keys for every sample: they
            are columns of the campaign file), the faults not drawn off.
        """
        kind = self.kinds[int(rng.integers(len(self.kinds)))]
        joint = int(rng.integers(1, 3))
        t = float(rng.uniform(*self.time_range))
        values: dict[str, Any] = {"fault_joint": joint, "fault_stuck_after": -1.0, "fault_drop_every": 0,
                                  "fault_noise_after": -1.0, "fault_noise_std": 0.01, "fault_noise_seed": 1,
                                  "fault_jump_at": -1.0, "fault_jump_size": 0.05}
        if kind == "drop":
            values["fault_drop_every"] = max(2, int(round(t / self.step_size)))
        elif kind == "stuck":
            values["fault_stuck_after"] = t
        elif kind == "noise":
            lo, hi = self.noise_std_range
            values.update(fault_noise_after=t, fault_noise_std=float(math.exp(rng.uniform(math.log(lo), math.log(hi)))),
                          fault_noise_seed=int(rng.integers(1, 2 ** 31)))
        else:
            size = float(rng.uniform(*self.jump_size_range))
            values.update(fault_jump_at=t, fault_jump_size=size if rng.random() < 0.5 else -size)
        return values


def injected_fault(parameters: Mapping[str, Any]) -> tuple[str, int]:
    """Which fault a sample's estimator parameters inject, and on which joint.

    Parameters
    ----------
    parameters : mapping
        The estimator's parameter overrides.

    Returns
    -------
    (str, int)
        ``("none" | "stuck" | "drop" | "noise" | "jump", joint)``; joint 0 for none or a drop.
    """
    joint = int(parameters.get("fault_joint", 1))
    if int(parameters.get("fault_drop_every", 0)) > 0:
        return "drop", 0
    for kind, key in (("stuck", "fault_stuck_after"), ("noise", "fault_noise_after"), ("jump", "fault_jump_at")):
        if float(parameters.get(key, -1.0)) >= 0.0:
            return kind, joint
    return "none", 0
