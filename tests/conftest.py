"""Session fixtures shared by the test packages: the project's FMUs, built once.

The FMUs are built by the project's own command (``python -m fmus build``) in a subprocess
into a session folder, exactly as a user builds them.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The design configuration of a 2 kg payload the tests and the examples share.
PAYLOAD_CONFIG = ROOT / "examples" / "payload.toml"

#: Test modules (paths below tests/) that co-simulate whole runs, start Dask clusters or run
#: the offline design: they carry the ``slow`` marker, so ``pytest -m "not slow"`` is the
#: quick loop. The full suite (the README's command, what CI runs) runs them all.
SLOW_MODULES = (
    "system/", "export/test_ssp.py", "test_cli_bench.py", "test_cli_run.py",
    "design/test_pipeline.py", "control/test_tube_mpc.py", "analysis/test_report.py",
)


def pytest_collection_modifyitems(config, items):
    """Mark the tests of :data:`SLOW_MODULES` ``slow``."""
    tests = ROOT / "tests"
    for item in items:
        relative = Path(item.path).relative_to(tests).as_posix()
        if relative.startswith(SLOW_MODULES):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def project_fmus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder holding every FMU of the project (and the design.json they embed).

    A fresh folder per session; with ``RMPCT_TEST_FMU_DIR`` set, that folder instead, brought
    up to date by the same command (which rebuilds only what changed: a build cache across
    sessions).
    """
    import os

    cache = os.environ.get("RMPCT_TEST_FMU_DIR")
    out = Path(cache).resolve() if cache else tmp_path_factory.mktemp("project_fmus")
    proc = subprocess.run([sys.executable, "-m", "fmus", "build", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        pytest.fail(f"python -m fmus build failed:\n{proc.stdout}\n{proc.stderr}")
    return out


@pytest.fixture(scope="session")
def payload_fmus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A build folder of the payload's design (:data:`PAYLOAD_CONFIG`) with its Plant5R of both kinds.

    The offline design for the payload runs once per session, here; the tests that need more
    of its FMUs build them into this folder (the design then up to date).
    """
    from fmus.builder import build_fmus

    out = tmp_path_factory.mktemp("payload") / "fmus"
    build_fmus(out, names=["Plant5R"], design_config=PAYLOAD_CONFIG, log=lambda _: None, kind="all")
    return out


@pytest.fixture(params=["python", "native"])
def fmus_of_each_kind(request, project_fmus: Path) -> Path:
    """The folder of the pythonfmu FMUs, then that of the native ones: a test of a block runs on both.

    Only for blocks with a native build (``fmus.builder.native_fmu.NATIVE_MODELS``).
    """
    from fmus.builder import native_dir

    return project_fmus if request.param == "python" else native_dir(project_fmus)


@contextlib.contextmanager
def fmu_instance(fmu_dir: Path, model: str, tmp_path: Path, parameters: dict | None = None,
                 initialise: bool = True, name: str | None = None):
    """An initialised instance of ``model`` through the FMI interface (closed on exit)."""
    from orchestrator.fmu import FMUInstance

    inst = FMUInstance(fmu_dir / f"{model}.fmu", name or model.lower(), tmp_path / f"unzip_{name or model}")
    try:
        inst.setup_experiment(0.0)
        if parameters:
            inst.set_parameters(parameters)
        if initialise:
            inst.enter_initialization_mode()
            inst.exit_initialization_mode()
        yield inst
    finally:
        inst.close()


# pythonfmu 0.7's native layer leaves the interpreter's heap in a state that glibc's free()
# may reject while the interpreter tears down ("corrupted double-linked list" and the like,
# after every test has passed and been reported; seen more often after FMUs logged errors
# during initialisation). The results are complete by then, so the test process ends
# without the teardown, keeping pytest's exit status. docs/other-tools.md and the README's
# "Known limits" describe the native issue.
@pytest.hookimpl(tryfirst=True)
def pytest_sessionfinish(session, exitstatus):
    session.config._final_exit_status = int(exitstatus)


@pytest.hookimpl(tryfirst=True)
def pytest_unconfigure(config):
    status = getattr(config, "_final_exit_status", None)
    if status is not None and not hasattr(config, "workerinput"):
        import os

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
