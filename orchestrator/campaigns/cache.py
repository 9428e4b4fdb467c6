"""The worker's cache of what a campaign ships by content (:mod:`orchestrator.campaigns.content`).

:class:`WorkerCache` keeps every file as ``<cache>/<sha256>/<name>`` (the name kept, for
code that looks at file names): fetched from the scheduler by the first task that needs
it (a worker that joins late gets the files on its first task), written atomically,
verified by its sha256 before its first use in a process and again whenever the file
changed on disk (size, times, inode); an entry that fails the check (a corrupted cache) is
reported in one line, fetched again and used. The cache is, by default, a folder in the
Dask worker's local directory (one per worker, cleaned by Dask with it), reused across
tasks and campaigns for the worker's lifetime; ``ORCHESTRATOR_CACHE_DIR`` puts it anywhere
else (a persistent folder keeps it across worker restarts; several workers may share one,
the writes are atomic and every process verifies what it uses).
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..files import write_atomic
from .content import ShippedFile, ShippingError, file_sha256, file_signature

__all__ = ["CACHE_ENV", "FETCH_TIMEOUT_S", "Fetch", "WorkerCache", "cache_listing", "cache_root", "fetch_published",
           "scheduler_fetch", "variable_name", "worker_cache"]

#: The environment variable that sets a worker's cache folder.
CACHE_ENV = "ORCHESTRATOR_CACHE_DIR"
#: How long a worker waits for a file from the scheduler [s].
FETCH_TIMEOUT_S = 60.0

_LOG = logging.getLogger("orchestrator.campaign")


#: ``fetch(file) -> bytes``: where a worker gets a file it does not have.
Fetch = Callable[[ShippedFile], bytes]


def variable_name(store: str, sha256: str) -> str:
    """The name of the scheduler variable that holds a file of the campaign ``store``.

    Parameters
    ----------
    store : str
        The campaign's prefix.
    sha256 : str
        The file's sha256.

    Returns
    -------
    str
    """
    return f"{store}-{sha256}"


def fetch_published(name: str, what: str, timeout: float = FETCH_TIMEOUT_S) -> bytes:
    """The bytes the client published on the scheduler under ``name`` (called in a Dask task).

    A :class:`ShippingError` naming ``what`` says the scheduler did not have them within
    ``timeout`` seconds.
    """
    from distributed import Variable, get_client

    try:
        data = Variable(name, client=get_client()).get(timeout=timeout)
    except TimeoutError:
        raise ShippingError(f"{what} is not on the scheduler (waited {timeout:g} s): the client that shipped "
                            f"it has gone") from None
    if not isinstance(data, bytes | bytearray):
        raise ShippingError(f"the scheduler holds something else than {what} under its name")
    return bytes(data)


def scheduler_fetch(store: str, timeout: float = FETCH_TIMEOUT_S) -> Fetch:
    """A :data:`Fetch` that reads the files the client published on the scheduler (in a Dask task).

    Parameters
    ----------
    store : str
        The campaign's prefix (:func:`orchestrator.campaigns.cluster.publish_files`).
    timeout : float, optional
        How long to wait for a file [s].

    Returns
    -------
    callable
    """
    def fetch(ref: ShippedFile) -> bytes:
        return fetch_published(variable_name(store, ref.sha256), f"{ref.name} (sha256 {ref.sha256[:12]})", timeout)
    return fetch


def cache_root(worker: Any = None) -> Path:
    """The cache folder of a worker (:data:`CACHE_ENV`, else in the Dask worker's local directory).

    Parameters
    ----------
    worker : distributed.Worker, optional
        The worker (default: the one running the current task, if any).

    Returns
    -------
    Path
        Outside a Dask worker: a folder of the system's temporary directory.
    """
    configured = os.environ.get(CACHE_ENV)
    if configured:
        return Path(configured).absolute()
    if worker is None:
        try:
            from distributed import get_worker
            worker = get_worker()
        except (ImportError, ValueError):
            worker = None
    if worker is not None:
        return Path(worker.local_directory) / "orchestrator-cache"
    return Path(tempfile.gettempdir()) / f"orchestrator-cache-{os.getuid()}"


class WorkerCache:
    """Files by sha256 in a folder: ``<root>/<sha256>/<name>`` (see the module docstring).

    Parameters
    ----------
    root : Path
        The folder (created when the first file is stored).
    """

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self._verified: dict[Path, tuple[int, ...]] = {}
        self._lock = threading.Lock()

    def location(self, ref: ShippedFile) -> Path:
        """Where ``ref`` is kept (whether it is there or not).

        Parameters
        ----------
        ref : ShippedFile
            The file.

        Returns
        -------
        Path
        """
        return self.root / ref.sha256 / ref.name

    def path(self, ref: ShippedFile, fetch: Fetch, notes: list[str] | None = None) -> Path:
        """The verified local path of ``ref``, fetched first if missing or corrupted.

        Parameters
        ----------
        ref : ShippedFile
            The file.
        fetch : callable
            ``fetch(ref) -> bytes``, called when the cache has no good copy.
        notes : list of str, optional
            Receives one line per corrupted entry replaced (also logged as a warning).

        Returns
        -------
        Path

        Raises
        ------
        ShippingError
            If the fetched content does not match the sha256, or the fetch failed.
        """
        target = self.location(ref)
        with self._lock:
            signature = file_signature(target)
            if signature is not None and self._verified.get(target) == signature:
                return target
            if signature is not None:
                digest = file_sha256(target)
                if digest == ref.sha256:
                    self._verified[target] = signature
                    return target
                note = (f"the cached {ref.name} (sha256 {ref.sha256[:12]}) in {target.parent} failed its hash "
                        f"check (its content hashes to {digest[:12]}): a corrupted cache entry, fetched again")
                _LOG.warning(note)
                if notes is not None:
                    notes.append(note)
            data = fetch(ref)
            if hashlib.sha256(data).hexdigest() != ref.sha256:
                raise ShippingError(f"{ref.name} as fetched does not match its sha256 {ref.sha256[:12]}")
            target.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(target, data)
            self._verified[target] = file_signature(target) or ()
            return target


_CACHES: dict[Path, WorkerCache] = {}


def worker_cache(root: Path | None = None) -> WorkerCache:
    """The cache of this process for ``root`` (default: :func:`cache_root`).

    Parameters
    ----------
    root : Path, optional
        The cache folder.

    Returns
    -------
    WorkerCache
    """
    root = cache_root() if root is None else Path(root)
    cache = _CACHES.get(root)
    if cache is None:
        cache = _CACHES[root] = WorkerCache(root)
    return cache


def cache_listing(dask_worker: Any = None) -> dict[str, Any]:
    """What a worker's cache holds (``client.run(cache_listing)``; for operators and tests).

    Parameters
    ----------
    dask_worker : distributed.Worker, optional
        Passed by ``Client.run``.

    Returns
    -------
    dict
        ``root`` and ``files``: ``[(sha256, name, content matches)]``.
    """
    root = cache_root(dask_worker)
    files = []
    if root.is_dir():
        for folder in sorted(p for p in root.iterdir() if p.is_dir()):
            for entry in sorted(folder.iterdir()):
                if entry.is_file() and not entry.name.startswith("."):
                    files.append((folder.name, entry.name, file_sha256(entry) == folder.name))
    return {"root": str(root), "files": files}
