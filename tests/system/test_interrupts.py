"""Interrupts held while FMU code may run (orchestrator.interrupts), raised by the master where its own code runs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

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


def test_ctrl_c_is_held_inside_fmu_calls_raised_outside_and_a_second_one_at_once():
    handler = interrupts.CtrlC()
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with interrupts.fmu_calls():
            handler(signal.SIGINT, None)  # held: nothing raised inside the FMU calls
            reached.append("after the first")
            with pytest.raises(KeyboardInterrupt):
                handler(signal.SIGINT, None)  # the user insists: raised at once
            reached.append("after the second")
    assert reached == ["after the first", "after the second"] and handler.pressed == 2
    interrupts.raise_held()  # nothing is left held
    with pytest.raises(KeyboardInterrupt):  # outside FMU calls it is raised at once
        interrupts.CtrlC()(signal.SIGINT, None)


def test_ctrl_c_held_sets_its_handler_only_over_pythons_own_and_sets_it_back():
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with interrupts.ctrl_c_held() as handler:
            assert isinstance(handler, interrupts.CtrlC) and signal.getsignal(signal.SIGINT) is handler
            with interrupts.ctrl_c_held() as inner:  # another handler is set: left as it is
                assert inner is None and signal.getsignal(signal.SIGINT) is handler
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a job started with `&`
        with interrupts.ctrl_c_held() as ignored:
            assert ignored is None and signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        signal.signal(signal.SIGINT, signal.default_int_handler)
        outcome = {}

        def other() -> None:
            with interrupts.ctrl_c_held() as in_thread:  # handlers are the main thread's
                outcome["handler"] = in_thread

        thread = threading.Thread(target=other)
        thread.start()
        thread.join()
        assert outcome == {"handler": None}
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_real_ctrl_c_inside_fmu_calls_is_held_until_they_end():
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    reached = []
    try:
        with interrupts.ctrl_c_held():
            with pytest.raises(KeyboardInterrupt):
                with interrupts.fmu_calls():
                    signal.raise_signal(signal.SIGINT)  # its handler runs here, between two bytecodes
                    reached.append("after the signal")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert reached == ["after the signal"]


def test_a_run_without_progress_raises_a_held_interrupt_at_its_next_check_and_the_files_go(project_fmus,
                                                                                          monkeypatch):
    """Without a progress callback a held interrupt waited for the run's last step."""
    from orchestrator import master

    checks, running = [], []
    real = interrupts.raise_held

    def check() -> None:
        if running:  # the checks between the steps (not those of loading and initialising)
            k = running[0]._stepper.k
            checks.append(k)
            if k == 300:
                interrupts.hold(KeyboardInterrupt())  # as a signal handler does while FMU code runs
        real()

    monkeypatch.setattr(master, "INTERRUPT_CHECK_STEPS", 100)
    monkeypatch.setattr(master.interrupts, "raise_held", check)
    with pytest.raises(KeyboardInterrupt):
        with CoSimulation(paper_scenario(project_fmus), variant="ctc") as cs:
            workdir = cs.workdir
            cs.initialise()
            running.append(cs)
            cs.run()
    assert checks[:4] == [0, 100, 200, 300] and cs._stepper.k == 300
    assert cs.state == "closed" and not workdir.exists()


API_RUN = """
import os, sys
import robot_cosim as rc
try:
    rc.run(controllers=["rmpct"], fmu_dir=sys.argv[1], build=False)
    print("the run went on to its end")
except KeyboardInterrupt:
    print("interrupted")
except Exception as exc:
    print("failed:", exc)
sys.stdout.flush()
os._exit(0)  # without the teardown pythonfmu's native layer may abort in (docs/limits.md)
"""


def test_ctrl_c_ends_a_run_of_the_python_api_leaving_nothing_behind(project_fmus, tmp_path):
    """Ctrl-C during ``robot_cosim.run`` landed inside a pythonfmu FMU's Python: the run went on, or failed."""
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", API_RUN, str(project_fmus)], cwd=Path(__file__).parents[2],
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "TMPDIR": str(temporary)},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # as in a terminal
    deadline = time.monotonic() + 120
    while not list(temporary.glob("orchestrator_*")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert list(temporary.glob("orchestrator_*")), "the run ended before its working folder appeared"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert out.strip() == "interrupted", out + err
    assert not list(temporary.iterdir()), list(temporary.iterdir())
