"""The Dask side of a campaign: a client to a running scheduler or to a local cluster.

:func:`open_client` gives the ``distributed.Client`` :func:`orchestrator.sweep.run_campaign`
submits its tasks to; :func:`worker_addresses` lists the workers it can see.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from .campaign_file import CampaignError
from .errors import one_line

__all__ = ["open_client", "worker_addresses"]


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None,
                timeout: float = 10.0) -> Iterator[Any]:
    """A ``distributed.Client``, closed on exit.

    Parameters
    ----------
    workers : int, optional
        The worker processes of a new ``LocalCluster`` (one thread each, no dashboard;
        default: one per CPU), when no ``scheduler`` is given.
    scheduler : str, optional
        The address of a running scheduler to connect to.
    timeout : float, optional
        How long to try connecting to ``scheduler`` [s].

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
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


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
