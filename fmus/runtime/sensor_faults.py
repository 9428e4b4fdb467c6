"""Fault injection on the joint encoders seen by the TcpEstimator (every fault off by default).

Four faults, each from a time on, on one joint (``joint``) or on the whole measurement:

- stuck: from the first communication point ``t_k >= stuck_after`` on, the joint's reading
  keeps the value read at that point (the drive's rate signal stays live);
- jump: from ``jump_at`` on, the reading is offset by ``jump_size`` (a slipped or
  mis-counted encoder);
- noise: from ``noise_after`` on, the reading gets a Gaussian error of standard deviation
  ``noise_std`` (a failing encoder or its cable), drawn from the seed and the step index alone
  (a counter-based generator: no generator state to save, and the same draw in any host);
- lost: the measurements of steps ``k = N, 2N, ...`` are lost (``drop_every = N``; step 0
  never, when there is no estimate to carry on).

A time is a time >= 0 s or :data:`OFF` (-1) exactly; any other negative value, a drop period
of 1 (no measurement at all), a joint other than 1 or 2 or a non-positive noise level is
refused. See docs/faults.md.
"""

from __future__ import annotations

import math

#: The value of a fault time that switches the fault off.
OFF = -1.0
#: The fault injection's error messages by name, as ``str.format`` templates: the one text of
#: both kinds of FMU (the native ``FAULTS_MESSAGE_<NAME>`` and ``FAULTS_OFF`` are generated from
#: them: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "time": "fault_{name} = {value} is not a time: give a time >= 0 s, or -1 for off",
    "drop_every": "fault_drop_every = {drop_every} is not a drop period: give 0 (off) or N >= 2 (every N-th "
                  "measurement lost)",
    "joint": "fault_joint = {joint} is not a joint of the 5R robot: give 1 or 2",
    "jump_size": "fault_jump_size = {jump_size} must be a finite, non-zero angle [rad]",
    "noise_std": "fault_noise_std = {noise_std} must be a finite value > 0 rad",
}
#: A fault acts from its start time less this fraction of it (of 1 s for a start below 1 s) on
#: (the native ``FAULTS_ON_TOLERANCE``).
ON_TOLERANCE = 1e-9
_MASK = (1 << 64) - 1


def _check_time(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or (value < 0.0 and value != OFF):
        raise ValueError(MESSAGES["time"].format(name=name, value=value))
    return value


def _splitmix64(x: int) -> int:
    x = (x + 0x9E3779B97F4A7C15) & _MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
    return x ^ (x >> 31)


def standard_normal(seed: int, k: int) -> float:
    """The ``k``-th standard normal draw of the stream ``seed`` (Box-Muller on splitmix64).

    Parameters
    ----------
    seed : int
        Stream seed.
    k : int
        Index of the draw (the step).

    Returns
    -------
    float
        A deterministic function of ``(seed, k)``, distributed as N(0, 1) over ``k``.
    """
    a = _splitmix64((seed & _MASK) * 0x100000001B3 + 2 * k)
    b = _splitmix64(a ^ (2 * k + 1))
    u1 = ((a >> 11) + 1) / 2.0 ** 53  # (0, 1]
    u2 = (b >> 11) / 2.0 ** 53  # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


class MeasurementFaults:
    """The injected faults of one estimator (see the module docstring).

    Parameters
    ----------
    stuck_after, jump_at, noise_after : float
        Start times [s] of the stuck, jump and noise faults; :data:`OFF` (-1): never.
    drop_every : int
        Period of the lost measurements in steps; 0: never.
    joint : int
        The joint (1 or 2) whose encoder the stuck, jump and noise faults act on.
    jump_size : float
        Offset of the jump [rad], finite and non-zero.
    noise_std : float
        Standard deviation of the noise [rad], > 0.
    noise_seed : int
        Seed of the noise stream.

    Raises
    ------
    ValueError
        Naming the first parameter out of range.
    """

    def __init__(self, stuck_after: float = OFF, drop_every: int = 0, joint: int = 1,
                 jump_at: float = OFF, jump_size: float = 0.05, noise_after: float = OFF,
                 noise_std: float = 0.01, noise_seed: int = 1) -> None:
        self.stuck_after = _check_time("stuck_after", stuck_after)
        self.jump_at = _check_time("jump_at", jump_at)
        self.noise_after = _check_time("noise_after", noise_after)
        if int(drop_every) < 0 or int(drop_every) == 1:
            raise ValueError(MESSAGES["drop_every"].format(drop_every=drop_every))
        if int(joint) not in (1, 2):
            raise ValueError(MESSAGES["joint"].format(joint=joint))
        if not (math.isfinite(jump_size) and jump_size != 0.0):
            raise ValueError(MESSAGES["jump_size"].format(jump_size=jump_size))
        if not (math.isfinite(noise_std) and noise_std > 0.0):
            raise ValueError(MESSAGES["noise_std"].format(noise_std=noise_std))
        self.drop_every = int(drop_every)
        self.joint = int(joint)
        self.jump_size = float(jump_size)
        self.noise_std = float(noise_std)
        self.noise_seed = int(noise_seed)
        self.steps = 0
        self.stuck_value: float | None = None
        #: Time [s] of the first step a fault acted on (None: not yet), for analysis.
        self.first_fault_time: float | None = None

    @staticmethod
    def _on(start: float, t: float) -> bool:
        return start >= 0.0 and t >= start - ON_TOLERANCE * max(1.0, start)

    def measure(self, t: float, q: tuple[float, float]) -> tuple[float, float] | None:
        """The readings the estimator gets at step time ``t``, or ``None`` if they are lost.

        Call once per step, in order.

        Parameters
        ----------
        t : float
            Time of the communication point [s].
        q : (float, float)
            What healthy encoders would read [rad].

        Returns
        -------
        (float, float) or None
            The readings, or ``None`` (this step's measurement is lost).
        """
        k, self.steps = self.steps, self.steps + 1
        if self.drop_every and k > 0 and k % self.drop_every == 0:
            self._acted(t)
            return None
        j = self.joint - 1
        reading = q[j]
        acted = False
        if self._on(self.jump_at, t):
            reading, acted = reading + self.jump_size, True
        if self._on(self.noise_after, t):
            reading, acted = reading + self.noise_std * standard_normal(self.noise_seed, k), True
        if self._on(self.stuck_after, t):
            if self.stuck_value is None:
                self.stuck_value = reading
            reading, acted = self.stuck_value, True
        if not acted:
            return q
        self._acted(t)
        return (reading, q[1]) if j == 0 else (q[0], reading)

    def _acted(self, t: float) -> None:
        if self.first_fault_time is None:
            self.first_fault_time = float(t)

    def get_state(self) -> dict:
        """The dynamic fault state.

        Returns
        -------
        dict
            ``steps``, ``stuck_value`` and ``first_fault_time`` (JSON types).
        """
        return {"steps": self.steps, "stuck_value": self.stuck_value, "first_fault_time": self.first_fault_time}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s output.

        Parameters
        ----------
        state : dict
            As returned by :meth:`get_state`.
        """
        self.steps = int(state["steps"])
        self.stuck_value = None if state["stuck_value"] is None else float(state["stuck_value"])
        first = state.get("first_fault_time")
        self.first_fault_time = None if first is None else float(first)
