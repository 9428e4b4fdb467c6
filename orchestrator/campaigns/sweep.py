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
    :class:`~orchestrator.scenario.Scenario`, its FMUs in the worker's cache),
    ``completed`` (ran to the stop time) and ``error`` (the failure message or ``None``).

Both must be picklable (module-level functions or instances of module-level classes):
they travel to the workers. A callable that reads files is a :class:`WithFiles`
(``WithFiles.of(Metrics, design_path=ShippedFile.of(path))``), built on each worker with its
copy of the files.

What travels
    Nothing a worker runs relies on the client's paths (:mod:`orchestrator.campaigns.content`,
    :mod:`orchestrator.campaigns.jobs`): the FMUs of the variants run and the callables'
    files are published once on the scheduler by sha256, and so is each variant's job (its
    scenario as data, the files as (name, sha256) references, the callables); a task
    carries the job's reference and its sample ids. A worker makes them local in its cache
    (:mod:`orchestrator.campaigns.cache`: fetched by the first task that needs them,
    verified by their hash, a corrupted entry reported in one line and fetched again). The
    scheduler's copies are removed when the campaign ends.

Execution
    Nothing is written before the campaign is validated, a worker is connected and every
    worker imports what the tasks need (:func:`~orchestrator.campaigns.cluster.check_workers`). Tasks
    hold one variant and up to :data:`MAX_SAMPLES_PER_TASK` samples, fewer as the campaign
    nears its end (each about 1/:data:`TASK_SHARE` of a worker's share of the samples not yet
    given out), and are submitted as the campaign goes, at most :data:`IN_FLIGHT_PER_THREAD`
    per worker thread ahead, so the client's memory does not grow with the number of samples.
    Before the samples, every worker present gets the files and opens the co-simulation of
    each variant (the warm-up, timed apart:
    :class:`CampaignOutcome`); each worker process keeps one co-simulation per (scenario,
    variant), reset between samples (:mod:`orchestrator.campaigns.worker`). A sample whose
    co-simulation fails is a row (``status = "failed"``), not an error of the campaign.

Result file (``DIR/campaign.csv``)
    One row per (variant, sample): ``sample_id``, ``variant``, ``seed``, ``status``,
    ``error``, ``wall_time_s``, every override as ``component.parameter``, the metrics;
    appended by the client as the tasks finish, each row flushed at once and ``fsync``-ed
    at least once a second and at the end. The client keeps no row (a bit per sample says
    which are on disk: none is written twice); summaries read the file back as a stream
    (:mod:`orchestrator.campaigns.rows`). A worker killed mid-campaign loses only its
    running task (rows are written when a task has finished), which the scheduler re-runs
    elsewhere (a task that raised is retried ``retries`` times); a sample that still could
    not be run has no row. Re-running the same command resumes (a truncated last line is
    cut off); ``DIR/campaign.json`` holds the campaign's ``identity`` and a different one
    is refused; a lock (``DIR/.campaign.lock``) keeps a second sweep out.
    ``docs/campaign.md`` has the whole contract.

Errors are :class:`CampaignError` (one line).
"""

from __future__ import annotations

import contextlib
import os
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from ..errors import one_line
from .cluster import (
    can_fork_here,
    check_workers,
    in_background,
    on_each_worker,
    open_client,
    publish,
    publish_files,
    start_worker_server,
    unpublish_files,
    wait_for_worker,
    worker_addresses,
)
from .content import ShippedFile, ShippingError, WithFiles, ship_scenario
from .jobs import JobRef, ShippedJob, pickled_job, run_shipped_samples, warm_up_shipped
from .result_file import (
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
    write_json_atomic,
)
from .rows import ColumnTable, SampleSet, read_rows, read_table, scan_done
from .spec import Campaign, CampaignOutcome, validate_campaign
from .worker import (
    Evaluate,
    Perturb,
    rerun_sample,
    run_sample,
    run_samples,
    warm_up,
)

__all__ = ["Campaign", "CampaignError", "CampaignOutcome", "CSV_NAME", "META_NAME", "FIXED_COLUMNS", "ColumnTable",
           "Evaluate", "Perturb", "ShippedFile", "ShippingError", "WithFiles", "read_rows", "read_table",
           "run_campaign", "run_sample", "run_samples", "rerun_sample", "warm_up", "open_client", "file_digest",
           "validate_campaign", "check_resume", "scan_done", "can_fork_here", "in_background",
           "start_worker_server", "worker_modules"]


#: Most samples in one task; a task holds about 1/TASK_SHARE of a worker's share of the samples left.
MAX_SAMPLES_PER_TASK = 16
TASK_SHARE = 3
#: Tasks submitted ahead per worker thread, and at least (the window is resized as workers come and go).
IN_FLIGHT_PER_THREAD = 4
MIN_IN_FLIGHT = 16
#: How long to wait for a first worker, and for the workers' warm-up [s].
WORKER_WAIT_S = 30.0
WARMUP_WAIT_S = 300.0


def _todo(campaign: Campaign, done: SampleSet, workers: int) -> tuple[int, Iterator[tuple[str | None, list[int]]]]:
    """The number of samples to run and their tasks, made as they are needed.

    A task holds samples of one variant: about 1/:data:`TASK_SHARE` of a worker's share of
    the samples not yet in a task, at most :data:`MAX_SAMPLES_PER_TASK` and at least one.
    The tasks shrink as the campaign goes: the first ones are large (few tasks, so little of
    the scheduler's and the client's cost per task, and few round trips in which a worker
    waits for its next task), the last ones small, so the workers finish together.
    """
    counts = {v: campaign.samples - done.count(label(v), campaign.samples) for v in campaign.variants}

    def tasks() -> Iterator[tuple[str | None, list[int]]]:
        left = sum(counts.values())
        for variant in counts:
            chunk: list[int] = []
            for sid in range(campaign.samples):
                if (label(variant), sid) in done:
                    continue
                chunk.append(sid)
                if len(chunk) >= max(1, min(MAX_SAMPLES_PER_TASK, left // (TASK_SHARE * workers))):
                    left -= len(chunk)
                    yield variant, chunk
                    chunk = []
            if chunk:
                left -= len(chunk)
                yield variant, chunk
    return sum(counts.values()), tasks()


def _module_of(obj: Any) -> str | None:
    if isinstance(obj, WithFiles):
        obj = obj.factory
    return getattr(obj, "__module__", None) or type(obj).__module__


def worker_modules(perturb: Any, evaluate: Any) -> list[str]:
    """The modules a campaign's tasks import on a worker: the tasks' own, and those of its callables.

    Parameters
    ----------
    perturb, evaluate : object
        The campaign's callables (a :class:`WithFiles`, a function or instance, or their class).

    Returns
    -------
    list of str
        Sorted (what :func:`~orchestrator.campaigns.cluster.check_workers` checks, and what a local
        cluster's workers import before they start: :func:`~orchestrator.campaigns.cluster.open_client`).
    """
    return sorted({_module_of(run_shipped_samples), _module_of(perturb), _module_of(evaluate)} - {None})


def _jobs(campaign: Campaign, store: str) -> dict[str | None, ShippedJob]:
    jobs = {}
    for variant in campaign.variants:
        try:
            shipped = ship_scenario(campaign.scenario, variant)
        except OSError as exc:
            raise CampaignError(f"cannot read an FMU of variant {label(variant)}: {exc.strerror or exc}") from None
        jobs[variant] = ShippedJob(shipped, campaign.seed, campaign.perturb, campaign.evaluate, store)
    return jobs


def _warm_up_workers(client: Any, jobs: Sequence[JobRef], log: Callable[[str], Any],
                     notes: list[str]) -> None:
    """Ship the files to every worker and open the co-simulations there; not waiting for workers that leave."""
    answers = on_each_worker(client, warm_up_shipped, list(jobs), timeout=WARMUP_WAIT_S, name="warm-up")
    for worker, (outcome, value) in sorted(answers.items()):
        if outcome == "ok":
            problems = value["problems"]
            for note in value["notes"]:
                log(note)
                notes.append(note)
        else:  # e.g. the worker died: the samples open lazily where they run
            problems = [one_line(value) if outcome == "error" else
                        ("it left" if outcome == "left" else f"no answer within {WARMUP_WAIT_S:g} s")]
        for problem in problems:
            log(f"warm-up of worker {worker}: {problem}")


def _prepare(campaign: Campaign, out_dir: Path, lock: Any) -> tuple[list[str] | None, int, SampleSet, Any]:
    """Create the folder and take its lock (unless held), read what is done, write the identity."""
    if lock is None:
        out_dir.mkdir(parents=True, exist_ok=True)
        lock = lock_folder(out_dir)
    try:
        resuming = check_resume(out_dir, campaign.identity)  # again, under the lock
        header, valid, done = scan_done(out_dir / CSV_NAME) if resuming else (None, 0, SampleSet())
    except BaseException:
        lock.close()
        raise
    if not resuming:
        write_json_atomic({"schema": META_SCHEMA, "identity": plain(campaign.identity),
                           "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}, out_dir / META_NAME)
        with contextlib.suppress(FileNotFoundError):
            (out_dir / CSV_NAME).unlink()  # an empty leftover
    return header, valid, done, lock


def _window(client: Any) -> int:
    try:
        threads = sum(client.nthreads().values())
    except Exception:  # noqa: BLE001 - unknown: the minimum
        threads = 0
    return max(MIN_IN_FLIGHT, IN_FLIGHT_PER_THREAD * threads)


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
        ``log(message)`` for what the user should know (resuming, warm-up problems, a
        corrupted cache entry replaced on a worker).

    Returns
    -------
    CampaignOutcome

    Raises
    ------
    CampaignError
        If the campaign is not valid, the folder holds another campaign or is locked, no
        worker is connected or a worker cannot import what the tasks need (all before
        anything is written), or a sample raised one.
    """
    from distributed import as_completed

    started = time.perf_counter()
    out_dir = Path(out_dir)
    validate_campaign(campaign)
    check_resume(out_dir, campaign.identity)  # before anything is created
    lock = lock_folder(out_dir) if out_dir.is_dir() else None  # another sweep writing there: refused now
    store = f"orchestrator-campaign-{uuid.uuid4().hex[:12]}"
    published: list[str] = []
    futures: dict[Any, tuple[str | None, list[int]]] = {}
    writer = None
    try:
        jobs = _jobs(campaign, store)
        wait_for_worker(client, WORKER_WAIT_S)
        check_workers(client, worker_modules(campaign.perturb, campaign.evaluate), log=log)
        header, valid, done, lock = _prepare(campaign, out_dir, lock)
        writer = RowWriter(out_dir / CSV_NAME, header, valid)
        n_todo, tasks = _todo(campaign, done, max(1, len(worker_addresses(client))))
        skipped = len(campaign.variants) * campaign.samples - n_todo
        if skipped:
            log(f"resuming: {skipped} sample(s) already in {out_dir / CSV_NAME}, {n_todo} to run")
        lost: list[tuple[str, int, str]] = []
        notes: list[str] = []
        new_rows = finished = 0
        warmup_s = samples_s = 0.0
        refs: dict[str | None, JobRef] = {}
        if n_todo:
            t_warm = time.perf_counter()
            pending = [v for v in campaign.variants if campaign.samples - done.count(label(v), campaign.samples)]
            published = publish_files(client, {ref: None for v in pending for ref in jobs[v].files}, store)
            for variant in pending:  # each task carries a reference to its job, published once
                refs[variant], data = pickled_job(jobs[variant])
                published += publish(client, {refs[variant].name: data})
            _warm_up_workers(client, list(refs.values()), log, notes)
            warmup_s = time.perf_counter() - t_warm
        t_samples = time.perf_counter()
        running = as_completed()
        limit, resized = _window(client), time.monotonic()

        def submit() -> None:
            while len(futures) < limit:
                task = next(tasks, None)
                if task is None:
                    return
                variant, sids = task
                fut = client.submit(run_shipped_samples, refs[variant], sids, retries=campaign.retries, pure=False,
                                    key=f"samples-{label(variant)}-{sids[0]}-{sids[-1]}-{store[-12:]}")
                futures[fut] = task
                running.add(fut)

        submit()
        if progress is not None and n_todo:
            progress(0, n_todo)
        for fut in running:
            variant, sids = futures.pop(fut)
            try:
                answer = fut.result()
            except CampaignError:
                raise
            except Exception as exc:  # noqa: BLE001 - a task that could not be run
                text = one_line(exc)
                lost.extend((label(variant), sid, f"{type(exc).__name__}: {text}") for sid in sids)
            else:
                for note in answer["notes"]:
                    log(note)
                    notes.append(note)
                for row in answer["rows"]:
                    has_metrics = bool(row.pop("_has_metrics", True))
                    if not done.add(label(variant), row["sample_id"]):  # never twice in the file
                        log(f"{label(variant)} sample {row['sample_id']}: a second result ignored")
                        continue
                    writer.write(row, has_metrics=has_metrics)
                    new_rows += 1
                    if on_row is not None:
                        on_row(row)
            finished += len(sids)
            if progress is not None:
                progress(finished, n_todo)
            if time.monotonic() - resized > 5.0:  # workers come and go
                limit, resized = _window(client), time.monotonic()
            submit()
        samples_s = time.perf_counter() - t_samples
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
    finally:
        if writer is not None:
            writer.close()
        if published:
            unpublish_files(client, published)
        if lock is not None:
            lock.close()
    return CampaignOutcome(new_rows=new_rows, skipped=skipped, lost=lost, csv_path=out_dir / CSV_NAME,
                           wall_time_s=time.perf_counter() - started, warmup_s=warmup_s, samples_s=samples_s,
                           notes=notes)
