"""Monte-Carlo campaigns: many perturbed runs of one scenario, on a Dask cluster.

The machinery knows scenarios and FMI, nothing of the models (the robot-specific part,
what to perturb and what to measure, comes in as two callables):

``perturb(sample_id, seed) -> {component: {parameter: value}}``
    The parameter overrides of one sample (deterministic in its arguments).
``evaluate(result, context) -> {name: value}``
    The flat metrics of one run. ``result`` is the recorded
    :class:`~orchestrator.results.SimulationResult` (the rows up to the failure when the
    co-simulation failed; ``None`` if it has no row), ``context`` holds ``sample_id``,
    ``variant``, ``seed``, ``parameters`` (the overrides), ``scenario`` (the variant's
    :class:`~orchestrator.scenario.Scenario`), ``completed`` (ran to the stop time) and
    ``error`` (the failure message or ``None``).

Both must be picklable (module-level functions or instances of module-level classes):
they travel to the workers.

Execution
    Tasks of one variant and a few samples (up to :data:`MAX_SAMPLES_PER_TASK`, about
    :data:`TASKS_PER_WORKER` tasks per worker; :func:`run_samples`). The tasks run on Dask
    workers (:func:`open_client`, :mod:`orchestrator.cluster`: a ``LocalCluster`` of worker
    processes with one thread each, or any running scheduler). Before the samples, every worker opens the
    co-simulation of each variant (the warm-up: loading the FMUs once per process); the
    samples' phase is timed apart from it (:class:`CampaignOutcome`). Each worker process
    keeps one co-simulation per (scenario, variant), reset between samples with the
    sample's overrides (:mod:`orchestrator.campaign_worker`, the worker side). A sample
    whose co-simulation fails is a result (``status = "failed"``, the message in
    ``error``, metrics over the rows recorded), not an error of the campaign.

Result file (``DIR/campaign.csv``)
    One row per (variant, sample): ``sample_id``, ``variant``, ``seed``,
    ``status``, ``error``, ``wall_time_s``, every override as ``component.parameter``, then
    the metrics. The header is written once; rows are appended by the client as the tasks
    finish (``as_completed``), each flushed to the operating system at once (a crash of
    the client or a worker loses at most the row being written) and ``fsync``-ed at least
    once a second and at the end (a crash of the machine loses at most the last second).
    Re-running the same command resumes: complete rows are read and their samples skipped; a truncated
    last line (no newline, or too few fields) is cut off before appending. A worker killed
    mid-campaign loses only its running task, which the scheduler re-runs elsewhere (and a
    task that raised is retried ``retries`` times); a sample that still could not be run
    has no row and is re-run by the next invocation.
    ``DIR/campaign.json`` records what the rows depend on (``identity``: scenario, seed,
    perturbation model, FMU and design hashes, ...); resuming with a different identity is
    refused, so one file never mixes two campaigns. More samples or other variants extend
    a campaign. A lock file (``DIR/.campaign.lock``, ``flock``) keeps a second sweep from
    appending to the same file at the same time.

Errors are :class:`CampaignError` (one line).
"""

from __future__ import annotations

import contextlib
import os
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .campaign_file import (
    CSV_NAME,
    FIXED_COLUMNS,
    META_NAME,
    META_SCHEMA,
    CampaignError,
    RowWriter,
    check_resume,
    file_digest,
    label,
    lock_folder,
    plain,
    read_rows,
    write_json_atomic,
)
from .campaign_worker import (
    Evaluate,
    Perturb,
    check_overrides,
    rerun_sample,
    run_sample,
    run_samples,
    warm_up,
)
from .cluster import open_client, worker_addresses
from .errors import one_line
from .scenario import Scenario, ScenarioError, checked_model_descriptions, parameters_problems

__all__ = ["Campaign", "CampaignError", "CampaignOutcome", "CSV_NAME", "META_NAME", "FIXED_COLUMNS", "Evaluate",
           "Perturb", "read_rows", "run_campaign", "run_sample", "run_samples", "rerun_sample", "warm_up",
           "open_client", "file_digest", "validate_campaign", "check_resume"]


@dataclass(frozen=True)
class Campaign:
    """What to run: ``samples`` samples of ``scenario`` for each of ``variants``.

    Parameters
    ----------
    scenario : Scenario
        The base scenario.
    variants : tuple of str or None
        The variants to run (``None``: the base scenario).
    samples : int
        The samples per variant (ids ``0 .. samples - 1``).
    seed : int
        The campaign's seed, passed to ``perturb``.
    perturb, evaluate : callable
        See the module docstring; both picklable.
    identity : Mapping, optional
        Everything the rows depend on beyond the sample id and variant; stored in
        ``campaign.json`` and must match when a campaign is resumed.
    retries : int, optional
        How often the scheduler retries a task that raised.
    """

    scenario: Scenario
    variants: tuple[str | None, ...]
    samples: int
    seed: int
    perturb: Perturb
    evaluate: Evaluate
    identity: Mapping[str, Any] = field(default_factory=dict)
    retries: int = 2


@dataclass
class CampaignOutcome:
    """What :func:`run_campaign` did.

    Parameters
    ----------
    rows : list of dict
        Every complete row of the file after the run (old and new), as read back.
    new_rows : int
        The rows this run wrote.
    skipped : int
        Samples that already had a row.
    lost : list of tuple
        ``(variant, sample_id, reason)`` of the tasks that could not be run this time.
    csv_path : Path
        The campaign file.
    wall_time_s : float
        Wall time of :func:`run_campaign` (preparation, warm-up and samples).
    warmup_s : float, optional
        Wall time of the workers' warm-up (opening the co-simulations).
    samples_s : float, optional
        Wall time of the samples' phase: first submission to the last row on disk.
    """

    rows: list[dict[str, str]]
    new_rows: int
    skipped: int
    lost: list[tuple[str, int, str]]
    csv_path: Path
    wall_time_s: float
    warmup_s: float = 0.0
    samples_s: float = 0.0

    @property
    def samples_per_s(self) -> float | None:
        """Throughput of the samples' phase (new rows per second), ``None`` without rows."""
        return self.new_rows / self.samples_s if self.new_rows and self.samples_s > 0 else None


#: Most samples in one task, and the fewest tasks per worker a campaign aims at.
MAX_SAMPLES_PER_TASK = 8
TASKS_PER_WORKER = 16


def _tasks(todo: Sequence[tuple[str | None, int]], workers: int) -> list[tuple[str | None, list[int]]]:
    """Group the (variant, sample) pairs into tasks of up to :data:`MAX_SAMPLES_PER_TASK` samples of one variant.

    Small enough that every worker gets about :data:`TASKS_PER_WORKER` of them (fewer,
    larger tasks cut the per-task cost of the scheduler and the client; enough of them keep
    the workers evenly loaded to the end).
    """
    tasks: list[tuple[str | None, list[int]]] = []
    variants = list(dict.fromkeys(v for v, _ in todo))
    for variant in variants:
        sids = [s for v, s in todo if v == variant]
        size = max(1, min(MAX_SAMPLES_PER_TASK, len(sids) // (TASKS_PER_WORKER * workers)))
        tasks += [(variant, sids[i:i + size]) for i in range(0, len(sids), size)]
    return tasks


def _warm_up_workers(client: Any, workers: Sequence[str], campaign: Campaign,
                     variants: Sequence[str | None], log: Callable[[str], Any]) -> None:
    futures = [client.submit(warm_up, campaign.scenario, tuple(variants), workers=[w],
                             allow_other_workers=False, pure=False, key=f"warm-up-{uuid.uuid4().hex[:8]}")
               for w in workers]
    for fut in futures:
        try:
            problems = fut.result()
        except Exception as exc:  # noqa: BLE001 - e.g. the worker died: the samples open lazily
            problems = [one_line(exc)]
        for problem in problems:
            log(f"warm-up of a worker: {problem}")


def validate_campaign(campaign: Campaign) -> None:
    """Check the scenario of every variant and the perturbation of sample 0 against the FMUs.

    Parameters
    ----------
    campaign : Campaign
        The campaign.

    Raises
    ------
    CampaignError
        Naming the first problem.
    """
    if campaign.samples < 1:
        raise CampaignError(f"--samples must be at least 1, got {campaign.samples}")
    if not campaign.variants:
        raise CampaignError("the campaign has no variant to run")
    overrides = check_overrides(campaign.perturb(0, campaign.seed), 0)
    for variant in campaign.variants:
        sc = campaign.scenario.with_variant(variant)
        try:
            mds = checked_model_descriptions(sc)
        except ScenarioError as exc:
            raise CampaignError(f"{sc.label}" + (f" (variant '{variant}')" if variant else "")
                                + f": {exc.problems[0]}") from None
        for comp, values in overrides.items():
            if comp not in sc.components:
                raise CampaignError(f"the perturbation names the component '{comp}', which the scenario "
                                    f"does not have")
            variables = {v.name: v for v in mds[comp].modelVariables}
            problems = parameters_problems(comp, variables, values, sc.components[comp].fmu.name)
            if problems:
                raise CampaignError(f"perturbation: {problems[0]}")


def _prepare(campaign: Campaign, out_dir: Path) -> tuple[list[str] | None, list[dict[str, str]], int, Any]:
    validate_campaign(campaign)
    check_resume(out_dir, campaign.identity)  # before anything is created
    out_dir.mkdir(parents=True, exist_ok=True)
    lock = lock_folder(out_dir)
    try:
        resuming = check_resume(out_dir, campaign.identity)  # again, under the lock
        header, rows, valid = read_rows(out_dir / CSV_NAME) if resuming else (None, [], 0)
    except BaseException:
        lock.close()
        raise
    if not resuming:
        write_json_atomic({"schema": META_SCHEMA, "identity": plain(campaign.identity),
                            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}, out_dir / META_NAME)
        with contextlib.suppress(FileNotFoundError):
            (out_dir / CSV_NAME).unlink()  # an empty leftover
    return header, rows, valid, lock


def run_campaign(campaign: Campaign, out_dir: str | os.PathLike, client: Any, *,
                 progress: Callable[[int, int], Any] | None = None,
                 on_row: Callable[[dict[str, Any]], Any] | None = None,
                 log: Callable[[str], Any] = lambda message: None) -> CampaignOutcome:
    """Run (or resume) ``campaign`` on ``client``, writing ``out_dir/campaign.csv``.

    Parameters
    ----------
    campaign : Campaign
        What to run.
    out_dir : path-like
        The campaign folder (created if needed; resumed if it holds this campaign).
    client : distributed.Client
        Where to run the tasks (:func:`open_client`).
    progress : callable, optional
        ``progress(done, n)``: ``n`` is the number of samples this invocation runs,
        ``done`` how many of them have finished; called with ``done = 0`` before the first
        task finishes and after each finished task.
    on_row : callable, optional
        ``on_row(row)``, called after each row is on disk (tests use it to kill workers
        mid-campaign).
    log : callable, optional
        ``log(message)`` for what the user should know (resuming, warm-up problems).

    Returns
    -------
    CampaignOutcome

    Raises
    ------
    CampaignError
        If the campaign is not valid, the folder holds another campaign or is locked, or a
        sample raised one.
    """
    from distributed import as_completed

    started = time.perf_counter()
    out_dir = Path(out_dir)
    header, rows, valid, lock = _prepare(campaign, out_dir)
    done = {(r["variant"], r["sample_id"]) for r in rows}
    todo = [(v, s) for v in campaign.variants for s in range(campaign.samples)
            if (label(v), str(s)) not in done]
    skipped = len(campaign.variants) * campaign.samples - len(todo)
    if skipped:
        log(f"resuming: {skipped} sample(s) already in {out_dir / CSV_NAME}, {len(todo)} to run")
    try:
        writer = RowWriter(out_dir / CSV_NAME, header, valid)
    except BaseException:
        lock.close()
        raise
    lost: list[tuple[str, int, str]] = []
    new_rows = 0
    token = uuid.uuid4().hex[:8]
    futures = {}
    warmup_s = samples_s = 0.0
    try:
        workers = worker_addresses(client)
        if todo:
            t_warm = time.perf_counter()
            pending = {v for v, _ in todo}
            _warm_up_workers(client, workers, campaign, [v for v in campaign.variants if v in pending], log)
            warmup_s = time.perf_counter() - t_warm
        t_samples = time.perf_counter()
        for variant, sids in _tasks(todo, max(1, len(workers))):  # grouped by variant
            fut = client.submit(run_samples, campaign.scenario, variant, sids, campaign.seed, campaign.perturb,
                                campaign.evaluate, key=f"samples-{label(variant)}-{sids[0]}-{sids[-1]}-{token}",
                                retries=campaign.retries, pure=False)
            futures[fut] = (variant, sids)
        finished = 0
        if progress is not None and todo:
            progress(0, len(todo))
        for fut in as_completed(list(futures)):
            variant, sids = futures[fut]
            try:
                task_rows = fut.result()
            except CampaignError:
                raise
            except Exception as exc:  # noqa: BLE001 - a task that could not be run
                text = one_line(exc)
                lost.extend((label(variant), sid, f"{type(exc).__name__}: {text}") for sid in sids)
            else:
                for row in task_rows:
                    has_metrics = bool(row.pop("_has_metrics", True))
                    writer.write(row, has_metrics=has_metrics)
                    new_rows += 1
                    if on_row is not None:
                        on_row(row)
            finished += len(sids)
            if progress is not None:
                progress(finished, len(todo))
        samples_s = time.perf_counter() - t_samples
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
    finally:
        writer.close()
        lock.close()
    _, rows, _ = read_rows(out_dir / CSV_NAME)
    return CampaignOutcome(rows=rows, new_rows=new_rows, skipped=skipped, lost=lost,
                           csv_path=out_dir / CSV_NAME, wall_time_s=time.perf_counter() - started,
                           warmup_s=warmup_s, samples_s=samples_s)
