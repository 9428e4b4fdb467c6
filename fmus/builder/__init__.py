"""The FMU builder: the pythonfmu FMUs of ``fmus/runtime/`` and the design they embed.

- :mod:`.specs`: which FMUs there are (:data:`FMU_SPECS`) and where their code lives;
- :mod:`.pythonfmu_fmu`: one pythonfmu FMU, staged under module names of its own;
- :mod:`.model_description`: a complete modelDescription.xml written from the slave;
- :mod:`.native_fmu`: one native FMU, compiled from the C sources of ``fmus/native/``;
- :mod:`.design_step`: ``design.json`` as a build step;
- :mod:`.design_identity`: the design an FMU was built for, recorded in its model
  description (:func:`~.design_identity.fmu_design_identity` reads it back).

The pythonfmu FMUs go into the build folder, the native ones into its ``native/`` folder
(:func:`native_dir`), under the same file names.

:func:`build_fmus` is what ``python -m fmus build`` and the application call.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

from .design_step import ensure_design
from .pythonfmu_fmu import build_in_subprocess, is_up_to_date
from .specs import FMU_SPECS, RUNTIME_DIR, SLAVES_DIR, BuildError, FmuSpec, spec_by_name

__all__ = ["DEFAULT_BUILD_DIR", "FMU_SPECS", "KINDS", "RUNTIME_DIR", "SLAVES_DIR", "BuildError", "FmuSpec",
           "build_fmus", "design_build_dir", "ensure_design", "native_dir", "spec_by_name"]

DEFAULT_BUILD_DIR = Path("build") / "fmus"


def design_build_dir(design_config: Path | None) -> Path:
    """The build folder of a design (a folder holds one design).

    :data:`DEFAULT_BUILD_DIR` for the default design, ``build/fmus-<12 hex of its
    config_sha256>`` for a design configuration.

    Raises
    ------
    BuildError
        If the configuration does not exist or is invalid.
    """
    if design_config is None:
        return DEFAULT_BUILD_DIR
    from .design_step import config_identity

    return DEFAULT_BUILD_DIR.with_name(f"{DEFAULT_BUILD_DIR.name}-{config_identity(Path(design_config))[0][:12]}")
#: The kinds of FMU: ``python`` (pythonfmu), ``native`` (C), ``all`` (both).
KINDS = ("python", "native", "all")


def native_dir(out_dir: Path) -> Path:
    """The folder of the native FMUs of the build folder ``out_dir``."""
    return Path(out_dir) / "native"


def daqp_problem(kind: str, log: Callable[[str], object]) -> str:
    """``""`` if DAQP's sources can be had; else, for ``kind="all"``, the reason, logged in one line.

    Raises
    ------
    BuildError
        For ``kind="native"``: the native MPCs cannot be built without them.
    """
    from .daqp_source import daqp_sdist

    try:
        daqp_sdist()
    except BuildError as exc:
        if kind == "native":
            raise
        log(f"  native MPC FMUs not built: {exc}")
        return str(exc)
    return ""


def build_fmus(out_dir: Path = DEFAULT_BUILD_DIR, names: list[str] | None = None, force: bool = False,
               design_config: Path | None = None, log: Callable[[str], object] = print,
               kind: str = "python") -> list[Path]:
    """Build the FMUs ``names`` (default: all) of ``kind`` into ``out_dir``, skipping up-to-date ones.

    Every FMU embeds ``out_dir/design.json``, which :func:`ensure_design` first
    (re)computes when the design code changed (a folder keeps its design: one of another
    configuration is refused), and records its identity in its model description; a
    changed ``design.json`` rebuilds every FMU (its content is a build input). Native FMUs are built for
    every block (:data:`~.native_fmu.NATIVE_MODELS`), the MPCs with DAQP's C sources
    (:mod:`.daqp_source`). Without a C compiler ``kind="all"`` builds the pythonfmu FMUs and
    says in one log line that the native ones are not built, and without DAQP's sources (no
    network, no ``RMPCT_DAQP_SDIST``) the same of the native MPCs; ``kind="native"`` raises.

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
    kind : str
        One of :data:`KINDS`.

    Returns
    -------
    list of Path
        The FMU files.

    Raises
    ------
    BuildError
        If a name or the kind is unknown, the design fails, an FMU cannot be built, or
        ``kind="native"`` finds no C compiler or no DAQP sources.
    """
    from .native_fmu import NATIVE_MODELS, build_native, compiler, native_is_up_to_date

    if kind not in KINDS:
        raise BuildError(f"unknown FMU kind {kind!r}; known: {', '.join(KINDS)}")
    out_dir = Path(out_dir)
    try:
        specs = [spec_by_name(n) for n in names] if names else list(FMU_SPECS)
    except ValueError as exc:
        raise BuildError(str(exc)) from None
    if kind == "native":
        compiler()  # one line naming what is missing, before anything (the design included) is made
    elif kind == "all":
        try:
            compiler()
        except BuildError as exc:  # the pythonfmu FMUs all the same, and one line on what is missing
            log(f"  native FMUs not built: {exc}")
            kind = "python"
    design_file = None
    if any(spec.needs_design for spec in specs):
        design_file = ensure_design(out_dir, design_config, force=force, log=log)
    paths: list[Path] = []
    builds: list[tuple[Callable[[], object], str]] = []  # (the build, its log line), in build order
    pending_daqp = []  # native MPCs to build, once DAQP's sources are known to be there
    for spec in specs:
        resources = (Path(design_file).resolve(),) if spec.needs_design else ()
        if kind in ("python", "all"):
            target = out_dir / f"{spec.model_name}.fmu"
            paths.append(target)
            if not force and is_up_to_date(spec, out_dir, resources):
                log(f"  {spec.model_name:<13} up to date   {target}")
            else:
                builds.append((functools.partial(build_in_subprocess, spec, out_dir, resources),
                               f"  {spec.model_name:<13} built        {target}"))
        if kind in ("native", "all"):
            folder = native_dir(out_dir)
            target = folder / f"{spec.model_name}.fmu"
            if not force and native_is_up_to_date(spec, folder, resources):
                log(f"  {spec.model_name:<13} up to date   {target}")
                paths.append(target)
                continue
            build = (functools.partial(build_native, spec, folder, resources),
                     f"  {spec.model_name:<13} built        {target}")
            if NATIVE_MODELS[spec.model_name].daqp:
                pending_daqp.append((spec.model_name, target, build))
            else:
                builds.append(build)
            paths.append(target)
    if pending_daqp:
        if daqp_problem(kind, log):  # one line, once
            for name, target, _ in pending_daqp:
                paths.remove(target)
                log(f"  {name:<13} native       not built (pythonfmu only)")
        else:
            builds += [build for _, _, build in pending_daqp]
    _run_builds(builds, log)
    return paths


def build_jobs() -> int:
    """How many FMUs are built at once: ``RMPCT_BUILD_JOBS``, else the processors this process may use."""
    import os

    value = os.environ.get("RMPCT_BUILD_JOBS", "")
    if value.strip():
        try:
            jobs = int(value)
        except ValueError:
            raise BuildError(f"RMPCT_BUILD_JOBS must be a whole number of parallel builds, got {value!r}") from None
        if jobs < 1:
            raise BuildError(f"RMPCT_BUILD_JOBS must be at least 1, got {jobs}")
        return jobs
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def _run_builds(builds: list[tuple[Callable[[], object], str]], log: Callable[[str], object]) -> None:
    """Run the builds, :func:`build_jobs` at once, logging each line as its build ends.

    Each build writes its own FMU atomically. The pythonfmu builds run in interpreters of
    their own and the native ones mostly in the compiler, so threads overlap them. The
    first failure (in build order) is raised once every started build has ended; the FMUs
    already built stay (each is complete).
    """
    jobs = min(build_jobs(), len(builds))
    if jobs <= 1:
        for build, line in builds:
            build()
            log(line)
        return
    from concurrent.futures import ThreadPoolExecutor, as_completed

    log(f"  building {len(builds)} FMUs, {jobs} at once ...")
    with ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="fmu-build") as pool:
        futures = {pool.submit(build): line for build, line in builds}
        for future in as_completed(futures):
            if future.exception() is None:
                log(futures[future])
    for future in futures:
        future.result()  # raises the first failure in build order
