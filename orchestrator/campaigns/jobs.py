"""The tasks of a campaign on a cluster: samples whose scenario, FMUs and files travel by content.

:class:`ShippedJob` is what the tasks of one variant need (the scenario as data, the FMUs
and the callables' files as :class:`~orchestrator.campaigns.content.ShippedFile` references,
the callables, the campaign's prefix on the scheduler). It is pickled (:func:`pickled_job`)
and published once on the scheduler, like the files; a task carries only a
:class:`JobRef` (its sha256) and its sample ids, so what the client and the scheduler hold
per task is a few hundred bytes. On the worker, :func:`run_shipped_samples` fetches the
job once per process, makes it local (each file verified in the worker's cache or fetched
from the scheduler, the scenario rebuilt on the cached FMUs, a
:class:`~orchestrator.campaigns.content.WithFiles` built on the cached files; all kept per
process) and runs :func:`orchestrator.campaigns.worker.run_sample` for each sample;
:func:`warm_up_shipped` does the same up to opening the co-simulations.
"""

from __future__ import annotations

import hashlib
import pickle
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import one_line
from ..scenario import Scenario
from .cache import fetch_published, scheduler_fetch, worker_cache
from .content import ShippedFile, ShippedScenario, ShippingError, WithFiles, files_of, materialise
from .result_file import label
from .worker import Evaluate, Perturb, run_sample, warm_up

__all__ = ["JobRef", "ShippedJob", "pickled_job", "run_shipped_samples", "warm_up_shipped"]


@dataclass(frozen=True)
class ShippedJob:
    """What the tasks of one variant of a campaign need, all of it by content.

    Parameters
    ----------
    scenario : ShippedScenario
        The scenario with the variant applied (:func:`orchestrator.campaigns.content.ship_scenario`).
    seed : int
        The campaign's seed.
    perturb, evaluate : callable
        As :func:`run_sample`; a :class:`~orchestrator.campaigns.content.WithFiles` is built on
        the worker with its files from the worker's cache.
    store : str
        The prefix of the scheduler variables holding the files
        (:func:`orchestrator.campaigns.cluster.publish_files`).
    """

    scenario: ShippedScenario
    seed: int
    perturb: Perturb
    evaluate: Evaluate
    store: str

    @property
    def variant(self) -> str | None:
        """The variant run."""
        return self.scenario.variant

    @property
    def files(self) -> tuple[ShippedFile, ...]:
        """Every file the job needs: the FMUs, then the callables' files."""
        found = dict.fromkeys(ref for _, ref in self.scenario.files)
        found.update(dict.fromkeys(files_of((self.perturb, self.evaluate))))
        return tuple(found)


@dataclass(frozen=True)
class JobRef:
    """A :class:`ShippedJob` published on the scheduler: what a task carries instead of the job.

    Parameters
    ----------
    store : str
        The campaign's prefix.
    sha256 : str
        The sha256 of the pickled job.
    variant : str
        The variant's label, for messages.
    """

    store: str
    sha256: str
    variant: str

    @property
    def name(self) -> str:
        """The name of the scheduler variable holding the pickled job."""
        return f"{self.store}-job-{self.sha256}"


def pickled_job(job: ShippedJob) -> tuple[JobRef, bytes]:
    """The reference of ``job`` and the bytes to publish under its name.

    Parameters
    ----------
    job : ShippedJob
        The job (its callables pickled by value where they are not importable, as Dask does).

    Returns
    -------
    ref : JobRef
    data : bytes
    """
    import cloudpickle

    data = cloudpickle.dumps(job)
    return JobRef(job.store, hashlib.sha256(data).hexdigest(), label(job.variant)), data


#: The most jobs a worker process keeps (a few per campaign).
MAX_JOBS = 64
_JOBS: OrderedDict[str, ShippedJob] = OrderedDict()
_RESOLVE_LOCK = threading.RLock()


def _job(job: ShippedJob | JobRef) -> ShippedJob:
    """The job itself: fetched from the scheduler once per process for a reference."""
    if isinstance(job, ShippedJob):
        return job
    with _RESOLVE_LOCK:
        found = _JOBS.pop(job.sha256, None)
        if found is None:
            data = fetch_published(job.name, f"the job of variant {job.variant}")
            if hashlib.sha256(data).hexdigest() != job.sha256:
                raise ShippingError(f"the job of variant {job.variant} as fetched does not match its sha256")
            found = pickle.loads(data)  # the campaign's own job, checked against its hash
        _JOBS[job.sha256] = found
        while len(_JOBS) > MAX_JOBS:
            _JOBS.popitem(last=False)
        return found


_MATERIALISED: dict[tuple[str, str], Scenario] = {}
_BUILT: dict[tuple[Any, str], Any] = {}


def _worker_name() -> str:
    try:
        from distributed import get_worker
        return f"worker {get_worker().address}"
    except (ImportError, ValueError):
        return "this process"


def _built(obj: Any, path_of: Callable[[ShippedFile], Path], root: str) -> Any:
    if not isinstance(obj, WithFiles):
        return obj
    try:
        key = (obj, root)
        hash(key)
    except TypeError:  # unhashable arguments: built every time
        return obj.build(path_of)
    if key not in _BUILT:
        _BUILT[key] = obj.build(path_of)
    return _BUILT[key]


def _resolve(job: ShippedJob, notes: list[str]) -> tuple[Scenario, Perturb, Evaluate]:
    """The job's scenario and callables, with every file verified (or fetched) in the worker's cache."""
    cache = worker_cache()
    fetch = scheduler_fetch(job.store)
    found: list[str] = []

    def path_of(ref: ShippedFile) -> Path:
        return cache.path(ref, fetch, found)

    with _RESOLVE_LOCK:
        try:
            for ref in job.files:
                path_of(ref)
        finally:
            notes.extend(f"{_worker_name()}: {note}" for note in found)
        root = str(cache.root)
        scenario = _MATERIALISED.get((job.scenario.key, root))
        if scenario is None:
            scenario = _MATERIALISED[(job.scenario.key, root)] = materialise(job.scenario, path_of, cache.root)
        return scenario, _built(job.perturb, path_of, root), _built(job.evaluate, path_of, root)


def run_shipped_samples(job: ShippedJob | JobRef, sample_ids: Sequence[int]) -> dict[str, list[Any]]:
    """One task of a campaign: the job's files made local, then :func:`run_sample` for each sample.

    Parameters
    ----------
    job : ShippedJob or JobRef
        The variant's job, or its reference on the scheduler.
    sample_ids : sequence of int
        The task's samples.

    Returns
    -------
    dict
        ``rows``: the samples' rows; ``notes``: one line per thing the user should know
        (a corrupted cache entry replaced).

    Raises
    ------
    ShippingError
        If a file could not be fetched or verified.
    CampaignError
        As :func:`run_sample`.
    """
    notes: list[str] = []
    job = _job(job)
    scenario, perturb, evaluate = _resolve(job, notes)
    rows = [run_sample(scenario, job.variant, sid, job.seed, perturb, evaluate) for sid in sample_ids]
    return {"rows": rows, "notes": notes}


def warm_up_shipped(jobs: Sequence[ShippedJob | JobRef]) -> dict[str, list[str]]:
    """Fetch or verify the files of each job and open its co-simulation, as the first task would.

    Parameters
    ----------
    jobs : sequence of ShippedJob or JobRef
        One per variant.

    Returns
    -------
    dict
        ``problems``: one line each (the samples then meet them again), ``notes``: as
        :func:`run_shipped_samples`.
    """
    problems: list[str] = []
    notes: list[str] = []
    for ref in jobs:
        try:
            job = _job(ref)
            scenario, _, _ = _resolve(job, notes)
        except Exception as exc:  # noqa: BLE001 - reported, and met again by the samples
            problems.append(f"{ref.variant if isinstance(ref, JobRef) else label(ref.variant)}: {one_line(exc)}")
        else:
            problems += warm_up(scenario, [job.variant])
    return {"problems": problems, "notes": notes}
