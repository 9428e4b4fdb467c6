"""What a campaign ships to its workers by content: files by sha256, callables built on them, the scenario.

Nothing a worker runs relies on the client's paths. The client names each file a sample
needs (the FMUs of the scenario's components, the files a callable reads, e.g. a design)
by its sha256 (:class:`ShippedFile`; a pickled reference has no path) and publishes the
bytes once on the scheduler (:func:`orchestrator.campaigns.cluster.publish_files`); the tasks carry
the references, the scenario as data (:class:`ShippedScenario`, :func:`ship_scenario`,
rebuilt on the worker's copies by :func:`materialise`) and the callables (one that reads
files is a :class:`WithFiles`, built on the worker with the worker's paths of them). The
worker's copies are :mod:`orchestrator.campaigns.cache`'s.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import OrchestratorError
from ..scenario import Scenario, scenario_from_dict

__all__ = ["ShippedFile", "ShippedScenario", "ShippingError", "WithFiles", "file_sha256", "file_signature",
           "files_of", "materialise", "ship_scenario"]


class ShippingError(OrchestratorError):
    """A file a task needs could not be fetched or does not match its sha256 (one line)."""


def file_sha256(path: str | os.PathLike) -> str:
    """The hex sha256 of the content of the file at ``path``."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def file_signature(path: Path) -> tuple[int, ...] | None:
    """What changes when a file is written: size, modification and change times, inode, device (``None``: no file)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return (st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino, st.st_dev)


_DIGESTS: dict[tuple[str, tuple[int, ...] | None], str] = {}


@dataclass(frozen=True)
class ShippedFile:
    """A file by content: its name and sha256.

    Parameters
    ----------
    name : str
        The file's name (no folder), kept in the worker's cache.
    sha256 : str
        The hex sha256 of its content.
    source : Path, optional
        Where the client reads it; not part of the reference's identity and never sent to
        a worker (a pickled reference has no source).
    """

    name: str
    sha256: str
    source: Path | None = field(default=None, compare=False, hash=False, repr=False)

    @classmethod
    def of(cls, path: str | os.PathLike) -> ShippedFile:
        """The reference of the file at ``path`` (hashed once per process while unchanged).

        Parameters
        ----------
        path : path-like
            The file, on this machine.

        Returns
        -------
        ShippedFile
        """
        path = Path(path).absolute()
        key = (str(path), file_signature(path))
        digest = _DIGESTS.get(key)
        if digest is None:
            digest = _DIGESTS[key] = file_sha256(path)
        return cls(path.name, digest, path)

    def __reduce__(self) -> tuple[Any, tuple[str, str]]:
        return (ShippedFile, (self.name, self.sha256))

    def read(self) -> bytes:
        """The content, from ``source`` (on the client).

        Returns
        -------
        bytes

        Raises
        ------
        ShippingError
            If there is no source or its content changed.
        """
        if self.source is None:
            raise ShippingError(f"{self.name}: no local file to read (a reference received from elsewhere)")
        data = self.source.read_bytes()
        if hashlib.sha256(data).hexdigest() != self.sha256:
            raise ShippingError(f"{self.source} changed while the campaign was starting; run it again")
        return data


@dataclass(frozen=True)
class WithFiles:
    """A callable made where it runs: ``factory(**arguments)``, every :class:`ShippedFile` a local path.

    On a worker the files are the worker cache's; called directly (on the client) it uses
    the files' ``source``.

    Parameters
    ----------
    factory : callable
        A module-level class or function (picklable by reference).
    arguments : tuple of (str, Any)
        The keyword arguments; :class:`ShippedFile` values become ``str`` paths.
    """

    factory: Callable[..., Any]
    arguments: tuple[tuple[str, Any], ...]

    @classmethod
    def of(cls, factory: Callable[..., Any], **arguments: Any) -> WithFiles:
        """``WithFiles(factory, arguments)`` from keyword arguments.

        Parameters
        ----------
        factory : callable
            As the class.
        **arguments
            The keyword arguments (:class:`ShippedFile` for the files).

        Returns
        -------
        WithFiles
        """
        return cls(factory, tuple(sorted(arguments.items())))

    @property
    def files(self) -> tuple[ShippedFile, ...]:
        """The files among the arguments."""
        return tuple(v for _, v in self.arguments if isinstance(v, ShippedFile))

    def build(self, path_of: Callable[[ShippedFile], Path]) -> Any:
        """``factory(**arguments)`` with each file at ``path_of(file)``.

        Parameters
        ----------
        path_of : callable
            The local path of a file.

        Returns
        -------
        Any
            What the factory returns.
        """
        return self.factory(**{k: str(path_of(v)) if isinstance(v, ShippedFile) else v for k, v in self.arguments})

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Build with the files' sources (once) and call the result."""
        built = self.__dict__.get("_local")
        if built is None:
            def source(ref: ShippedFile) -> Path:
                if ref.source is None:
                    raise ShippingError(f"{ref.name}: a {type(self).__name__} received from elsewhere runs "
                                        f"only through a worker cache")
                return ref.source
            built = self.build(source)
            object.__setattr__(self, "_local", built)
        return built(*args, **kwargs)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return (WithFiles, (self.factory, self.arguments))


@dataclass(frozen=True)
class ShippedScenario:
    """A scenario with one variant applied, by content.

    Parameters
    ----------
    data : Mapping
        The scenario's data (the variant merged in, no ``variants`` table, no
        ``simulation.fmu_dir``), each component's ``fmu`` its file name only.
    files : tuple of (str, ShippedFile)
        Component -> its FMU.
    variant : str or None
        The variant applied.
    label : str
        The scenario file's name, for messages.
    key : str
        sha256 of all of the above: equal keys, equal scenarios.
    """

    data: Mapping[str, Any]
    files: tuple[tuple[str, ShippedFile], ...]
    variant: str | None
    label: str
    key: str


def ship_scenario(scenario: Scenario, variant: str | None) -> ShippedScenario:
    """``scenario`` with ``variant`` applied, as content (its FMUs hashed, no path of this machine).

    Parameters
    ----------
    scenario : Scenario
        The base scenario (its FMU files readable here).
    variant : str or None
        The variant.

    Returns
    -------
    ShippedScenario

    Raises
    ------
    ScenarioError
        If the variant is unknown or not valid.
    OSError
        If an FMU cannot be read.
    """
    sc = scenario.with_variant(variant)
    data = copy.deepcopy(dict(sc.raw))
    data.pop("variants", None)
    data["simulation"] = {k: v for k, v in data["simulation"].items() if k != "fmu_dir"}
    files = []
    for name, component in sc.components.items():
        data["components"][name] = {**data["components"][name], "fmu": component.fmu.name}
        files.append((name, ShippedFile.of(component.fmu)))
    label = scenario.path.name if scenario.path is not None else "<scenario>"
    key = hashlib.sha256(json.dumps([data, [(c, f.name, f.sha256) for c, f in files], variant, label],
                                    sort_keys=True, default=str).encode()).hexdigest()
    return ShippedScenario(data, tuple(files), variant, label, key)


def materialise(shipped: ShippedScenario, path_of: Callable[[ShippedFile], Path], base_dir: Path) -> Scenario:
    """The :class:`Scenario` of ``shipped`` with its FMUs at ``path_of(file)``.

    Parameters
    ----------
    shipped : ShippedScenario
        The scenario by content.
    path_of : callable
        The local path of a file.
    base_dir : Path
        The scenario's folder (nothing is resolved against it: the FMU paths are absolute).

    Returns
    -------
    Scenario
        With ``variant`` set to the variant applied.
    """
    data = copy.deepcopy(dict(shipped.data))
    for name, ref in shipped.files:
        data["components"][name] = {**data["components"][name], "fmu": str(path_of(ref))}
    sc = scenario_from_dict(data, base_dir, path=shipped.label)
    return dataclasses.replace(sc, variant=shipped.variant)


def files_of(objects: Iterable[Any]) -> tuple[ShippedFile, ...]:
    """The files of the :class:`WithFiles` among ``objects``, each once.

    Parameters
    ----------
    objects : iterable
        Callables (and anything else, ignored).

    Returns
    -------
    tuple of ShippedFile
    """
    found: dict[ShippedFile, None] = {}
    for obj in objects:
        if isinstance(obj, WithFiles):
            found.update(dict.fromkeys(obj.files))
    return tuple(found)
