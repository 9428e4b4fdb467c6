"""One pythonfmu FMU: staged with unique module names, built, described, moved into place.

Every pythonfmu FMU runs inside the importing Python interpreter, where a module name
imported once is silently reused. So each FMU gets its own names: the slave script
``fmu_<name>.py`` is staged with its ``from fmus.runtime.X import Y`` lines rewritten to
``from fmu_<name>_lib.X import Y``, and the run-time code (``fmus/runtime/`` without the
slave scripts; relative imports only) is copied beside it as the package ``fmu_<name>_lib``.
Resources (every FMU's ``design.json``) are embedded, so an FMU is self-contained, and the
model description records the embedded design's identity (:mod:`.design_identity`).

A build is skipped when a stamp file records the same hash of all build inputs; the GUID is
derived from that hash, so it is stable per build input. :func:`build_in_subprocess` builds
in a fresh interpreter (the builder imports the slave script, which must not leak into the
caller): ``python -m fmus.builder.pythonfmu_fmu NAME OUT_DIR [RESOURCE ...]``.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

from .specs import BUILDER_DIR, RUNTIME_DIR, SLAVES_DIR, BuildError, FmuSpec, spec_by_name

PROJECT_VERSION = "0.1.0"


def python_files(path: Path) -> Iterator[Path]:
    """The ``.py`` files of ``path`` (a folder, recursively and sorted, or one file)."""
    if path.is_dir():
        for f in sorted(path.rglob("*.py")):
            if "__pycache__" not in f.parts:
                yield f
    elif path.exists():
        yield path


def hash_files(digest, paths: list[Path], root: Path) -> None:
    """Feed every file of ``paths`` (relative name, then content) into ``digest``."""
    for f in paths:
        digest.update(str(f.relative_to(root)).encode())
        digest.update(f.read_bytes())


def build_inputs_hash(spec: FmuSpec, resources: tuple[Path, ...] = ()) -> str:
    """SHA-256 over everything that goes into ``spec``'s FMU.

    That is the spec, the pythonfmu and project versions, the run-time code (the other
    slave scripts excepted), the builder and the resources.
    """
    import pythonfmu

    digest = hashlib.sha256()
    digest.update(f"{spec}|{pythonfmu.__version__}|{PROJECT_VERSION}".encode())
    runtime = [f for f in python_files(RUNTIME_DIR) if f.parent != SLAVES_DIR or f == spec.script_path]
    hash_files(digest, runtime + list(python_files(BUILDER_DIR)), RUNTIME_DIR.parent)
    hash_resources(digest, resources)
    return digest.hexdigest()


def hash_resources(digest, resources: tuple[Path, ...]) -> None:
    """Feed each embedded resource's name and content into ``digest``."""
    for res in resources:
        digest.update(res.name.encode())
        digest.update(Path(res).read_bytes())


def stamp_matches(fmu: Path, stamp: Path, digest: Callable[[], str]) -> bool:
    """Whether ``fmu`` exists and ``stamp`` records ``digest()``, the hash of its current inputs."""
    return fmu.exists() and stamp.exists() and stamp.read_text().strip() == digest()


def stamp_path(out_dir: Path, spec: FmuSpec) -> Path:
    """Where the build stamp of ``spec`` is kept in ``out_dir``."""
    return Path(out_dir) / ".stamps" / f"{spec.model_name}.sha256"


def is_up_to_date(spec: FmuSpec, out_dir: Path, resources: tuple[Path, ...] = ()) -> bool:
    """Whether ``spec``'s FMU in ``out_dir`` was built from the current inputs."""
    return stamp_matches(Path(out_dir) / f"{spec.model_name}.fmu", stamp_path(out_dir, spec),
                         lambda: build_inputs_hash(spec, resources))


def _stage(spec: FmuSpec, stage: Path, resources: tuple[Path, ...]) -> tuple[Path, Path]:
    """Copy the slave script (imports rewritten) and its run-time package into ``stage``."""
    stem = Path(spec.script).stem
    lib = f"{stem}_lib"
    source = spec.script_path.read_text()
    rewritten = re.sub(r"^from fmus\.runtime\.", f"from {lib}.", source, flags=re.MULTILINE)
    if re.search(r"\bfmus\b", re.sub(r'""".*?"""', "", rewritten, flags=re.DOTALL)):
        raise BuildError(f"{spec.script}: only 'from fmus.runtime.X import Y' imports are supported")
    script = stage / spec.script
    script.write_text(rewritten)
    lib_dir = stage / lib
    shutil.copytree(RUNTIME_DIR, lib_dir, ignore=shutil.ignore_patterns("__pycache__", SLAVES_DIR.name))
    (lib_dir / "__init__.py").write_text(f'"""Run-time code of the {spec.model_name} FMU."""\n')
    for res in resources:
        shutil.copy2(res, stage / Path(res).name)
    return script, lib_dir


def check_slave_design(spec: FmuSpec, slave) -> None:
    """Refuse a slave instance that could not read its embedded design.

    The plant and the estimator do not raise when ``design.json`` is missing or malformed
    (they fail their initialisation instead, an FMI status); at build time that is an error.

    Raises
    ------
    BuildError
        Naming the model and the problem (the slave's ``design_problem``).
    """
    problem = getattr(slave, "design_problem", None)
    if problem:
        raise BuildError(f"{spec.model_name}: {problem}")


def build_one(spec: FmuSpec, out_dir: Path, resources: tuple[Path, ...] = ()) -> Path:
    """Build ``spec`` into ``out_dir`` in this process (from outside: :func:`build_in_subprocess`).

    The FMU is assembled in a temporary folder and moved into place atomically, so a failed
    build leaves the previous FMU (or nothing) behind.

    Parameters
    ----------
    spec : FmuSpec
        The FMU to build.
    out_dir : Path
        The build folder (created if missing).
    resources : tuple of Path
        Files embedded in the FMU's ``resources/`` folder.

    Returns
    -------
    Path
        The FMU file.
    """
    from pythonfmu import __version__ as pythonfmu_version
    from pythonfmu.builder import FmuBuilder

    from .design_identity import resources_design_identity
    from .model_description import model_description_xml

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = build_inputs_hash(spec, resources)
    design = resources_design_identity(resources)
    with tempfile.TemporaryDirectory(prefix=f"build_{spec.model_name}_") as tmp:
        tmp = Path(tmp)
        stage = tmp / "stage"
        stage.mkdir()
        script, lib_dir = _stage(spec, stage, resources)
        raw = FmuBuilder.build_FMU(script, dest=tmp / f"{spec.model_name}.fmu",
                                   project_files=[lib_dir, *(stage / Path(r).name for r in resources)])
        slave_class = getattr(sys.modules[script.stem], spec.model_name)
        if "__init__" not in vars(slave_class):
            # pythonfmu 0.7's loader over-releases the slave module when the class inherits
            # its __init__: the second instance in a process then finds a freed module.
            raise BuildError(f"{spec.script}: class {spec.model_name} must define its own __init__ "
                             f"(pythonfmu 0.7 cannot load it twice in one process otherwise)")
        slave = slave_class(instance_name="modelDescription", resources=str(stage))
        check_slave_design(spec, slave)
        guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"rmpct-5r:{spec.model_name}:{digest}")) + "}"
        xml = model_description_xml(
            slave, guid, f"rmpct-5r {PROJECT_VERSION} (pythonfmu {pythonfmu_version})",
            capabilities=dict(spec.capabilities), design=design)
        final = tmp / "final.fmu"
        with zipfile.ZipFile(raw) as src, zipfile.ZipFile(final, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                if item.filename != "modelDescription.xml":
                    dst.writestr(item, src.read(item.filename))
            dst.writestr("modelDescription.xml", xml)
        target = out_dir / f"{spec.model_name}.fmu"
        moving = out_dir / f".{spec.model_name}.fmu.tmp"
        shutil.move(str(final), str(moving))  # the temporary folder may be on another file system
        os.replace(moving, target)
    stamp = stamp_path(out_dir, spec)
    stamp.parent.mkdir(exist_ok=True)
    stamp.write_text(digest + "\n")
    return target


def subprocess_env() -> dict[str, str]:
    """The environment of this process, with the project's folder first on ``PYTHONPATH``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(RUNTIME_DIR.parents[1]), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def run_python_module(module: str, args: list[str], what: str) -> subprocess.CompletedProcess:
    """Run ``python -m module args`` in a fresh interpreter.

    Its temporary files go to a folder of its own, removed here when it has ended, however it
    ended: a build that Ctrl-C interrupts while it removes its own leaves nothing behind.

    Raises
    ------
    BuildError
        ``"<what> failed: <last line of its stderr>"`` if it exits non-zero.
    """
    with tempfile.TemporaryDirectory(prefix="rmpct-build-") as scratch:
        proc = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True,
                              env={**subprocess_env(), "TMPDIR": scratch})
    if proc.returncode != 0:
        detail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise BuildError(f"{what} failed: {detail.removeprefix('error: ')}")
    return proc


def build_in_subprocess(spec: FmuSpec, out_dir: Path, resources: tuple[Path, ...] = ()) -> Path:
    """:func:`build_one` in a fresh interpreter; returns the FMU file.

    Raises
    ------
    BuildError
        If the build fails (the message ends with the build's last error line).
    """
    run_python_module(__name__, [spec.model_name, str(out_dir), *map(str, resources)],
                      f"building {spec.model_name}")
    return Path(out_dir) / f"{spec.model_name}.fmu"


def _main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(f"usage: python -m {__name__} NAME OUT_DIR [RESOURCE ...]", file=sys.stderr)
        return 2
    try:
        build_one(spec_by_name(argv[0]), Path(argv[1]), tuple(Path(r) for r in argv[2:]))
    except (BuildError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
