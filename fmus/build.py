"""Build the project's FMUs with pythonfmu, idempotently, into one folder.

Every FMU runs inside the importing Python interpreter, where a module name imported once
is silently reused. So each FMU gets its own names: the slave script ``fmu_<name>.py`` is
staged with its ``from fmus.X import Y`` lines rewritten to ``from fmu_<name>_lib.X import
Y``, and the run-time code it needs (the robot model, the block logic, the slave base; all
with relative imports) is copied beside it as the package ``fmu_<name>_lib``. Resources
(the controllers' ``design.json``) are embedded, so an exported FMU is self-contained.

A build is skipped when a stamp file records the same hash of all build inputs; the GUID is
derived from that hash, so it is stable per build input. Each FMU is built in a fresh
subprocess (the builder imports the slave script, which must not leak into the caller).

Command line: ``python -m fmus.build NAME OUT_DIR [RESOURCE ...]`` builds one FMU.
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
from dataclasses import dataclass
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
DEFAULT_BUILD_DIR = Path("build") / "fmus"
PROJECT_VERSION = "0.1.0"

#: Run-time code embedded in every FMU (paths relative to the ``fmus`` package).
RUNTIME_FILES: tuple[str, ...] = (
    "slave_base.py", "controller_slave.py", "plant.py", "estimator.py", "reference.py", "robot", "control",
)
#: Build-time code whose changes must rebuild every FMU.
BUILDER_FILES: tuple[str, ...] = ("build.py", "model_description.py")
#: Everything the offline design depends on (besides a user configuration file).
DESIGN_INPUTS: tuple[str, ...] = ("design", "robot", "plant.py", "estimator.py", "control/design_data.py")


#: CoSimulation flags of an FMU whose slave saves and restores its whole state
#: (``SlaveBase._get_fmu_state`` and the slave's ``get_internal_state``).
FMU_STATE = (("canGetAndSetFMUstate", True), ("canSerializeFMUstate", True))


@dataclass(frozen=True)
class FmuSpec:
    """One FMU: its model name (= class name), slave script, embedded resources, and the
    CoSimulation capability flags written into its modelDescription.xml."""

    model_name: str
    script: str
    needs_design: bool = False
    capabilities: tuple[tuple[str, bool], ...] = ()


FMU_SPECS: tuple[FmuSpec, ...] = (
    FmuSpec("Plant5R", "fmu_plant5r.py", capabilities=FMU_STATE),
    FmuSpec("TcpEstimator", "fmu_tcp_estimator.py", capabilities=FMU_STATE),
    FmuSpec("Reference", "fmu_reference.py", capabilities=FMU_STATE),
    FmuSpec("RmpcT", "fmu_rmpct.py", needs_design=True, capabilities=FMU_STATE),
    FmuSpec("Rmpc", "fmu_rmpc.py", needs_design=True, capabilities=FMU_STATE),
    FmuSpec("Ctc", "fmu_ctc.py", needs_design=True, capabilities=FMU_STATE),
)


class BuildError(RuntimeError):
    """An FMU could not be built."""


def _iter_files(path: Path):
    if path.is_dir():
        for f in sorted(path.rglob("*.py")):
            if "__pycache__" not in f.parts:
                yield f
    elif path.exists():
        yield path


def build_inputs_hash(spec: FmuSpec, resources: tuple[Path, ...] = ()) -> str:
    """SHA-256 over everything that goes into ``spec``'s FMU."""
    import pythonfmu

    digest = hashlib.sha256()
    digest.update(f"{spec}|{pythonfmu.__version__}|{PROJECT_VERSION}".encode())
    paths = [PACKAGE_DIR / "slaves" / spec.script]
    paths += [PACKAGE_DIR / name for name in RUNTIME_FILES + BUILDER_FILES]
    for base in paths:
        for f in _iter_files(base):
            digest.update(str(f.relative_to(PACKAGE_DIR)).encode())
            digest.update(f.read_bytes())
    for res in resources:
        digest.update(res.name.encode())
        digest.update(Path(res).read_bytes())
    return digest.hexdigest()


def stamp_path(out_dir: Path, spec: FmuSpec) -> Path:
    """Where the build stamp of ``spec`` is kept."""
    return Path(out_dir) / ".stamps" / f"{spec.model_name}.sha256"


def is_up_to_date(spec: FmuSpec, out_dir: Path, resources: tuple[Path, ...] = ()) -> bool:
    """True if ``spec``'s FMU in ``out_dir`` was built from the current inputs."""
    fmu = Path(out_dir) / f"{spec.model_name}.fmu"
    stamp = stamp_path(out_dir, spec)
    return fmu.exists() and stamp.exists() and stamp.read_text().strip() == build_inputs_hash(spec, resources)


def _stage(spec: FmuSpec, stage: Path, resources: tuple[Path, ...]) -> tuple[Path, Path]:
    """Copy the slave script (imports rewritten) and its run-time package into ``stage``."""
    stem = Path(spec.script).stem
    lib = f"{stem}_lib"
    source = (PACKAGE_DIR / "slaves" / spec.script).read_text()
    rewritten = re.sub(r"^from fmus\.", f"from {lib}.", source, flags=re.MULTILINE)
    if re.search(r"\bfmus\b", re.sub(r'""".*?"""', "", rewritten, flags=re.DOTALL)):
        raise BuildError(f"{spec.script}: only 'from fmus.X import Y' imports are supported")
    script = stage / spec.script
    script.write_text(rewritten)
    lib_dir = stage / lib
    lib_dir.mkdir()
    (lib_dir / "__init__.py").write_text(f'"""Run-time code of the {spec.model_name} FMU."""\n')
    for name in RUNTIME_FILES:
        src = PACKAGE_DIR / name
        if src.is_dir():
            shutil.copytree(src, lib_dir / name, ignore=shutil.ignore_patterns("__pycache__"))
        elif src.exists():
            shutil.copy2(src, lib_dir / name)
    for res in resources:
        shutil.copy2(res, stage / Path(res).name)
    return script, lib_dir


def build_one(spec: FmuSpec, out_dir: Path, resources: tuple[Path, ...] = ()) -> Path:
    """Build ``spec`` into ``out_dir`` in this process (use :func:`build_fmus` from outside).

    The FMU is assembled in a temporary folder and moved into place atomically, so a failed
    build leaves the previous FMU (or nothing) behind.
    """
    from pythonfmu import __version__ as pythonfmu_version
    from pythonfmu.builder import FmuBuilder

    from .model_description import model_description_xml

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = build_inputs_hash(spec, resources)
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
        guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"rmpct-5r:{spec.model_name}:{digest}")) + "}"
        xml = model_description_xml(
            slave, guid, f"rmpct-5r {PROJECT_VERSION} (pythonfmu {pythonfmu_version})",
            capabilities=dict(spec.capabilities))
        final_tmp = tmp / "final.fmu"
        with zipfile.ZipFile(raw) as src, zipfile.ZipFile(final_tmp, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                if item.filename != "modelDescription.xml":
                    dst.writestr(item, src.read(item.filename))
            dst.writestr("modelDescription.xml", xml)
        target = out_dir / f"{spec.model_name}.fmu"
        shutil.move(str(final_tmp), str(out_dir / f".{spec.model_name}.fmu.tmp"))
        os.replace(out_dir / f".{spec.model_name}.fmu.tmp", target)
    stamp = stamp_path(out_dir, spec)
    stamp.parent.mkdir(exist_ok=True)
    stamp.write_text(digest + "\n")
    return target


def design_inputs_hash(config: Path | None = None) -> str:
    """SHA-256 over the design code, its default configuration and ``config``."""
    digest = hashlib.sha256()
    for name in DESIGN_INPUTS:
        base = PACKAGE_DIR / name
        files = list(_iter_files(base)) + (sorted(base.glob("*.toml")) if base.is_dir() else [])
        for f in files:
            digest.update(str(f.relative_to(PACKAGE_DIR)).encode())
            digest.update(f.read_bytes())
    if config is not None:
        digest.update(Path(config).read_bytes())
    return digest.hexdigest()


def ensure_design(out_dir: Path, config: Path | None = None, force: bool = False, log=print) -> Path:
    """Run the offline design into ``out_dir/design.json`` unless it is up to date.

    The design runs in a subprocess (``python -m fmus design``) whose summary is shown only
    when ``log`` is ``print``; a failing design raises :class:`BuildError` with its message.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / "design.json"
    stamp = out_dir / ".stamps" / "design.sha256"
    if config is not None and not Path(config).is_file():
        raise BuildError(f"design configuration {config} does not exist")
    digest = design_inputs_hash(config)
    if not force and target.exists() and stamp.exists() and stamp.read_text().strip() == digest:
        log(f"  {'design':<13} up to date   {target}")
        return target
    log(f"  {'design':<13} running the offline design (about 10 s) ...")
    cmd = [sys.executable, "-m", "fmus", "design", "--out", str(target)]
    if config is not None:
        cmd += ["--config", str(config)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=_subprocess_env())
    if proc.returncode != 0:
        detail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise BuildError(f"the offline design failed: {detail.removeprefix('error: ')}")
    stamp.parent.mkdir(exist_ok=True)
    stamp.write_text(digest + "\n")
    log(f"  {'design':<13} written      {target}")
    return target


def _subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE_DIR.parent), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def spec_by_name(name: str) -> FmuSpec:
    """The spec of model ``name`` (``ValueError`` listing the known names otherwise)."""
    for spec in FMU_SPECS:
        if spec.model_name == name:
            return spec
    raise ValueError(f"unknown FMU {name!r}; known: {', '.join(s.model_name for s in FMU_SPECS)}")


def build_fmus(out_dir: Path = DEFAULT_BUILD_DIR, names: list[str] | None = None, force: bool = False,
               design_config: Path | None = None, log=print) -> list[Path]:
    """Build the FMUs ``names`` (default: all) into ``out_dir``, skipping up-to-date ones.

    The controller FMUs embed ``out_dir/design.json``, which :func:`ensure_design` first
    (re)computes when the design code or configuration changed.

    Parameters
    ----------
    out_dir : Path
        Build folder (created if missing).
    names : list of str, optional
        Model names to build.
    force : bool
        Rebuild even if up to date.
    design_config : Path, optional
        A design configuration overlaid on the defaults.
    log : callable
        Receives one progress line per FMU.

    Returns
    -------
    list of Path
        The FMU files.
    """
    out_dir = Path(out_dir)
    specs = [spec_by_name(n) for n in names] if names else list(FMU_SPECS)
    design_file = None
    if any(spec.needs_design for spec in specs):
        design_file = ensure_design(out_dir, design_config, force=force, log=log)
    paths = []
    for spec in specs:
        resources: tuple[Path, ...] = ()
        if spec.needs_design:
            resources = (Path(design_file).resolve(),)
        target = out_dir / f"{spec.model_name}.fmu"
        if not force and is_up_to_date(spec, out_dir, resources):
            log(f"  {spec.model_name:<13} up to date   {target}")
            paths.append(target)
            continue
        cmd = [sys.executable, "-m", "fmus.build", spec.model_name, str(out_dir), *map(str, resources)]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=_subprocess_env())
        if proc.returncode != 0:
            detail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise BuildError(f"building {spec.model_name} failed: {detail}")
        log(f"  {spec.model_name:<13} built        {target}")
        paths.append(target)
    return paths


def _main(argv: list[str]) -> int:
    if len(argv) < 2:
        print("usage: python -m fmus.build NAME OUT_DIR [RESOURCE ...]", file=sys.stderr)
        return 2
    spec = spec_by_name(argv[0])
    build_one(spec, Path(argv[1]), tuple(Path(r) for r in argv[2:]))
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
