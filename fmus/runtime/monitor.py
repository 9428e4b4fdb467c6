"""Plausibility monitor of the joint encoders against the drives' rate signals.

A healthy channel of joint i satisfies three hypotheses between two measurements
``h = t_k - t_{k-1}`` apart:

- (H1) the reading is the true angle rounded to the encoder resolution δ: |q̃ − q| ≤ δ/2;
- (H2) the rate signal is the true joint rate;
- (H3) the torque is held over each communication step and the joint jerk is bounded by J
  (the design's ``monitor.joint_jerk_bound``, sampled over X and |τ| ≤ τ_max), so the
  trapezoid rule errs by at most ε = h³ J / 12 over a step of h:
  q(t_k) − q(t_{k−1}) = h (q̇(t_{k−1}) + q̇(t_k)) / 2 + e, |e| ≤ ε.

Under them the true angle lies in the interval ``I_k = (I_{k−1} + s_k ± ε) ∩ [q̃_k ± δ/2]``
(``s_k`` the trapezoid of the rates), a set-membership observer that accumulates the
evidence of every reading. When the communication step is finer than the estimator's sample
period, the rates of the communication points in between (:meth:`PlausibilityMonitor.rate_sample`)
make s_k a composite trapezoid and ε the sum of the steps' h³ J / 12: the torque may change at
every communication point (under a Jacobi master it changes between two readings), and over
each step it is held. An empty intersection proves that a hypothesis failed: the joint's
channel is faulty (code :data:`FAULT_INCONSISTENT`: a stuck, jumping or noisy encoder, or a
wrong rate). A non-finite value is :data:`FAULT_NON_FINITE`; a lost measurement
:data:`FAULT_LOST`. Healthy channels never raise an alarm (nothing is tuned to a run: δ, h
and J fix the test).

After a detection the faulty joint's angle is carried on by integrating its rate (the
position channel is taken as the faulty one: the rate signal comes from the drive). It starts
from the reading's last change dead-reckoned by the rate if the reading had stopped changing
(a stuck encoder: the frozen steps before the detection do not pull the anchor; error bound
δ/2 + n ε after n unchanged steps), else from the middle of the interval the earlier readings
allow (bound: its half-width); the bound then grows by ε per step
(:attr:`PlausibilityMonitor.angle_bound`; a lost measurement on top of it is not covered). A
non-finite rate with a finite reading is replaced by the backward difference of the readings.
When nothing is left to carry a joint on with (both of its values non-finite, its rate failing
after its reading, no finite reading yet) the step fails. The first fault is latched
(:attr:`PlausibilityMonitor.status`): the controllers stop the robot on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: No fault detected.
FAULT_NONE = 0
#: A joint's reading contradicts its rate signal (stuck, jump, noise, or a wrong rate).
FAULT_INCONSISTENT = 1
#: A joint's reading or rate is NaN or infinite.
FAULT_NON_FINITE = 2
#: A measurement was lost (both joints).
FAULT_LOST = 3
FAULT_NAMES = {FAULT_NONE: "none", FAULT_INCONSISTENT: "inconsistent", FAULT_NON_FINITE: "non-finite",
               FAULT_LOST: "lost"}
_CANNOT = "; the estimate cannot be carried on"
#: The monitor's error messages by name, as ``str.format`` templates: the one text of both kinds
#: of FMU (the native monitor's ``MONITOR_MESSAGE_<NAME>`` are generated from them, as are its
#: fault codes: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "resolution": "encoder resolution {resolution} rad must be >= 0",
    "jerk_bound": "monitor_jerk_bound = {jerk_bound} rad/s3 must be a finite value > 0",
    "time_order": "measurement time {t} s is before the previous one ({previous} s)",
    "not_finite": "joint measurement ({q1}, {q2}, {dq1}, {dq2}) is not finite",
    "nothing_finite": "joint {joint}: neither its angle ({reading}) nor its rate ({rate}) is finite" + _CANNOT,
    "rate_after_reading": "joint {joint}: its rate ({rate}) failed after its reading" + _CANNOT,
    "no_difference": "joint {joint}: its rate is not finite and no finite earlier reading is left to difference"
                     + _CANNOT,
    "no_reading": "joint {joint}: no finite reading yet to carry its angle on from",
}


@dataclass
class FaultStatus:
    """The first detected fault (latched).

    Attributes
    ----------
    code : int
        :data:`FAULT_NONE`, :data:`FAULT_INCONSISTENT`, :data:`FAULT_NON_FINITE` or
        :data:`FAULT_LOST`.
    joint : int
        The faulty joint (1 or 2); 0 for none or a lost measurement (both).
    time : float
        Time of the detection [s]; -1 if none.
    """

    code: int = FAULT_NONE
    joint: int = 0
    time: float = -1.0


class _JointTrack:
    """The monitor's knowledge of one joint: the consistent interval, or the degraded angle.

    ``held`` is the angle dead-reckoned by the rate since the reading last changed, and
    ``held_steps`` the steps since: the anchor of the degraded angle when a reading that no
    longer changes turns out inconsistent (a stuck encoder).
    """

    __slots__ = ("lo", "hi", "rate", "reading", "degraded", "angle", "bound", "held", "held_steps")

    def __init__(self) -> None:
        self.lo = self.hi = self.rate = self.reading = self.held = None
        self.degraded = False  # the angle is carried on by the rate (the reading is not used)
        self.angle = 0.0
        self.bound = 0.0
        self.held_steps = 0

    def state(self) -> list:
        return [self.lo, self.hi, self.rate, self.reading, self.degraded, self.angle, self.bound,
                self.held, self.held_steps]

    def restore(self, values: list) -> None:
        (self.lo, self.hi, self.rate, self.reading, self.degraded, self.angle, self.bound,
         self.held, self.held_steps) = values


class PlausibilityMonitor:
    """Checks both joints' readings against their rates; carries a faulty angle on.

    Parameters
    ----------
    resolution : float
        Encoder resolution δ [rad] (0: ideal, a rounding tolerance is kept).
    jerk_bound : float
        Bound J of the joint jerk [rad/s^3], > 0.
    enabled : bool
        False: no checks; the readings pass unchanged and a lost measurement holds the
        previous estimate (the system without the monitor).

    Raises
    ------
    ValueError
        If ``resolution`` is negative or ``jerk_bound`` not positive.
    """

    def __init__(self, resolution: float, jerk_bound: float, enabled: bool = True) -> None:
        if not (math.isfinite(resolution) and resolution >= 0.0):
            raise ValueError(MESSAGES["resolution"].format(resolution=resolution))
        if not (math.isfinite(jerk_bound) and jerk_bound > 0.0):
            raise ValueError(MESSAGES["jerk_bound"].format(jerk_bound=jerk_bound))
        self.half_resolution = 0.5 * float(resolution)
        self.jerk_bound = float(jerk_bound)
        self.enabled = bool(enabled)
        self.status = FaultStatus()
        self.time: float | None = None
        self.joints = (_JointTrack(), _JointTrack())
        # the rates since the last measurement: [time, ε so far, step 1, step 2, rate 1, rate 2]
        self.partial: list | None = None

    @property
    def angle_bound(self) -> float:
        """Bound [rad] of the error of the degraded angles (0 while no joint is degraded)."""
        return max((j.bound for j in self.joints if j.degraded), default=0.0)

    def allowance(self, h: float) -> float:
        """ε = h³ J / 12, the trapezoid rule's error bound over a step of ``h`` seconds."""
        return h ** 3 * self.jerk_bound / 12.0

    def rate_sample(self, t: float, rates: tuple[float, float]) -> None:
        """Take the rate signals of a communication point between two measurements.

        The composite trapezoid of the rates and its allowance accumulate until the next
        :meth:`update`. A non-finite rate is a fault (:data:`FAULT_NON_FINITE`, latched) and
        its sample is skipped (the next one spans the gap).

        Parameters
        ----------
        t : float
            The communication point [s], after the last measurement.
        rates : (float, float)
            The rate signals there [rad/s].
        """
        if not self.enabled or self.time is None:
            return
        bad = [i + 1 for i, r in enumerate(rates) if not math.isfinite(r)]
        if bad:
            self._detect(FAULT_NON_FINITE, bad[0] if len(bad) == 1 else 0, t)
            return
        if self.partial is None:
            if any(track.rate is None for track in self.joints):
                return
            last, eps, steps, last_rates = self.time, 0.0, [0.0, 0.0], [track.rate for track in self.joints]
        else:
            last, eps, steps, last_rates = self.partial[0], self.partial[1], self.partial[2:4], self.partial[4:6]
        h = t - last
        if not h > 0.0:
            return
        steps = [steps[i] + 0.5 * h * (last_rates[i] + rates[i]) for i in range(2)]
        self.partial = [t, eps + self.allowance(h), *steps, float(rates[0]), float(rates[1])]

    def _detect(self, code: int, joint: int, t: float) -> None:
        if self.status.code == FAULT_NONE:
            self.status = FaultStatus(code, joint, float(t))

    def update(self, t: float, readings: tuple[float, float] | None,
               rates: tuple[float, float]) -> tuple[float, float, float, float] | None:
        """Check one measurement and return the joint values to estimate from.

        Parameters
        ----------
        t : float
            Time of the measurement [s]; measurements come in increasing time.
        readings : (float, float) or None
            The encoder readings (quantised) [rad]; None if the measurement was lost.
        rates : (float, float)
            The rate signals [rad/s] (ignored if the measurement was lost).

        Returns
        -------
        (float, float, float, float) or None
            ``(q1, q2, dq1, dq2)``, degraded where a fault was detected; None (hold the
            previous estimate) for a lost measurement with the monitor disabled or before
            any measurement.

        Raises
        ------
        ValueError
            If a value is not finite and the monitor is disabled, or if neither the angle nor
            the rate of a joint is finite (nothing to carry it on with).
        """
        h = 0.0 if self.time is None else t - self.time
        if h < 0.0:
            raise ValueError(MESSAGES["time_order"].format(t=t, previous=self.time))
        partial, self.partial = self.partial, None
        if readings is None:
            if not self.enabled or self.time is None:
                return None
            self._detect(FAULT_LOST, 0, t)
            self.time = t
            return self._predict_lost(h)
        if not self.enabled:
            values = (*readings, *rates)
            if not all(math.isfinite(v) for v in values):
                raise ValueError(MESSAGES["not_finite"].format(**dict(zip(("q1", "q2", "dq1", "dq2"), values))))
            return values
        if partial is None:
            eps = self.allowance(h)
        else:  # the composite trapezoid over the communication steps since the last measurement
            rest = t - partial[0]
            eps = partial[1] + self.allowance(rest)
        out = [0.0, 0.0, 0.0, 0.0]
        for i, track in enumerate(self.joints):
            prior = None if partial is None else (partial[2 + i], partial[4 + i], rest)
            out[i], out[2 + i] = self._joint(track, i + 1, t, h, eps, readings[i], rates[i], prior)
        self.time = t
        return out[0], out[1], out[2], out[3]

    @staticmethod
    def _step(track: _JointTrack, h: float, rate: float, prior: tuple[float, float, float] | None) -> float:
        """The rate's trapezoid since the last measurement (composite with the samples in between)."""
        if prior is None:
            return 0.5 * h * (track.rate + rate)
        so_far, last_rate, rest = prior
        return so_far + 0.5 * rest * (last_rate + rate)

    def _joint(self, track: _JointTrack, joint: int, t: float, h: float, eps: float,
               reading: float, rate: float, prior: tuple[float, float, float] | None = None) -> tuple[float, float]:
        reading_ok, rate_ok = math.isfinite(reading), math.isfinite(rate)
        if not (reading_ok and rate_ok):
            self._detect(FAULT_NON_FINITE, joint, t)
            if not (reading_ok or rate_ok):
                raise ValueError(MESSAGES["nothing_finite"].format(joint=joint, reading=reading, rate=rate))
            if not rate_ok:  # the reading stays, the rate from its backward difference
                if track.degraded:  # the reading was judged faulty before: neither channel is left
                    raise ValueError(MESSAGES["rate_after_reading"].format(joint=joint, rate=rate))
                rate = 0.0 if track.reading is None or h <= 0.0 else (reading - track.reading) / h
                if not math.isfinite(rate):
                    raise ValueError(MESSAGES["no_difference"].format(joint=joint))
                if not track.degraded:
                    track.lo = track.hi = None  # no consistency to check without a rate
                    track.reading, track.rate = reading, rate
                    return reading, rate
            elif not track.degraded:
                self._degrade(track, joint, rate)
        if track.degraded:
            step = 0.0 if track.rate is None else self._step(track, h, rate, prior)
            track.angle += step
            track.bound += eps
            track.rate, track.reading = rate, reading
            return track.angle, rate
        tol = 1e-12 * (1.0 + abs(reading))
        half = self.half_resolution + tol
        if track.lo is None or track.rate is None:
            track.lo, track.hi = reading - half, reading + half
            track.held, track.held_steps = reading, 0
        else:
            step = self._step(track, h, rate, prior)
            lo, hi = track.lo + step - eps - tol, track.hi + step + eps + tol
            new_lo, new_hi = max(lo, reading - half), min(hi, reading + half)
            unchanged = reading == track.reading
            if unchanged:
                track.held, track.held_steps = track.held + step, track.held_steps + 1
            else:
                track.held, track.held_steps = reading, 0
            if new_lo > new_hi:  # no angle fits both the reading and the rate: a fault
                self._detect(FAULT_INCONSISTENT, joint, t)
                track.degraded = True
                if unchanged:  # a reading that stopped changing: carried on from its last change
                    track.angle = track.held
                    track.bound = half + track.held_steps * (eps + tol)
                else:  # a reading that moved wrongly: from the interval the readings before allow
                    track.angle, track.bound = 0.5 * (lo + hi), 0.5 * (hi - lo)
                track.rate, track.reading = rate, reading
                return track.angle, rate
            track.lo, track.hi = new_lo, new_hi
        track.rate, track.reading = rate, reading
        return reading, rate

    def _degrade(self, track: _JointTrack, joint: int, rate: float) -> None:
        """Start carrying the angle on from the last consistent interval (the reading is not finite)."""
        if track.reading is None or not math.isfinite(track.reading):
            raise ValueError(MESSAGES["no_reading"].format(joint=joint))
        track.degraded = True
        if track.lo is None:  # no interval (after a lost step or a failed rate): from the last reading
            track.angle, track.bound = track.reading, self.half_resolution
        else:
            track.angle = 0.5 * (track.lo + track.hi)
            track.bound = 0.5 * (track.hi - track.lo)
        if track.rate is None:
            track.rate = rate
        # the step from the previous measurement to this one is added by the caller's update

    def _predict_lost(self, h: float) -> tuple[float, float, float, float]:
        """Joint values for a lost measurement: each angle advanced with its last rate, held.

        The prediction's error (about h² q̈ / 2) has no bound under H1–H3, so a carried-on
        angle's published bound does not cover a lost step (a second fault on top of the first).
        """
        out = [0.0, 0.0, 0.0, 0.0]
        for i, track in enumerate(self.joints):
            rate = track.rate or 0.0
            if track.degraded:
                track.angle += h * rate
                out[i] = track.angle
            else:
                base = track.reading if track.lo is None else 0.5 * (track.lo + track.hi)
                out[i] = base + h * rate
                # consistency restarts from the next reading
                track.lo = track.hi = None
                track.reading = out[i]
            out[2 + i] = rate
        return out[0], out[1], out[2], out[3]

    def get_state(self) -> dict:
        """The dynamic state (JSON types).

        Returns
        -------
        dict
            ``status`` ``[code, joint, time]``, ``time`` (of the last measurement),
            ``joints`` (each joint's interval, last rate and reading, degraded angle and bound)
            and ``partial`` (the rates' trapezoid since the last measurement, or None).
        """
        s = self.status
        return {"status": [s.code, s.joint, s.time], "time": self.time,
                "joints": [j.state() for j in self.joints], "partial": self.partial}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s output.

        Parameters
        ----------
        state : dict
            As returned by :meth:`get_state`.
        """
        code, joint, time = state["status"]
        self.status = FaultStatus(int(code), int(joint), float(time))
        self.time = state["time"]
        for track, values in zip(self.joints, state["joints"]):
            track.restore(list(values))
        self.partial = None if state["partial"] is None else [float(v) for v in state["partial"]]
