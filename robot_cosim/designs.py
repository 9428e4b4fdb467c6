"""Which design a command runs with, and the check that every FMU was built for it.

A design is named by its configuration's content (``config_sha256``,
:func:`fmus.design.config.design_config_sha256`): ``--design-config FILE`` asks for the
design of ``FILE`` (its values overlaid on ``fmus/design/default_design.toml``), nothing asks
for the defaults. Its FMUs go to a build folder of their own, ``build/fmus-<12 hex>``
(:func:`fmu_dir_for`), unless ``--fmu-dir`` names one. A build folder holds one design: the
builder refuses to make another there (:func:`fmus.builder.design_step.check_folder_design`),
and ``--no-build`` takes the folder's design, refusing it when ``--design-config`` asks for
another (:func:`design_of_folder`). Before anything runs, :func:`check_fmu_designs` reads
the design every FMU of the scenario records in its model description and refuses an FMU
built for another design, in one line naming the component and both designs.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

from fmus.builder import design_build_dir
from fmus.builder.design_identity import DesignIdentity, fmu_design_identity, folder_design_identity
from fmus.builder.design_step import config_identity
from fmus.runtime.design_data import ControllerDesign, DesignFileError, load_design
from orchestrator.scenario import Scenario

from .errors import CommandError

__all__ = ["RequestedDesign", "check_fmu_designs", "design_in_fmus", "design_of_folder", "fmu_dir_for",
           "identity_of", "requested_design"]


@dataclass(frozen=True)
class RequestedDesign:
    """The design a command asks for.

    Attributes
    ----------
    config : Path or None
        The design configuration file (``None``: the defaults).
    identity : DesignIdentity
        Its ``config_sha256`` and source (the file's name, or ``"default"``).
    """

    config: Path | None
    identity: DesignIdentity


def requested_design(design_config: str | Path | None) -> RequestedDesign:
    """The design ``--design-config`` asks for, identified without running the design.

    Parameters
    ----------
    design_config : str or Path, optional
        A design configuration TOML (``None``: the defaults).

    Returns
    -------
    RequestedDesign

    Raises
    ------
    BuildError
        If the file does not exist or is not a valid design configuration (the key named).
    """
    config = Path(design_config) if design_config is not None else None
    sha, source = config_identity(config)
    return RequestedDesign(config, DesignIdentity(sha, source))


def fmu_dir_for(fmu_dir: str | Path | None, requested: RequestedDesign) -> Path:
    """The build folder of a command: ``--fmu-dir`` if given, else the design's own.

    Parameters
    ----------
    fmu_dir : str or Path, optional
        ``--fmu-dir``.
    requested : RequestedDesign
        The design asked for.

    Returns
    -------
    Path
        ``fmu_dir``; without it ``build/fmus`` for the default design and
        ``build/fmus-<12 hex of config_sha256>`` for a design configuration.
    """
    return Path(fmu_dir) if fmu_dir is not None else design_build_dir(requested.config)


def design_of_folder(fmu_dir: Path, requested: RequestedDesign | None) -> DesignIdentity | None:
    """The design a build folder holds, checked against the one asked for.

    Parameters
    ----------
    fmu_dir : Path
        The build folder (its ``design.json``).
    requested : RequestedDesign, optional
        The design ``--design-config`` asks for; ``None`` takes the folder's (``--no-build``
        without ``--design-config``).

    Returns
    -------
    DesignIdentity or None
        ``None`` when the folder has no ``design.json``.

    Raises
    ------
    CommandError
        In one line naming both designs, when the folder holds another design than the one
        asked for.
    """
    identity = folder_design_identity(fmu_dir)
    if identity is None:
        return None
    if requested is not None and identity.config_sha256 != requested.identity.config_sha256:
        raise CommandError(f"{fmu_dir} holds the design {identity.short} ({identity.config_source}), not the "
                           f"requested {requested.identity.short} ({requested.identity.config_source}); "
                           "run without --no-build to build the requested design into its own folder, or "
                           "leave out --design-config to use the folder's")
    return identity


def check_fmu_designs(scenario: Scenario, variants: list[str | None], design: DesignIdentity) -> None:
    """Refuse a run whose FMUs were built for another design than ``design``.

    Every component of every selected variant whose FMU records a design (the project's
    FMUs do, in their model description's vendor annotation) must record ``design``; an
    FMU that records none (another tool's, a user's own) is not the design's to check.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its variants are looked at through ``variants``).
    variants : list of str or None
        The selected variants.
    design : DesignIdentity
        The run's design (its build folder's ``design.json``).

    Raises
    ------
    CommandError
        In one line: the component, its FMU, the design it was built for and the run's.
    """
    seen: set[Path] = set()
    for variant in variants:
        for component in scenario.with_variant(variant).components.values():
            if component.fmu in seen or not component.fmu.is_file():
                continue
            seen.add(component.fmu)
            built_for = fmu_design_identity(component.fmu)
            if built_for is not None and built_for.config_sha256 != design.config_sha256:
                raise CommandError(
                    f"component '{component.name}': its FMU {component.fmu} was built for the design "
                    f"{built_for.short} ({built_for.config_source}), the run's design is {design.short} "
                    f"({design.config_source}); rebuild it (python -m fmus build --design-config ...) or "
                    "point the scenario at the FMUs of the run's design")


def identity_of(design: ControllerDesign) -> DesignIdentity:
    """The identity (``config_sha256``, source) of a loaded design."""
    return DesignIdentity(design.config_sha256, design.config_source)


def design_in_fmus(scenario: Scenario, target: Path) -> ControllerDesign | None:
    """The design embedded in one of the scenario's FMUs, copied to ``target`` and loaded.

    Parameters
    ----------
    scenario : Scenario
        Its components' FMUs are searched for ``resources/design.json``.
    target : Path
        Where the design file is copied.

    Returns
    -------
    ControllerDesign or None
        ``None`` when no FMU embeds a design (not the robot system).

    Raises
    ------
    CommandError
        If the embedded design is malformed (naming the component).
    """
    for component in scenario.components.values():
        try:
            with zipfile.ZipFile(component.fmu) as fmu:
                if "resources/design.json" not in fmu.namelist():
                    continue
                target.write_bytes(fmu.read("resources/design.json"))
        except (OSError, zipfile.BadZipFile):
            continue
        try:
            return load_design(target)
        except DesignFileError as exc:
            raise CommandError(f"component '{component.name}': {exc}") from None
    return None
