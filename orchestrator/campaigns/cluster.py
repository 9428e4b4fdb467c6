"""The Dask side of a campaign: a client to a running scheduler or to a local cluster.

:func:`open_client` gives the ``distributed.Client`` :func:`orchestrator.campaigns.sweep.run_campaign`
submits its tasks to; :func:`worker_addresses` lists the workers it can see. The worker
processes of a local cluster are forked from one server process (:func:`start_worker_server`,
:mod:`orchestrator.campaigns.worker_server`, where the platform has one) that has imported what the
tasks need: the imports are paid once for every worker. :class:`in_background` starts the
cluster while the caller goes on, and stops it while the caller finishes.
:func:`wait_for_worker` and :func:`check_workers` are the checks before a campaign writes
anything (a worker is there; every worker can import what the tasks need);
:func:`publish_files` puts the files a campaign ships by content on the scheduler (as
Dask ``Variable`` values, which the workers fetch on their first task:
:mod:`orchestrator.campaigns.content`, :mod:`orchestrator.campaigns.cache`), :func:`unpublish_files` removes them.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Any

from ..errors import one_line
from .cache import variable_name
from .content import ShippedFile
from .result_file import CampaignError
from .worker_server import WORKER_START_METHOD, can_fork_here, start_worker_server

__all__ = ["can_fork_here", "check_workers", "in_background", "on_each_worker", "open_client", "publish",
           "publish_files", "start_worker_server", "unpublish_files", "wait_for_worker", "worker_addresses"]


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None,
                timeout: float = 10.0, preload: Iterable[str] = ()) -> Iterator[Any]:
    """A ``distributed.Client``, closed on exit.

    Parameters
    ----------
    workers : int, optional
        The worker processes of a new ``LocalCluster`` (one thread each, no dashboard;
        default: one per CPU), when no ``scheduler`` is given; their scratch space is a
        temporary folder of the cluster's, removed when it closes.
    scheduler : str, optional
        The address of a running scheduler to connect to.
    timeout : float, optional
        How long to try connecting to ``scheduler`` [s].
    preload : iterable of str, optional
        For a local cluster: the modules its workers' tasks import, imported once by the
        server the worker processes are forked from (:func:`start_worker_server`; nothing
        if it already runs).

    Yields
    ------
    distributed.Client

    Raises
    ------
    CampaignError
        If dask.distributed is missing, the scheduler cannot be reached or ``workers`` < 1.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise CampaignError("the sweep needs dask.distributed: pip install 'dask[distributed]'") from None
    for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker",
                 "distributed.core", "distributed.comm"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            text = one_line(exc)
            raise CampaignError(f"cannot connect to the Dask scheduler at {scheduler}: {text}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise CampaignError(f"--workers must be at least 1, got {n}")
    forked = start_worker_server(preload)
    import dask

    with contextlib.ExitStack() as stack:
        # the scheduler's, nannies' and workers' scratch space (dask-scratch-space) in a folder of this
        # cluster's own, removed when it closes (not in the system's temporary folder, where it would stay)
        scratch = stack.enter_context(tempfile.TemporaryDirectory(prefix="orchestrator-cluster-",
                                                                  ignore_cleanup_errors=True))
        stack.enter_context(dask.config.set({"temporary-directory": scratch}))
        if forked:  # for the cluster's life: a worker process restarted by its nanny is forked too
            stack.enter_context(dask.config.set({"distributed.worker.multiprocessing-method": WORKER_START_METHOD}))
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}, silence_logs=logging.ERROR)
        try:
            client = Client(cluster)
            try:
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


class in_background:  # noqa: N801 - used like contextlib's lower-case managers
    """A context manager (e.g. :func:`open_client`) entered in a thread, and exited in one when asked.

    ``with in_background(open_client(...)) as held:`` begins entering it and goes on at once
    (the cluster starts while the caller prepares); :meth:`value` waits for what it gives
    (raising what entering raised); :meth:`close` begins its exit in a thread (the cluster
    stops while the caller writes its figures). Leaving the block waits for that exit
    (raising what it raised) or, without :meth:`close`, waits for the entry and exits the
    manager there, as a plain ``with`` would.

    Parameters
    ----------
    manager : context manager
        What to enter.
    """

    def __init__(self, manager: contextlib.AbstractContextManager) -> None:
        self._manager = manager
        self._value: Any = None
        self._entered = False
        self._errors: dict[str, BaseException] = {}
        self._opening = threading.Thread(target=self._enter, name="opening-in-background", daemon=True)
        self._closing: threading.Thread | None = None

    def _enter(self) -> None:
        try:
            self._value, self._entered = self._manager.__enter__(), True
        except BaseException as exc:  # noqa: BLE001 - raised where the caller waits for it
            self._errors["enter"] = exc

    def _exit(self) -> None:
        self._opening.join()
        if self._entered:
            try:
                self._manager.__exit__(None, None, None)
            except BaseException as exc:  # noqa: BLE001 - raised where the caller waits for it
                self._errors["exit"] = exc

    def __enter__(self) -> in_background:
        self._opening.start()
        return self

    def value(self) -> Any:
        """What the manager gives, once entered.

        Raises
        ------
        BaseException
            What entering it raised.
        """
        self._opening.join()
        if "enter" in self._errors:
            raise self._errors["enter"]
        return self._value

    def close(self) -> None:
        """Begin the manager's exit in a thread (once)."""
        if self._closing is None:
            self._closing = threading.Thread(target=self._exit, name="closing-in-background", daemon=True)
            self._closing.start()

    def __exit__(self, *exc_info: Any) -> bool:
        if self._closing is None:
            self._opening.join()
            if self._entered:
                return bool(self._manager.__exit__(*exc_info))
            if exc_info[0] is None and "enter" in self._errors:  # never asked for: reported here
                raise self._errors["enter"]
            return False
        self._closing.join()
        if exc_info[0] is None and "exit" in self._errors:
            raise self._errors["exit"]
        return False


def worker_addresses(client: Any) -> list[str]:
    """The addresses of the scheduler's workers.

    Parameters
    ----------
    client : distributed.Client
        The client.

    Returns
    -------
    list of str
        Empty if the scheduler cannot tell.
    """
    try:
        return list(client.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001 - unknown: the samples open their co-simulations lazily
        return []


def scheduler_address(client: Any) -> str:
    """The address of the client's scheduler, for messages."""
    try:
        return str(client.scheduler.address)
    except AttributeError:
        return "the scheduler"


def wait_for_worker(client: Any, timeout: float = 30.0) -> None:
    """Wait until the scheduler has a worker.

    Parameters
    ----------
    client : distributed.Client
        The client.
    timeout : float, optional
        How long to wait [s].

    Raises
    ------
    CampaignError
        If no worker joined in time.
    """
    try:
        client.wait_for_workers(1, timeout=timeout)
    except TimeoutError:
        address = scheduler_address(client)
        raise CampaignError(f"no Dask worker is connected to the scheduler at {address} (waited {timeout:g} s); "
                            f"start one: dask worker {address}") from None


def on_each_worker(client: Any, function: Callable[..., Any], *args: Any, timeout: float,
                   name: str = "task") -> dict[str, tuple[str, Any]]:
    """Run ``function(*args)`` as a task on each worker, not waiting for workers that leave.

    Parameters
    ----------
    client : distributed.Client
        The client.
    function : callable
        What to run (picklable).
    *args
        Its arguments.
    timeout : float
        How long to wait for the answers [s].
    name : str, optional
        The tasks' key prefix.

    Returns
    -------
    dict
        Worker -> ``("ok", result)``, ``("error", exception)``, ``("left", None)`` (the
        worker left before answering) or ``("timeout", None)``.
    """
    from distributed import wait

    token = uuid.uuid4().hex[:8]
    pending = {client.submit(function, *args, workers=[w], allow_other_workers=False, pure=False,
                             key=f"{name}-{token}-{i}"): w for i, w in enumerate(worker_addresses(client))}
    answers: dict[str, tuple[str, Any]] = {}
    deadline = time.monotonic() + timeout
    try:
        while pending and time.monotonic() < deadline:
            with contextlib.suppress(TimeoutError):
                wait(list(pending), timeout=min(1.0, max(0.01, deadline - time.monotonic())),
                     return_when="FIRST_COMPLETED")
            present = set(worker_addresses(client))
            for fut in [f for f in pending if f.done() or pending[f] not in present]:
                worker = pending.pop(fut)
                if not fut.done():
                    answers[worker] = ("left", None)
                elif fut.status == "finished":
                    answers[worker] = ("ok", fut.result())
                else:
                    answers[worker] = ("error", fut.exception())
        answers.update((worker, ("timeout", None)) for worker in pending.values())
    finally:
        for fut in pending:
            fut.cancel()
    return answers


def check_workers(client: Any, modules: Iterable[str], timeout: float = 120.0,
                  log: Callable[[str], Any] = lambda message: None) -> None:
    """Check that every worker can import ``modules`` (what unpickling the tasks imports).

    The check runs as a task on each worker (the built-in ``exec`` of an import
    statement, so a worker without the project can run it and say what it misses).

    Parameters
    ----------
    client : distributed.Client
        The client.
    modules : iterable of str
        Module names.
    timeout : float, optional
        How long to wait for the workers' answers [s]; a worker that does not answer in
        time (busy, or gone) is logged and not waited for.
    log : callable, optional
        ``log(message)``.

    Raises
    ------
    CampaignError
        Naming the first worker that cannot import them and why.
    """
    names = sorted({m for m in modules if m and m != "__main__" and all(p.isidentifier() for p in m.split("."))})
    if not names:
        return
    answers = on_each_worker(client, exec, "import " + ", ".join(names), {}, timeout=timeout, name="check-imports")
    for worker, (outcome, value) in sorted(answers.items()):
        if outcome == "error":
            raise CampaignError(f"the Dask worker {worker} cannot run the campaign: {type(value).__name__}: "
                                f"{one_line(value)}; every worker needs the project installed "
                                f"({', '.join(dict.fromkeys(n.split('.')[0] for n in names))} importable)")
        if outcome == "timeout":
            log(f"the Dask worker {worker} did not answer the import check within {timeout:g} s; not waiting for it")


def publish(client: Any, blobs: Mapping[str, bytes]) -> list[str]:
    """Put ``blobs`` on the scheduler, each as a Dask ``Variable`` of its name.

    Parameters
    ----------
    client : distributed.Client
        The client.
    blobs : Mapping
        Name -> bytes.

    Returns
    -------
    list of str
        The names (for :func:`unpublish_files`).
    """
    from distributed import Variable

    for name, data in blobs.items():
        Variable(name, client=client).set(data)
    return list(blobs)


def publish_files(client: Any, files: Iterable[ShippedFile], store: str) -> list[str]:
    """Put the content of ``files`` on the scheduler, under the campaign prefix ``store``.

    Parameters
    ----------
    client : distributed.Client
        The client.
    files : iterable of ShippedFile
        The files (read from their ``source``, one at a time).
    store : str
        The campaign's prefix.

    Returns
    -------
    list of str
        The variables' names (for :func:`unpublish_files`).
    """
    names: list[str] = []
    for ref in dict.fromkeys(files):
        name = variable_name(store, ref.sha256)
        if name not in names:
            names += publish(client, {name: ref.read()})
    return names


def unpublish_files(client: Any, names: Iterable[str]) -> None:
    """Remove what :func:`publish_files` put on the scheduler (errors are ignored: it may be gone).

    Parameters
    ----------
    client : distributed.Client
        The client.
    names : iterable of str
        The variables' names.
    """
    from distributed import Variable

    for name in names:
        with contextlib.suppress(Exception):
            Variable(name, client=client).delete()

