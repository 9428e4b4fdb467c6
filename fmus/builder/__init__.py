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
    daqp_missing = None  # DAQP's sources are checked when the first native MPC is to be built
    paths = []
    for spec in specs:
        resources = (Path(design_file).resolve(),) if spec.needs_design else ()
        if kind in ("python", "all"):
            target = out_dir / f"{spec.model_name}.fmu"
            if not force and is_up_to_date(spec, out_dir, resources):
                log(f"  {spec.model_name:<13} up to date   {target}")
            else:
                build_in_subprocess(spec, out_dir, resources)
                log(f"  {spec.model_name:<13} built        {target}")
            paths.append(target)
        if kind in ("native", "all"):
            folder = native_dir(out_dir)
            target = folder / f"{spec.model_name}.fmu"
            if not force and native_is_up_to_date(spec, folder, resources):
                log(f"  {spec.model_name:<13} up to date   {target}")
                paths.append(target)
                continue
            needs_daqp = NATIVE_MODELS[spec.model_name].daqp
            if needs_daqp and daqp_missing is None:
                daqp_missing = daqp_problem(kind, log)
            if needs_daqp and daqp_missing:
                log(f"  {spec.model_name:<13} native       not built (pythonfmu only)")
            else:
                build_native(spec, folder, resources)
                log(f"  {spec.model_name:<13} built        {target}")
                paths.append(target)
    return paths
