"""The server a local cluster's worker processes are forked from: their imports done once, early.

A Dask ``LocalCluster`` starts each worker process afresh (``spawn``): a new interpreter that
imports Dask, the project and what a sample runs on, per worker, before it can take a task.
:func:`start_worker_server` starts instead one server process that imports all that (in the
background: the client prepares the campaign meanwhile), and every worker process
:func:`orchestrator.cluster.open_client` starts is a fork of it, its imports done (the
``forkserver`` start method, where the platform has it). The server is a single-threaded
process of its own, started with the environment Dask gives its workers (numpy's BLAS on one
thread: forks of the client would keep its BLAS threads, and its own threads' locks), so its
forks are safe and run as spawned workers do.
"""

from __future__ import annotations

import importlib.util
import multiprocessing
import os
import sys
from collections.abc import Iterable

from .campaign_worker import SAMPLE_IMPORTS

__all__ = ["WORKER_START_METHOD", "start_worker_server"]

#: The start method of a local cluster's worker processes, where the platform has it.
WORKER_START_METHOD = "forkserver"


def _load_distributed_defaults() -> None:
    """Put ``distributed``'s configuration defaults into Dask's configuration, as importing it does.

    Read from its own file (``distributed.yaml``) without importing it: importing it imports
    numpy, which must not happen here before the server's environment is known. Where the
    file cannot be read, ``distributed`` is imported.
    """
    if "distributed" in sys.modules:
        return
    import dask
    import yaml

    spec = importlib.util.find_spec("distributed")
    try:
        with open(os.path.join(os.path.dirname(spec.origin), "distributed.yaml")) as f:  # type: ignore[union-attr]
            dask.config.update_defaults(yaml.safe_load(f))
    except (AttributeError, TypeError, OSError, yaml.YAMLError):
        import distributed  # noqa: F401 - its import loads them


def _pre_spawn_environ() -> dict[str, str]:
    """What Dask's ``Nanny`` puts in the environment before it starts a worker process.

    ``distributed.nanny.pre-spawn-environ`` (one thread for numpy's BLAS, ...), a variable
    already set winning, and Dask's fixed ``PYTHONHASHSEED`` unless one is set.
    """
    import dask

    _load_distributed_defaults()
    config = dask.config.get("distributed.nanny.pre-spawn-environ")
    environ = {k: os.environ.get(k, str(v)) for k, v in config.items() if v is not None}
    if environ.get("PYTHONHASHSEED") in (None, "0"):
        environ["PYTHONHASHSEED"] = "6640"
    return environ


def start_worker_server(preload: Iterable[str] = ()) -> bool:
    """Start the process a local cluster's worker processes are forked from, importing ``preload``.

    Returns at once: the server imports ``distributed``, what a sample runs on
    (:data:`~orchestrator.campaign_worker.SAMPLE_IMPORTS`) and ``preload`` in the background (a
    module that cannot be imported is skipped: the tasks import it where they need it), and
    each worker process :func:`~orchestrator.cluster.open_client` starts is then a fork of it,
    its imports done. The server starts with the environment Dask gives a worker process
    (``distributed.nanny.pre-spawn-environ``: numpy's BLAS on one thread, ...), which this
    process's environment then holds too, as Dask's ``Nanny`` does when it starts a worker;
    Dask's configuration is read without importing ``distributed`` here (which would delay
    the server). It lives as long as this process; once it runs, later calls change nothing.

    Parameters
    ----------
    preload : iterable of str
        Modules the workers' tasks import (those of the task functions and their arguments).

    Returns
    -------
    bool
        Whether the workers are forked from the server (``False``: the platform has no fork
        server, and each worker process starts afresh).
    """
    if WORKER_START_METHOD not in multiprocessing.get_all_start_methods():
        return False
    from multiprocessing import forkserver

    os.environ.update(_pre_spawn_environ())
    context = multiprocessing.get_context(WORKER_START_METHOD)
    context.set_forkserver_preload(list(dict.fromkeys(["distributed", *SAMPLE_IMPORTS, *preload])))
    forkserver.ensure_running()
    return True
