"""The server a local cluster's worker processes are forked from: their imports (and more) done once.

A Dask ``LocalCluster`` starts each worker process afresh (``spawn``): a new interpreter that
imports Dask, the project and what a sample runs on, per worker, before it can take a task,
and then computes on its own what every sample needs once per process. :func:`start_worker_server`
gives the cluster one server instead (the ``forkserver`` start method, where the platform has
it), and every worker process :func:`orchestrator.campaigns.cluster.open_client` starts is a fork of it:

- forked from this process, where it can be (:func:`can_fork_here`: a single thread, a fork
  server whose protocol this module knows): the server is a copy of this process as it is,
  with what it imported, and it computes, before it serves, what every worker would compute
  on its own (a ``prepare`` callable, while this process goes on), so that the workers start
  with it. Forking a process that runs one thread is safe; its numpy keeps the BLAS threads
  it started with, and the fork holds none of its files' locks as long as none is taken
  before (the campaign's folder lock is taken later);
- else spawned, as multiprocessing does it: a new interpreter that imports the modules,
  started with the environment Dask gives its workers (numpy's BLAS on one thread, ...).

The server lives as long as this process; once it runs, later calls change nothing.
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing
import os
import shutil
import socket
import sys
import tempfile
import threading
from collections.abc import Callable, Iterable
from typing import Any

from .worker import SAMPLE_IMPORTS

__all__ = ["WORKER_START_METHOD", "can_fork_here", "start_worker_server"]

#: The start method of a local cluster's worker processes, where the platform has it.
WORKER_START_METHOD = "forkserver"
#: What this module sets of multiprocessing's fork server when it forks one from this process
#: (its layout in CPython 3.11 to 3.13: from 3.14 the server also checks an authentication key).
_SERVER_STATE = ("_forkserver_address", "_forkserver_alive_fd", "_forkserver_pid")
#: The name of a forked server's socket folder begins with this.
_FOLDER_PREFIX = "rmpct-forkserver-"
#: The socket folders of the servers forked here, with the process that forked each (a process
#: forked from it later inherits the server's state, not the server: only its parent may remove them).
_forked_by: dict[str, int] = {}


def _server() -> Any:
    from multiprocessing import forkserver

    return forkserver._forkserver


def _running() -> bool:
    """Whether a fork server of this process runs (one found ended is forgotten, as ``ensure_running`` does)."""
    server = _server()
    pid = getattr(server, "_forkserver_pid", None)
    if pid is None:
        return False
    try:
        if os.waitpid(pid, os.WNOHANG)[0] == 0:
            return True
    except ChildProcessError:  # reaped elsewhere
        pass
    with contextlib.suppress(OSError):
        os.close(server._forkserver_alive_fd)
    folder = os.path.dirname(server._forkserver_address or "")
    if _forked_by.pop(folder, None) == os.getpid():  # its server, ended: killed (SIGKILL), it could not remove it
        shutil.rmtree(folder, ignore_errors=True)
    server._forkserver_address = server._forkserver_alive_fd = server._forkserver_pid = None
    return False


def can_fork_here() -> bool:
    """Whether :func:`start_worker_server` would fork the server from this process.

    Returns
    -------
    bool
        The platform has a fork server, this process runs one thread, and the fork server is
        the one this module knows how to stand in for (CPython before 3.14).
    """
    return (WORKER_START_METHOD in multiprocessing.get_all_start_methods() and threading.active_count() == 1
            and sys.version_info < (3, 14) and all(hasattr(_server(), name) for name in _SERVER_STATE))


def _pre_spawn_environ() -> dict[str, str]:
    """What Dask's ``Nanny`` puts in the environment before it starts a worker process.

    ``distributed.nanny.pre-spawn-environ`` (one thread for numpy's BLAS, ...), a variable
    already set winning, and Dask's fixed ``PYTHONHASHSEED`` unless one is set.
    """
    import dask
    import distributed  # noqa: F401 - its configuration defaults

    config = dask.config.get("distributed.nanny.pre-spawn-environ")
    environ = {k: os.environ.get(k, str(v)) for k, v in config.items() if v is not None}
    if environ.get("PYTHONHASHSEED") in (None, "0"):
        environ["PYTHONHASHSEED"] = "6640"
    return environ


#: Bytes a Unix socket's path may have (sun_path: 108 on Linux, 104 on macOS, with its NUL).
_SOCKET_PATH_MAX = 103


def _socket_folder() -> str:
    """A private folder (mode 700) for the fork server's socket, in TMPDIR if its path is short enough.

    A socket's path is limited (:data:`_SOCKET_PATH_MAX`): under a deep TMPDIR the folder is
    made in ``/tmp`` instead (multiprocessing's own choice, ``pymp-*/listener-*`` in TMPDIR,
    fails there with "AF_UNIX path too long", and is left behind by a process that ends
    with ``os._exit``).
    """
    base = tempfile.gettempdir()
    if len(os.fsencode(os.path.join(base, f"{_FOLDER_PREFIX}xxxxxxxx", "listener"))) > _SOCKET_PATH_MAX:
        base = "/tmp"
    return tempfile.mkdtemp(prefix=_FOLDER_PREFIX, dir=base)


def _fork_server(prepare: Callable[[], Any] | None) -> None:
    """Fork multiprocessing's fork server from this process and register it, as ``ensure_running`` spawns one.

    The server calls ``prepare`` before it serves (while this process goes on); should it
    fail, the server serves all the same (each worker then computes it on its own).
    """
    from multiprocessing import forkserver, resource_tracker

    resource_tracker.ensure_running()  # before the fork: the server and its forks share it, as when spawned
    folder = _socket_folder()
    address = os.path.join(folder, "listener")
    with socket.socket(socket.AF_UNIX) as listener:
        listener.bind(address)
        os.chmod(address, 0o600)
        listener.listen()
        alive_r, alive_w = os.pipe()  # the server exits when this process has closed alive_w (it ended)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the server: never returns into the caller's code
            try:
                os.close(alive_w)
                if prepare is not None:
                    with contextlib.suppress(Exception):
                        prepare()
                forkserver.main(listener.fileno(), alive_r, [])
            finally:  # this process ended (even by os._exit): the socket's folder goes with the server
                shutil.rmtree(folder, ignore_errors=True)
                os._exit(0)
        os.close(alive_r)
    server = _server()
    server._forkserver_address, server._forkserver_alive_fd, server._forkserver_pid = address, alive_w, pid
    _forked_by[folder] = os.getpid()


def start_worker_server(preload: Iterable[str] = (), prepare: Callable[[], Any] | None = None) -> bool:
    """Start the server a local cluster's worker processes are forked from (see the module docstring).

    Forked from this process (:func:`can_fork_here`) after importing ``distributed``, what a
    sample runs on (:data:`~orchestrator.campaigns.worker.SAMPLE_IMPORTS`) and ``preload``
    here, the server calling ``prepare`` before it serves; else spawned, importing them in
    the background. A module that cannot be imported is skipped: the tasks import it where
    they need it.

    Parameters
    ----------
    preload : iterable of str
        Modules the workers' tasks import (those of the task functions and their arguments).
    prepare : callable, optional
        ``prepare()`` computes what every worker process would compute on its own (its
        results kept in module-level caches the forks inherit); called by a server forked
        from this process now, and by no other.

    Returns
    -------
    bool
        Whether the workers are forked from a server (``False``: the platform has none, and
        each worker process starts afresh).
    """
    if WORKER_START_METHOD not in multiprocessing.get_all_start_methods():
        return False
    if _running():
        return True
    modules = list(dict.fromkeys(["distributed", *SAMPLE_IMPORTS, *preload]))
    if can_fork_here():
        for name in modules:
            try:
                importlib.import_module(name)
            except ImportError:
                continue
        _fork_server(prepare)
        return True
    os.environ.update(_pre_spawn_environ())
    context = multiprocessing.get_context(WORKER_START_METHOD)
    context.set_forkserver_preload(modules)
    from multiprocessing import forkserver

    forkserver.ensure_running()
    return True
