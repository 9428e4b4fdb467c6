"""SIGTERM and Ctrl-C (SIGINT) end a command with 143 and 130, leaving nothing behind.

A signal's exception raised inside a pythonfmu FMU's own Python is swallowed by its C++ layer;
the command line holds it while FMU code may run and the master raises it where its own code
runs (:mod:`orchestrator.interrupts`).
"""

import os
import signal
import subprocess
import sys
import time

import pytest

from tests.test_cli_run import ROOT


@pytest.mark.parametrize("signum, code, last_line", [
    (signal.SIGTERM, 143, "error: terminated (SIGTERM); what the command had begun to write was removed"),
    (signal.SIGINT, 130, "error: interrupted")], ids=["SIGTERM", "SIGINT"])
def test_a_signal_ends_a_run_with_its_code_leaving_nothing_behind(project_fmus, tmp_path, signum, code, last_line):
    """A run killed by SIGTERM left its orchestrator_* working folder in TMPDIR; either signal, landing inside a
    pythonfmu FMU's own Python, was swallowed there by its C++ layer, and the run went on (exit 0)."""
    temporary, out = tmp_path / "tmp", tmp_path / "results"
    temporary.mkdir()
    args = [sys.executable, "-m", "orchestrator", "run", "--controller", "rmpct", "--out", str(out), "--fmu-dir",
            str(project_fmus), "--no-build"]
    proc = subprocess.Popen(args, cwd=ROOT, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "TMPDIR": str(temporary)},  # Ctrl-C as in a terminal, not as in `&`:
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not list(temporary.glob("orchestrator_*")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert list(temporary.glob("orchestrator_*")), "the run ended before its working folder appeared"
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert err.strip().splitlines()[-1] == last_line, err
    assert not list(temporary.iterdir()), list(temporary.iterdir())
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["tmp"]


def test_a_ctrl_c_an_fmu_caught_in_its_own_python_still_ends_the_command_as_interrupted(monkeypatch, capsys):
    """A second Ctrl-C swallowed in an FMU's Python makes the FMU fail: the command reports the interruption (130),
    and Python's own handler is set again when the command ends."""
    import argparse

    from orchestrator.errors import OrchestratorError
    from robot_cosim import cli

    def command(args):
        handler = signal.getsignal(signal.SIGINT)  # what main() set for the command
        assert handler is not signal.default_int_handler
        try:
            handler(signal.SIGINT, None)  # outside FMU calls: raised in the slave's Python
        except KeyboardInterrupt:
            pass  # pythonfmu's C++ catches the slave's exception and fails the call
        raise OrchestratorError("component 'plant': fmi2DoStep failed")

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        monkeypatch.setattr(cli, "check_arguments", lambda args: None)
        monkeypatch.setattr(cli, "build_parser", lambda: type("Parser", (), {
            "parse_args": staticmethod(lambda argv: argparse.Namespace(handler=command))})())
        assert cli.main([]) == 130
        assert capsys.readouterr().err.strip() == "error: interrupted"
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_sigterm_an_fmu_caught_in_its_own_python_still_ends_the_command_as_terminated(monkeypatch, capsys):
    """SIGTERM during a pythonfmu FMU's instantiation is raised in the slave's Python, which pythonfmu catches:
    the master then reports the FMU's failure, and the command reports the termination (exit 143)."""
    import argparse

    from orchestrator.errors import OrchestratorError
    from robot_cosim import cli

    def command(args):
        try:
            cli._terminated(signal.SIGTERM, None)  # what the signal does inside the slave's Python
        except cli.Terminated:
            pass  # pythonfmu's C++ catches the slave's exception and fails fmi2Instantiate
        raise OrchestratorError("component 'reference': fmi2Instantiate failed (Failed to instantiate model)")

    monkeypatch.setattr(cli, "_terminated_at", [])
    monkeypatch.setattr(cli.signal, "signal", lambda *args: None)  # this process keeps its handlers
    monkeypatch.setattr(cli, "check_arguments", lambda args: None)
    monkeypatch.setattr(cli, "build_parser", lambda: type("Parser", (), {
        "parse_args": staticmethod(lambda argv: argparse.Namespace(handler=command))})())
    assert cli.main([]) == 143
    assert capsys.readouterr().err.strip() == ("error: terminated (SIGTERM); what the command had begun to "
                                               "write was removed")


def test_sigterm_while_fmu_code_may_run_is_raised_by_the_master_after_it():
    """Raised inside a pythonfmu callback, SIGTERM's exception was swallowed there and the run ended with 0."""

    from orchestrator import interrupts
    from robot_cosim import cli

    previous = signal.getsignal(signal.SIGTERM)
    reached = []
    try:
        with pytest.raises(cli.Terminated):
            with interrupts.fmu_calls():
                cli._terminated(signal.SIGTERM, None)  # held: nothing raised inside the FMU calls
                reached.append("after the signal")
        assert reached == ["after the signal"] and not interrupts.inside_fmu_calls()
        with pytest.raises(cli.Terminated):  # outside FMU calls it is raised at once
            cli._terminated(signal.SIGTERM, None)
        interrupts.raise_held()  # nothing is left held
    finally:
        signal.signal(signal.SIGTERM, previous)
        cli._terminated_at.clear()


INTERRUPTED_IMPORT = """
import builtins, runpy
real_import = builtins.__import__

def interrupted(name, *args, **kwargs):
    if name == "robot_cosim.cli":  # Ctrl-C while the command line's modules import
        raise KeyboardInterrupt
    return real_import(name, *args, **kwargs)

builtins.__import__ = interrupted
runpy.run_module("orchestrator", run_name="__main__")
"""


def test_ctrl_c_while_the_command_line_imports_is_one_line_and_130_not_a_traceback():
    proc = subprocess.run([sys.executable, "-c", INTERRUPTED_IMPORT], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip() == "error: interrupted"


def test_ctrl_c_during_a_build_is_one_line_and_130_leaving_only_whole_fmus(project_fmus, tmp_path):
    import shutil
    import zipfile

    out, temporary = tmp_path / "fmus", tmp_path / "tmp"
    shutil.copytree(project_fmus, out, ignore=shutil.ignore_patterns("*.fmu"))  # the design kept: FMUs to build
    temporary.mkdir()
    before = {p for p in out.rglob("*") if p.is_file()}
    proc = subprocess.Popen([sys.executable, "-u", "-m", "fmus", "build", "--out", str(out), "--force", "--kind",
                             "python"], cwd=ROOT, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "TMPDIR": str(temporary)}, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    for line in proc.stdout:  # the first FMU built, six more under way
        if " built " in line:
            break
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the build's own processes too
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "error: interrupted", err
    for new in {p for p in out.rglob("*") if p.is_file()} - before:  # whole FMUs, or nothing
        assert new.suffix == ".fmu" and zipfile.ZipFile(new).testzip() is None, new
    assert not list(temporary.iterdir())
