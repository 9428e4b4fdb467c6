"""The design on worker processes gives the serial design's results: the runner, the LP shortcuts, the draws."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import linprog

from fmus.design.config import DesignError, load_design_config
from fmus.design.monitor_bounds import JerkCandidates
from fmus.design.pipeline.parallel import StepRunner
from fmus.design.pipeline.run import design_document, run_design
from fmus.design.planar import polygon_polytope
from fmus.design.sets.lp import WarmMaximizer, maximize_linear

COARSE = {"sampling.disturbance_grid": [3, 3], "sampling.disturbance_velocity_grid": 3,
          "sampling.input_grid": [11, 9], "monitor.jerk_samples": 400}


def _square(x: float) -> float:
    return x * x


def _fail_at(x: float) -> float:
    if x >= 3:
        raise DesignError(f"step {x} fails")
    return x


@pytest.mark.parametrize("workers", [1, 2])
def test_runner_collects_in_order_and_continues(workers):
    results: dict[int, float] = {}
    runner = StepRunner(workers, lambda share, message: None, planned=10.0)

    def then(i):
        def store(value):
            results[i] = value
            if i == 0:  # a continuation may queue more steps
                runner.add(_square, 10.0, stage="more", order=1, weight=1.0, then=then(10))
        return store

    for i in range(6):
        runner.add(_square, float(i), stage="squares", order=0, weight=1.0, priority=-i, then=then(i))
    runner.run()
    assert results == {i: float(i * i) for i in (*range(6), 10)}
    assert runner.done_weight == 7.0 and set(runner.seconds) == {"squares", "more"}


@pytest.mark.parametrize("workers", [1, 2])
def test_runner_raises_the_earliest_failure_and_drops_later_steps(workers):
    ran = []
    runner = StepRunner(workers, lambda share, message: None, planned=1.0)
    for x in (5.0, 3.0, 1.0, 4.0):  # the orders 5, 3, 1, 4: the failures of order 3 and later
        runner.add(_fail_at, x, stage="s", order=int(x), weight=0.0, then=ran.append)
    with pytest.raises(DesignError, match="step 3.0 fails"):
        runner.run()
    assert 1.0 in ran and 4.0 not in ran and 5.0 not in ran


def test_direct_highs_is_linprog_bit_for_bit():
    rng = np.random.default_rng(3)
    statuses = set()
    for k in range(300):
        n, m = int(rng.integers(2, 6)), int(rng.integers(1, 40))
        H = rng.normal(size=(m, n)) * (rng.random((m, n)) < 0.7)
        h = rng.normal(size=m) + (1.5 if k % 3 else -0.3)
        c = rng.normal(size=n)
        status, value, z = maximize_linear(c, H, h)
        statuses.add(status)
        norms = np.linalg.norm(H, axis=1)
        if np.any(h[norms == 0.0] < 0.0):
            assert status == "infeasible"
            continue
        if not np.any(norms > 0.0):  # no constraint: linprog itself
            continue
        H_unit, h_unit = H[norms > 0] / norms[norms > 0, None], h[norms > 0] / norms[norms > 0]
        scale = float(np.max(np.abs(h_unit))) or 1.0
        reference = linprog(-c, A_ub=H_unit, b_ub=h_unit / scale, bounds=[(None, None)] * n, method="highs",
                            options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
        assert status == {0: "optimal", 2: "infeasible", 3: "unbounded"}[reference.status]
        if status == "optimal":
            assert np.array_equal(z, scale * reference.x) and value == float(c @ (scale * reference.x))
    assert statuses == {"optimal", "infeasible", "unbounded"}


def test_warm_decisions_are_those_of_a_fresh_solve():
    rng = np.random.default_rng(4)
    H = np.vstack([np.eye(4), -np.eye(4), rng.normal(size=(30, 4))])
    h = np.concatenate([np.ones(8), rng.uniform(0.5, 2.0, 30)])
    warm = WarmMaximizer(H, h)
    for _ in range(3):
        for row in rng.normal(size=(40, 4)):
            row /= np.linalg.norm(row)
            _, value, _ = maximize_linear(row, warm.H, warm.h)
            for threshold in (value - 0.1, value + 0.1):
                assert warm.exceeds(row, threshold) == (value > threshold)
        extra = rng.normal(size=(5, 4))
        warm.add_rows(extra, np.full(5, 0.8))
    before = warm.fallbacks
    row = np.array([1.0, 0.0, 0.0, 0.0])
    _, value, _ = maximize_linear(row, warm.H, warm.h)
    assert warm.exceeds(row, value + 1e-9) is False and warm.fallbacks == before + 1  # at the threshold: a fresh LP


def _sequential_draws(config, count):
    """The joint-jerk candidates as drawn one call per number (the monitor's original formulation)."""
    rng = np.random.default_rng(config.monitor.seed)
    polygon = np.asarray(config.polygon, dtype=float)
    region = polygon_polytope(polygon)
    low, high = polygon.min(axis=0), polygon.max(axis=0)
    out = []
    while len(out) < count:
        position = rng.uniform(low, high)
        if not region.contains(position, tol=0.0):
            continue
        velocity = rng.uniform(-config.speed_max, config.speed_max, 2)
        tau = rng.uniform(-config.tau_max, config.tau_max, 2)
        faces = rng.random(4) < 1.0 / 3.0
        velocity = np.where(faces[:2], np.sign(velocity) * config.speed_max, velocity)
        tau = np.where(faces[2:], np.sign(tau) * config.tau_max, tau)
        out.append(((*position.tolist(), *velocity.tolist()), tuple(tau.tolist())))
    return out


def test_jerk_candidates_are_the_sequential_draws_in_rounds():
    config = load_design_config(overrides={"monitor.jerk_samples": 3000, "monitor.seed": 11})
    candidates = JerkCandidates(config)
    first = candidates.draw()
    candidates.evaluated([1.0] * (len(first) - 700) + [None] * 700)  # 700 could not be evaluated
    second = candidates.draw()
    assert len(first) == 3000 and len(second) == 700
    assert first + second == _sequential_draws(config, 3700)


@pytest.mark.slow
def test_design_is_the_same_for_any_number_of_workers():
    config = load_design_config(overrides=COARSE)
    documents = []
    for workers in (1, 2):
        document = design_document(run_design(config, workers=workers))
        document["info"].pop("timings_s")
        documents.append(json.dumps(document))
    assert documents[0] == documents[1]
