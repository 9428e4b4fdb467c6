"""Interrupts held while FMU code may run (orchestrator.interrupts), raised by the master where its own code runs."""

from __future__ import annotations

import threading

import pytest

from orchestrator import interrupts
from orchestrator.master import CoSimulation

from .conftest import paper_scenario


def test_a_held_interrupt_is_raised_when_the_fmu_calls_end_and_only_once():
    with pytest.raises(KeyboardInterrupt):
        with interrupts.fmu_calls():
            with interrupts.fmu_calls():
                assert interrupts.inside_fmu_calls()
                interrupts.hold(KeyboardInterrupt("first"))
                interrupts.hold(KeyboardInterrupt("second"))  # the first held wins
                reached = True
            # the inner block's end is the master's code: raised there
    assert reached and not interrupts.inside_fmu_calls()
    interrupts.raise_held()  # nothing left


def test_a_block_that_keeps_it_held_leaves_it_to_its_caller():
    with interrupts.fmu_calls(raise_at_end=False):
        interrupts.hold(KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        interrupts.raise_held()


def test_another_threads_calls_neither_see_nor_raise_this_threads_interrupt():
    seen = {}

    def other() -> None:
        seen["inside"] = interrupts.inside_fmu_calls()
        with interrupts.fmu_calls():
            pass  # raises nothing: the interrupt is the main thread's
        seen["ended"] = True

    with pytest.raises(KeyboardInterrupt):
        with interrupts.fmu_calls():
            interrupts.hold(KeyboardInterrupt())
            thread = threading.Thread(target=other)
            thread.start()
            thread.join()
    assert seen == {"inside": False, "ended": True}


def test_an_interrupt_held_during_a_run_is_raised_at_its_next_progress_point_and_the_files_go(project_fmus):
    points = []

    def progress(k: int, n: int) -> None:
        points.append(k)
        if len(points) == 3:
            interrupts.hold(KeyboardInterrupt())  # as a signal handler does while FMU code runs

    with pytest.raises(KeyboardInterrupt):
        with CoSimulation(paper_scenario(project_fmus, stop_time=1.0), variant="ctc") as cs:
            workdir = cs.workdir
            cs.initialise()
            cs.run(progress=progress)
    assert len(points) == 3  # raised at the next point, before its progress call
    assert cs.state == "closed" and not workdir.exists()
