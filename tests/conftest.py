"""Session fixtures shared by the test packages: the default design and the project's FMUs, made once.

The FMUs are built by the project's own command (``python -m fmus build``) in a subprocess,
exactly as a user builds them, into a build cache that outlives the session
(:data:`TEST_BUILD`): the builder rebuilds only what changed (by content hash), so a
second session starts in seconds. The default design is run once per cache state and
serves both the design tests (the :class:`~fmus.design.pipeline.run.Design` object) and the
build (its ``design.json``). Under pytest-xdist the workers share the cache: a file lock
lets one of them build while the others wait, then find it up to date.

Environment: ``RMPCT_TEST_FMU_DIR`` names the FMU folder to use instead (brought up to date
the same way); ``RMPCT_TEST_FRESH=1`` builds everything into the session's temporary
folder (no cache), as a first run on a clean machine does.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import pickle
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The design configuration of a 2 kg payload the tests and the examples share.
PAYLOAD_CONFIG = ROOT / "examples" / "payload.toml"
#: The build cache of the test sessions (under build/, which git ignores).
TEST_BUILD = ROOT / "build" / "test-cache"
#: How many designs the cache keeps (the newest; the default's and the payload's among them).
KEPT_DESIGNS = 6

#: Test modules (paths below tests/) that co-simulate whole runs, start Dask clusters or run
#: the offline design: they carry the ``slow`` marker, so ``pytest -m "not slow"`` is the
#: quick loop. The full suite (the README's command, what CI runs) runs them all.
SLOW_MODULES = (
    "system/", "export/test_ssp.py", "test_cli_bench.py", "test_cli_run.py",
    "design/test_pipeline.py", "control/test_tube_mpc.py", "analysis/test_report.py",
)

#: Fixtures that rebuild native FMUs or C hosts from their sources under the sanitizers
#: (minutes of compiling): a test that uses one is ``slow`` wherever it is.
SLOW_FIXTURES = frozenset({"sanitized", "sanitized_host"})


def pytest_collection_modifyitems(config, items):
    """Mark ``slow`` the tests of :data:`SLOW_MODULES` and those using :data:`SLOW_FIXTURES`."""
    tests = ROOT / "tests"
    for item in items:
        relative = Path(item.path).relative_to(tests).as_posix()
        if relative.startswith(SLOW_MODULES) or SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@contextlib.contextmanager
def cache_lock(name: str) -> Iterator[None]:
    """Hold the lock ``name`` of the test build cache (one holder across processes: xdist's workers)."""
    TEST_BUILD.mkdir(parents=True, exist_ok=True)
    with open(TEST_BUILD / f"{name}.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _fresh() -> bool:
    return os.environ.get("RMPCT_TEST_FRESH", "") not in ("", "0")


def cache_folder(name: str, config_path: Path) -> Path:
    """The test build cache's folder for the FMUs of ``config_path``'s design: one per configuration (its
    hash), so a changed configuration gets a folder of its own instead of one that holds another design."""
    from fmus.design.config import design_config_sha256, load_design_config

    return TEST_BUILD / f"{name}-{design_config_sha256(load_design_config(config_path))[:12]}"


def cached_design(config_path: Path | None = None):
    """The offline design of ``config_path`` (default: the defaults), run once per design code and configuration.

    The result is kept in the test build cache under the build's own digest of the design's
    inputs (:func:`fmus.builder.design_step.design_inputs_hash`): a change to the design
    code, the robot model or the configuration runs it again.
    """
    from fmus.builder.design_step import design_inputs_hash
    from fmus.design.config import design_config_sha256, load_design_config
    from fmus.design.pipeline.run import run_design

    config = load_design_config(config_path)
    digest = design_inputs_hash(design_config_sha256(config))
    store = TEST_BUILD / "designs" / f"{digest}.pickle"
    with cache_lock("design"):
        if store.is_file() and not _fresh():
            with contextlib.suppress(Exception):  # an unreadable entry (another Python, a torn file): run again
                return pickle.loads(store.read_bytes())
        design = run_design(config)
        if not _fresh():
            from orchestrator.files import write_atomic

            store.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(store, pickle.dumps(design))
            kept = sorted(store.parent.glob("*.pickle"), key=lambda f: f.stat().st_mtime, reverse=True)
            for old in kept[KEPT_DESIGNS:]:  # designs of older code: the cache stays small
                old.unlink(missing_ok=True)
        return design


@pytest.fixture(scope="session")
def default_design():
    """:func:`~fmus.design.pipeline.run.run_design` of the default configuration (once: :func:`cached_design`)."""
    return cached_design()


@pytest.fixture(scope="session")
def project_fmus(tmp_path_factory: pytest.TempPathFactory, default_design) -> Path:
    """Folder holding every FMU of the project (and the design.json they embed).

    The test build cache's folder (:data:`TEST_BUILD`), or ``RMPCT_TEST_FMU_DIR``, or with
    ``RMPCT_TEST_FRESH=1`` a fresh folder per session; the session's design is placed in it
    (:func:`fmus.builder.design_step.adopt_design`) and ``python -m fmus build`` brings the
    FMUs up to date.
    """
    from fmus.builder.design_step import adopt_design

    cache = os.environ.get("RMPCT_TEST_FMU_DIR")
    if _fresh():
        out = tmp_path_factory.mktemp("project_fmus")
    else:
        out = Path(cache).resolve() if cache else TEST_BUILD / "fmus"
    with cache_lock("fmus"):
        adopt_design(out, default_design)
        proc = subprocess.run([sys.executable, "-m", "fmus", "build", "--out", str(out)],
                              cwd=ROOT, capture_output=True, text=True, timeout=900)
    if proc.returncode != 0:
        pytest.fail(f"python -m fmus build failed:\n{proc.stdout}\n{proc.stderr}")
    return out


@pytest.fixture(scope="session")
def payload_fmus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A build folder of the payload's design (:data:`PAYLOAD_CONFIG`) with its Plant5R of both kinds.

    The offline design for the payload runs once per cache state, here; the tests that need
    more of its FMUs build them into this folder (the design then up to date).
    """
    from fmus.builder import build_fmus
    from fmus.builder.design_step import adopt_design

    out = (tmp_path_factory.mktemp("payload") if _fresh() else cache_folder("payload", PAYLOAD_CONFIG)) / "fmus"
    with cache_lock("payload"):
        adopt_design(out, cached_design(PAYLOAD_CONFIG), PAYLOAD_CONFIG.name)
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
# without the teardown, keeping pytest's exit status. docs/other-tools.md and docs/limits.md
# describe the native issue.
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
