"""The offline design as steps on a :class:`~fmus.design.pipeline.parallel.StepRunner`.

:func:`design_steps` runs the design of :func:`fmus.design.pipeline.run.run_design`: the same
functions on the same inputs, split into steps that can run side by side. What depends on
what:

- X, V, U and the gains (K, P and the compensated variant's, python-control) are steps of
  their own; U is followed by the (x̂, u) pairs W is sampled at;
- W is sampled in chunks of those pairs, then the paper tube (Φ_K, X̄, Ū, Ω) and the
  compensated variant's, each a step of its own (neither needs the other; both need the gains);
- per loop delay, W and V are sampled in chunks of the same pairs, then its two tubes;
- the monitor's joint jerk is sampled in chunks of candidates drawn here, in order
  (:class:`~fmus.design.monitor_bounds.JerkCandidates`); its bounds need Ū.

Chunks are joined in sampling order, so every result is that of the serial design. The
progress weights are the steps' estimated costs (:data:`COST`, processor time measured once
on the default design): the share done is a share of the work, whatever the machine's speed
or load.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from ..config import DesignConfig, DesignError
from ..delay_sets import delayed_result, previous_inputs, sample_delayed
from ..input_sets import input_set
from ..monitor_bounds import JerkCandidates, sample_joint_jerk
from ..robot_sets import (
    ResidualSamples,
    disturbance_result,
    disturbance_samples,
    double_integrator_matrices,
    estimation_error_set,
    sample_disturbances,
)
from ..workspace import state_set
from .compensated import compensated_design, terminal_and_tube_gains
from .parallel import StepRunner
from .stages import check_discretisation, lqr_gains, tracking_set
from .tube import DelayDesign, phi_sets, tightening_error_box

#: Estimated cost of each kind of work [ms of processor time, measured on the default design]:
#: per sample of W, per sample of a loop delay's W (per pair and held input), per joint-jerk
#: sample, per tube, and of the single steps (``pairs``: placing W's samples). The samples' costs are
#: those of the compiled plant (:mod:`fmus.design.compiled_plant`); with the Python plant they are
#: about 5 (W, jerk) and 16 (delay) times larger, and the share done runs ahead of the clock.
COST = {"W sample": 0.14, "delay sample": 0.055, "jerk sample": 0.05, "Phi": 310.0, "Omega": 290.0,
        "compensated tube": 1400.0, "X": 80.0, "V": 70.0, "U": 260.0, "pairs": 300.0, "gains": 1200.0}
#: Steps per sampling stage (enough to keep every worker busy to the end).
CHUNKS = {"W": 8, "delay": 24, "monitor": 12}
#: Queue priorities: smaller first among the ready steps.
PRIORITY = {"sets": -1, "W": 0, "tube": 1, "delay": 2, "monitor": 3}
#: The stages' positions in the serial design (a failure stops the later ones); loop delay i
#: follows at 8 + 3 i (its sampling, then its two tubes).
ORDER = {"gains": 0, "X": 1, "V": 2, "U": 3, "W": 4, "Phi": 5, "compensated": 6, "monitor": 7}


def _split(items: list, parts: int) -> list[list]:
    """``items`` in at most ``parts`` consecutive pieces of nearly equal length (none empty)."""
    bounds = np.linspace(0, len(items), min(parts, len(items)) + 1).round().astype(int)
    return [items[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def planned_cost(c: DesignConfig, n_pairs: int, n_previous: int) -> float:
    """The estimated cost of the whole design (:data:`COST`), for the share done."""
    delays = len(c.delay.loop_delays)
    return (COST["X"] + COST["V"] + COST["U"] + COST["pairs"] + COST["gains"]
            + n_pairs * COST["W sample"] + c.monitor.jerk_samples * COST["jerk sample"]
            + delays * n_pairs * n_previous * COST["delay sample"]
            + (1 + delays) * (COST["Phi"] + COST["Omega"] + COST["compensated tube"]))


class _Joined:
    """Results of the chunks of one stage by index, and what to do once all are in."""

    def __init__(self, count: int, done: Callable[[list], None]) -> None:
        self.parts: list[Any] = [None] * count
        self.missing = count
        self.done = done

    def store(self, index: int) -> Callable[[Any], None]:
        def then(result: Any) -> None:
            self.parts[index] = result
            self.missing -= 1
            if self.missing == 0:
                self.done(self.parts)
        return then


def design_steps(c: DesignConfig, runner: StepRunner) -> dict[str, Any]:
    """Run the design's steps on ``runner``.

    Parameters
    ----------
    c : DesignConfig
        The configuration.
    runner : StepRunner
        Where the steps run.

    Returns
    -------
    dict
        ``A, B, M_x, M_u, centre, c2d_mismatch, gains (K, P, rho), X, V, U, W, tube`` (the
        paper tube with ``compensated``), ``Ubar box`` (Ū's largest inner box), ``monitor``
        and ``delays`` (:class:`DelayDesign` s).

    Raises
    ------
    DesignError
        The first failure in the order of the serial design.
    """
    steps = _DesignSteps(c, runner)
    runner.start()
    runner.say("checking the workspace polygon against both singularity types, sampling the estimation "
               "error V, intersecting the admissible input sets U, computing the gains (python-control)")
    for name, function in (("X", state_set), ("V", estimation_error_set), ("U", input_set)):
        runner.add(function, c, stage=name, order=ORDER[name], weight=COST[name], priority=PRIORITY["sets"],
                   then=functools.partial(steps.store, name))
    runner.add(design_gains, steps.A, steps.B, c, stage="gains", order=ORDER["gains"], weight=COST["gains"],
               priority=PRIORITY["sets"], then=steps.gains_done)
    # here meanwhile: the monitor's candidates
    runner.say("drawing the joint-jerk samples of the sensor-fault monitor")
    steps.candidates = runner.run_here(JerkCandidates, c, stage="monitor", order=ORDER["monitor"], weight=0.0)
    if steps.candidates is not None:
        steps.jerk_round()
    runner.run()
    return steps.r


def design_gains(A: np.ndarray, B: np.ndarray, c: DesignConfig) -> tuple[float, tuple, tuple | None]:
    """The discretisation check, K, P, ρ(A + BK), and the compensated variant's K, K_Ω, P (python-control).

    Returns
    -------
    (float, tuple, tuple or None)
        :func:`~fmus.design.pipeline.stages.check_discretisation`, :func:`~fmus.design.pipeline.stages.lqr_gains`
        and :func:`~fmus.design.pipeline.compensated.terminal_and_tube_gains`; None for the last if it
        fails (the compensated design computes them again and fails in its place).

    Raises
    ------
    DesignError
        If the discretisation check or the paper gains fail.
    """
    mismatch = check_discretisation(A, B, c.Ts)
    gains = lqr_gains(A, B, c)
    try:
        compensated = terminal_and_tube_gains(A, B, c.compensated)
    except DesignError:
        compensated = None
    return mismatch, gains, compensated


class _DesignSteps:
    """The continuations of :func:`design_steps`: they store results and add the steps that follow."""

    def __init__(self, c: DesignConfig, runner: StepRunner) -> None:
        self.c, self.runner = c, runner
        self.A, self.B = double_integrator_matrices(c.Ts)
        self.M_x, self.M_u = np.vstack([np.eye(2), np.zeros((2, 2))]), np.zeros((2, 2))
        self.centre = np.mean(np.asarray(c.polygon), axis=0)
        self.r: dict[str, Any] = {"delays": [None] * len(c.delay.loop_delays), "A": self.A, "B": self.B,
                                  "M_x": self.M_x, "M_u": self.M_u, "centre": self.centre}
        self.candidates: JerkCandidates | None = None
        self.monitor_parts: dict[str, Any] = {}
        self.waiting_for_gains: list[Callable[[], None]] = []

    def gains_done(self, result: tuple) -> None:
        """The gains are in: the tubes that waited for them."""
        self.r["c2d_mismatch"], self.r["gains"], self.r["compensated gains"] = result
        self.release_waiting()

    def release_waiting(self) -> None:
        """Once the gains and V are in, the tubes that waited for them."""
        if "gains" in self.r and "V" in self.r:
            waiting, self.waiting_for_gains = self.waiting_for_gains, []
            for action in waiting:
                action()

    def with_gains(self, action: Callable[[], None]) -> None:
        """``action()`` now if the gains and V (X̄'s tightening may need it) are in, else once they are."""
        if "gains" in self.r and "V" in self.r:
            action()
        else:
            self.waiting_for_gains.append(action)

    def store(self, name: str, result: Any) -> None:
        """X, V or U is made; U is followed by the (x̂, u) pairs of W."""
        self.r[name] = result
        if name == "V":
            self.release_waiting()
        if name == "U":
            self.runner.add(disturbance_samples, self.c, result.U, stage="W", order=ORDER["W"], weight=COST["pairs"],
                            priority=PRIORITY["sets"], then=self.pairs_placed)

    def pairs_placed(self, placed: tuple[list, int, int]) -> None:
        """Sample W, and W and V of every loop delay, in chunks of the pairs."""
        c, runner, U = self.c, self.runner, self.r["U"].U
        pairs, self.n_unplaced, self.n_inputs = placed
        previous = previous_inputs(c, U)
        runner.planned = planned_cost(c, len(pairs), len(previous))
        runner.say(f"sampling W on the real plant ({len(pairs)} samples), W and V for {len(c.delay.loop_delays)} "
                   f"loop delay(s) and the monitor's joint jerk on {runner.workers} process(es)")
        pieces = _split(pairs, CHUNKS["W"])
        joined = _Joined(len(pieces), self.w_sampled)
        for i, piece in enumerate(pieces):
            runner.add(sample_disturbances, c, piece, stage="W", order=ORDER["W"],
                       weight=len(piece) * COST["W sample"], priority=PRIORITY["W"], then=joined.store(i))
        for index, delay in enumerate(c.delay.loop_delays):
            _DelaySteps(self, index, delay, pairs, previous)

    def w_sampled(self, parts: list[ResidualSamples]) -> None:
        """W is sampled: its two tubes."""
        self.r["W"] = disturbance_result(self.c, ResidualSamples.joined(parts), self.n_unplaced, self.n_inputs)
        self.runner.say("W sampled; computing Phi_K, Xbar, Ubar, Omega and the disturbance-compensated variant's "
                        "sets")
        self.with_gains(functools.partial(self.tubes, self.r["W"].half_widths, None, ORDER["Phi"],
                                          ("Phi", "Omega", "compensated"), self.tube_done))

    def tubes(self, W_half_widths: np.ndarray, V_half_widths: np.ndarray | None, order: int,
              stages: tuple[str, str, str], store: Callable[[str, Any], None]) -> None:
        """The paper tube (Φ_K, X̄, Ū, then Ω) and the compensated variant's for W (neither needs the other).

        ``V_half_widths`` is the estimation error X̄ is tightened by under the true-state guarantee
        (None: the design's V). ``stages`` names the three steps' stages; ``store`` receives
        ``("Phi", sets)``, ``("paper", sets with omega)`` and ``("compensated", design)``.
        """
        c, r, A, B = self.c, self.r, self.A, self.B
        X, U_res, K = r["X"].X, r["U"], r["gains"][0]
        V_half_widths = r["V"].half_widths if V_half_widths is None else V_half_widths

        def phi_done(sets: dict[str, Any]) -> None:
            store("Phi", sets)
            self.runner.add(tracking_set, A, B, K, self.M_x, self.M_u, sets["Xbar"], sets["Ubar"], c.lam,
                            self.centre, stage=stages[1], order=order, weight=COST["Omega"],
                            priority=PRIORITY["tube"], then=lambda omega: store("paper", {**sets, "omega": omega}))

        self.runner.add(phi_sets, c, A, B, K, X, U_res, W_half_widths, V_half_widths, stage=stages[0],
                        order=order, weight=COST["Phi"], priority=PRIORITY["tube"], then=phi_done)
        self.runner.add(compensated_design, A, B, c.compensated, X, U_res.U, W_half_widths,
                        U_res.inner_box_half_widths, self.M_x, self.M_u, c.lam, c.epsilon, self.centre,
                        r["compensated gains"], tightening_error_box(c, V_half_widths), stage=stages[2],
                        order=order + 1, weight=COST["compensated tube"], priority=PRIORITY["tube"],
                        then=functools.partial(store, "compensated"))

    def tube_done(self, part: str, value: Any) -> None:
        """A part of the tube without delay; Ū's box is what the monitor waits for."""
        if part == "Phi":
            self.r["Ubar box"] = value["Ubar"].largest_inner_box_half_widths(np.ones(2), center=np.zeros(2))
            self.monitor_ready(ubar_box=self.r["Ubar box"])
        else:
            _tube_part(self.r, "tube", part, value)

    def jerk_round(self) -> None:
        """Evaluate the joint-jerk candidates still needed; once none is, the monitor waits for Ū only."""
        batch = self.candidates.draw()
        if not batch:
            self.monitor_ready(jerks=True)
            return
        pieces = _split(batch, CHUNKS["monitor"])

        def evaluated(parts: list[list]) -> None:
            self.candidates.evaluated([jerk for part in parts for jerk in part])
            self.jerk_round()

        joined = _Joined(len(pieces), evaluated)
        for i, piece in enumerate(pieces):
            self.runner.add(sample_joint_jerk, self.c, piece, stage="monitor", order=ORDER["monitor"],
                            weight=len(piece) * COST["jerk sample"], priority=PRIORITY["monitor"],
                            then=joined.store(i))

    def monitor_ready(self, **parts: Any) -> None:
        """The monitor's bounds once its jerks and Ū's box are in."""
        self.monitor_parts.update(parts)
        if len(self.monitor_parts) == 2:
            self.r["monitor"] = self.runner.run_here(self.candidates.bounds, self.monitor_parts["ubar_box"],
                                                     stage="monitor", order=ORDER["monitor"], weight=0.0)


class _DelaySteps:
    """The steps of loop delay ``index``: its sampling in chunks, then its two tubes."""

    def __init__(self, steps: _DesignSteps, index: int, delay: float, pairs: list, previous: np.ndarray) -> None:
        self.steps, self.index, self.delay, self.previous = steps, index, delay, previous
        self.name, self.order = f"delay {delay * 1000:g} ms", 8 + 3 * index
        pieces = _split(pairs, CHUNKS["delay"])
        joined = _Joined(len(pieces), self.sampled)
        for i, piece in enumerate(pieces):
            steps.runner.add(sample_delayed, steps.c, previous, piece, delay, stage=self.name, order=self.order,
                             weight=len(piece) * len(previous) * COST["delay sample"], priority=PRIORITY["delay"],
                             then=joined.store(i))

    def sampled(self, parts: list[ResidualSamples]) -> None:
        """W and V_d are sampled: the delay's two tubes."""
        steps = self.steps

        def tubes() -> None:   # V_d's floor is the design's V: once the gains and V are in
            self.result = delayed_result(steps.c, ResidualSamples.joined(parts),
                                         steps.n_unplaced * len(self.previous), steps.n_inputs,
                                         steps.r["V"].half_widths, self.delay)
            steps.runner.say(f"W and V for the loop delay {self.delay * 1000:g} ms sampled; computing its sets")
            steps.tubes(self.result.disturbance.half_widths, self.result.V_half_widths, self.order + 1,
                        (self.name,) * 3, self.store)

        steps.with_gains(tubes)

    def store(self, part: str, value: Any) -> None:
        """A part of the delay's tube; the delay's design once both are in."""
        if part == "Phi":
            return
        tube = _tube_part(self.steps.r, self.name + " tube", part, value)
        if tube is not None:
            self.steps.r["delays"][self.index] = DelayDesign(self.delay, self.result, tube)


def _tube_part(r: dict, key: str, part: str, value: Any) -> dict | None:
    """Store the paper tube (``part == "paper"``) or the compensated design under ``r[key]``; the tube once whole.

    The whole tube is ``rpi, Phi, KPhi, Xbar, Ubar, rpi_margins, omega, compensated``, in that order.
    """
    parts = r.setdefault(key + " parts", {})
    parts[part] = value
    if len(parts) < 2:
        return None
    r[key] = {**parts["paper"], "compensated": parts["compensated"]}
    return r[key]
