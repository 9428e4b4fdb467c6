"""The master's tests (master_cases.py), run by pytest in a process of their own.

They load the generic fixture FMUs (built with pythonfmu's stock builder). pythonfmu 0.7 FMUs
of that kind and of the project's kind loaded in the same process corrupt the heap (seen as
aborts at interpreter exit and crashes in the garbage collector, after every test passed);
each kind on its own is stable (tests/fmus/test_repeated_loading.py). So the cases run in a
child pytest whose full output is shown on failure.
"""

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent


def _run_cases(*selection: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           str(HERE / "master_cases.py"), *selection], capture_output=True, text=True,
                          timeout=600, cwd=HERE.parents[1])
    summary = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    assert proc.returncode == 0 and " passed" in summary and "failed" not in summary, proc.stdout + proc.stderr
    return summary


def test_master_cases_pass_in_their_own_process():
    print(_run_cases("-k", "not fatal"))


def test_fatal_fmu_case_passes_in_a_process_of_its_own():
    # a Python exception inside a pythonfmu slave (fmi2Fatal) damages the process's heap, so
    # the case that provokes one on purpose gets a process to itself
    print(_run_cases("-k", "fatal"))
