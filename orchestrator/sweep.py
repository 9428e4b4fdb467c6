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
    :data:`TASKS_PER_WORKER` tasks per worker; :func:`run_samples`). The tasks run on Dask workers (:func:`open_client`: a
    ``LocalCluster`` of worker processes with one thread each, or any running scheduler).
    Before the samples, every worker opens the co-simulation of each variant (the
    warm-up: loading the FMUs once per process); the samples' phase is timed apart from
    it (:class:`CampaignOutcome`). Each worker process keeps one co-simulation per (scenario, variant)
    (:func:`run_sample`, a module-level cache); between samples it is reset
    (``fmi2Reset`` + re-initialisation, :meth:`CoSimulation.reset`) with the sample's
    overrides; a parameter an earlier sample overrode and this one does not goes back to
    its scenario value (or the FMU's start value). A lock keeps one co-simulation running
    per process at a time (FMUs share the interpreter). A sample whose co-simulation fails
    is a result (``status = "failed"``, the message in ``error``, metrics over the rows
    recorded), not an error of the campaign.

Result file (``DIR/campaign.csv``)
    One row per (variant, sample): ``sample_id``, ``variant``, ``seed``,
    ``status``, ``error``, ``wall_time_s``, every override as ``component.parameter``, then
    the metrics. The header is written once; rows are appended by the client as the tasks
    finish (``as_completed``), each flushed to the operating system at once (a crash of
    the client or a worker loses at most the row being written) and ``fsync``-ed at least
    once a second and at the end (a crash of the machine loses at most the last second). Re-running the
    same command resumes: complete rows are read and their samples skipped; a truncated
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

import atexit
import contextlib
import hashlib
import json
import logging
import os
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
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
from .master import CoSimulation, SimulationError
from .results import SimulationResult
from .scenario import Scenario, ScenarioError, parameter_problem, read_model_descriptions, validate_against_fmus

__all__ = ["Campaign", "CampaignError", "CampaignOutcome", "CSV_NAME", "META_NAME", "FIXED_COLUMNS",
           "read_rows", "run_campaign", "run_sample", "run_samples", "rerun_sample", "warm_up", "open_client", "file_digest",
           "validate_campaign", "check_resume"]

Perturb = Callable[[int, int], Mapping[str, Mapping[str, Any]]]
Evaluate = Callable[[SimulationResult | None, Mapping[str, Any]], Mapping[str, Any]]


@dataclass(frozen=True)
class Campaign:
    """What to run: ``samples`` samples of ``scenario`` for each of ``variants``.

    ``identity`` is everything the rows depend on beyond the sample id and variant; it is
    stored in ``campaign.json`` and must match when a campaign is resumed.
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
    """What :func:`run_campaign` did."""

    rows: list[dict[str, str]]
    """Every complete row of the file after the run (old and new), as read back."""
    new_rows: int
    skipped: int
    """Samples that already had a row."""
    lost: list[tuple[str, int, str]]
    """(variant, sample_id, reason) of the tasks that could not be run this time."""
    csv_path: Path
    wall_time_s: float
    """Wall time of :func:`run_campaign` (preparation, warm-up and samples)."""
    warmup_s: float = 0.0
    """Wall time of the workers' warm-up (opening the co-simulations)."""
    samples_s: float = 0.0
    """Wall time of the samples' phase: first submission to the last row on disk."""

    @property
    def samples_per_s(self) -> float | None:
        """Throughput of the samples' phase (new rows per second), ``None`` without rows."""
        return self.new_rows / self.samples_s if self.new_rows and self.samples_s > 0 else None


# --------------------------------------------------------------------------------------
# worker side

_LOCK = threading.Lock()
_CACHE: dict[tuple[str, str | None], CoSimulation] = {}
_APPLIED: dict[tuple[str, str | None], set[tuple[str, str]]] = {}


def _scenario_key(scenario: Scenario) -> str:
    raw = json.dumps(scenario.raw, sort_keys=True, default=str)
    return hashlib.sha256(f"{scenario.base_dir}\0{raw}".encode()).hexdigest()


def _close_all() -> None:
    for cs in list(_CACHE.values()):
        with contextlib.suppress(Exception):
            cs.close()
    _CACHE.clear()
    _APPLIED.clear()


atexit.register(_close_all)


def _workdir() -> str | None:
    """The Dask worker's local directory (cleaned by Dask even if the worker is killed)."""
    try:
        from distributed import get_worker
        return get_worker().local_directory
    except (ImportError, ValueError):
        return None


def _start_value(variable: Any) -> Any:
    start = variable.start
    if variable.type == "Real":
        return float(start) if start is not None else 0.0
    if variable.type in ("Integer", "Enumeration"):
        return int(start) if start is not None else 0
    if variable.type == "Boolean":
        return str(start).lower() in ("true", "1") if start is not None else False
    return start if start is not None else ""


def _with_defaults(cs: CoSimulation, key: tuple[str, str | None],
                   overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """``overrides`` plus, for what an earlier sample set and this one does not, the defaults."""
    params = {c: dict(v) for c, v in overrides.items()}
    previous = _APPLIED.get(key, set())
    for comp, name in previous:
        if name in params.get(comp, {}):
            continue
        scenario_value = cs.scenario.components[comp].parameters.get(name)
        if scenario_value is None:
            variable = next(v for v in cs.model_descriptions[comp].modelVariables if v.name == name)
            scenario_value = _start_value(variable)
        params.setdefault(comp, {})[name] = scenario_value
    _APPLIED[key] = previous | {(c, n) for c, v in overrides.items() for n in v}
    return params


def _cosimulation(scenario: Scenario, variant: str | None) -> tuple[tuple[str, str | None], CoSimulation]:
    key = (_scenario_key(scenario), variant)
    cs = _CACHE.get(key)
    if cs is None or cs.state == "closed":
        cs = CoSimulation(scenario, variant=variant, workdir=_workdir())
        cs.open()
        _CACHE[key] = cs
        _APPLIED[key] = set()
    return key, cs


def _drop(key: tuple[str, str | None], cs: CoSimulation) -> None:
    _CACHE.pop(key, None)
    _APPLIED.pop(key, None)
    with contextlib.suppress(Exception):
        cs.close()


def _flatten_overrides(overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    return {f"{c}.{n}": overrides[c][n] for c in sorted(overrides) for n in sorted(overrides[c])}


def _check_overrides(overrides: Any, sample_id: int) -> Mapping[str, Mapping[str, Any]]:
    if not isinstance(overrides, Mapping) or not all(isinstance(v, Mapping) for v in overrides.values()):
        raise CampaignError(f"the perturbation of sample {sample_id} is not a mapping "
                            f"component -> {{parameter: value}}")
    return overrides


def run_sample(scenario: Scenario, variant: str | None, sample_id: int, seed: int,
               perturb: Perturb, evaluate: Evaluate) -> dict[str, Any]:
    """Run one sample (on a worker) and return its row.

    The co-simulation of (scenario, variant) is opened once per process and reset for each
    sample. A failing co-simulation gives a row with ``status = "failed"``.
    """
    with _LOCK:
        started = time.perf_counter()
        overrides = _check_overrides(perturb(sample_id, seed), sample_id)
        key, cs = _cosimulation(scenario, variant)
        error, result = None, None
        try:
            params = _with_defaults(cs, key, overrides)
            if cs.state == "open":  # freshly opened
                for comp, values in params.items():
                    cs.set_parameters(comp, values)
                cs.initialise()
            else:
                cs.reset(parameters=params)
            result = cs.run()
        except SimulationError as exc:
            error, result = str(exc), exc.result
            _drop(key, cs)  # a failed instance is not reused: the next sample opens afresh
        except ScenarioError as exc:
            _drop(key, cs)
            raise CampaignError(f"sample {sample_id}: {exc}") from None
        except BaseException:
            _drop(key, cs)  # the instance cannot be trusted: the retry opens a fresh one
            raise
        if result is not None and len(result) == 0:
            result = None
        completed = error is None
        context = {"sample_id": sample_id, "variant": variant, "seed": seed, "parameters": overrides,
                   "scenario": cs.scenario, "completed": completed, "error": error}
        metrics = dict(evaluate(result, context)) if result is not None else {}
        row: dict[str, Any] = {"sample_id": sample_id, "variant": label(variant), "seed": seed,
                               "status": "ok" if completed else "failed", "error": error,
                               "wall_time_s": time.perf_counter() - started}
        row.update(_flatten_overrides(overrides))
        clash = [k for k in metrics if k in row]
        if clash:
            raise CampaignError(f"metric names clash with the row's columns: {', '.join(clash)}")
        row.update(metrics)
        row["_has_metrics"] = bool(metrics)
        return row


def run_samples(scenario: Scenario, variant: str | None, sample_ids: Sequence[int], seed: int,
                perturb: Perturb, evaluate: Evaluate) -> list[dict[str, Any]]:
    """:func:`run_sample` for each of ``sample_ids`` (one task of a campaign); their rows."""
    return [run_sample(scenario, variant, sid, seed, perturb, evaluate) for sid in sample_ids]


#: Most samples in one task, and the fewest tasks per worker a campaign aims at.
MAX_SAMPLES_PER_TASK = 8
TASKS_PER_WORKER = 16


def _one_line(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _workers(client: Any) -> list[str]:
    """The addresses of the scheduler's workers (none if it cannot tell)."""
    try:
        return list(client.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001 - unknown: the samples open their co-simulations lazily
        return []


def _tasks(todo: Sequence[tuple[str | None, int]], workers: int) -> list[tuple[str | None, list[int]]]:
    """Group the (variant, sample) pairs into tasks of up to :data:`MAX_SAMPLES_PER_TASK`
    samples of one variant, small enough that every worker gets about
    :data:`TASKS_PER_WORKER` of them (fewer, larger tasks cut the per-task cost of the
    scheduler and the client; enough of them keep the workers evenly loaded to the end).
    """
    tasks: list[tuple[str | None, list[int]]] = []
    variants = list(dict.fromkeys(v for v, _ in todo))
    for variant in variants:
        sids = [s for v, s in todo if v == variant]
        size = max(1, min(MAX_SAMPLES_PER_TASK, len(sids) // (TASKS_PER_WORKER * workers)))
        tasks += [(variant, sids[i:i + size]) for i in range(0, len(sids), size)]
    return tasks


def warm_up(scenario: Scenario, variants: Sequence[str | None]) -> list[str]:
    """Open (on a worker) the co-simulation of each variant, as :func:`run_sample` would;
    returns the problems met (one line each; the samples then report them as failures).
    """
    problems = []
    with _LOCK:
        for variant in variants:
            try:
                _cosimulation(scenario, variant)
            except Exception as exc:  # noqa: BLE001 - reported, and met again by the samples
                text = _one_line(exc)
                problems.append(f"{label(variant)}: {text}")
    return problems


def _warm_up_workers(client: Any, workers: Sequence[str], campaign: Campaign,
                     variants: Sequence[str | None], log: Callable[[str], Any]) -> None:
    futures = [client.submit(warm_up, campaign.scenario, tuple(variants), workers=[w],
                             allow_other_workers=False, pure=False, key=f"warm-up-{uuid.uuid4().hex[:8]}")
               for w in workers]
    for fut in futures:
        try:
            problems = fut.result()
        except Exception as exc:  # noqa: BLE001 - e.g. the worker died: the samples open lazily
            problems = [_one_line(exc)]
        for problem in problems:
            log(f"warm-up of a worker: {problem}")


def rerun_sample(scenario: Scenario, variant: str | None, sample_id: int, seed: int,
                 perturb: Perturb) -> tuple[SimulationResult | None, str | None]:
    """Run one sample again in this process (fresh FMUs): ``(result or None, error or None)``."""
    overrides = _check_overrides(perturb(sample_id, seed), sample_id)
    with CoSimulation(scenario, variant=variant) as cs:
        for comp, values in overrides.items():
            cs.set_parameters(comp, values)
        try:
            cs.initialise()
            return cs.run(), None
        except SimulationError as exc:
            result = exc.result
            return (result if result is not None and len(result) else None), str(exc)


# --------------------------------------------------------------------------------------
# client side


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None,
                timeout: float = 10.0) -> Iterator[Any]:
    """A ``distributed.Client``: to ``scheduler`` if given, else to a new ``LocalCluster``
    of ``workers`` worker processes (one thread each, no dashboard), closed on exit.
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
            text = _one_line(exc)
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


def validate_campaign(campaign: Campaign) -> None:
    """Check the scenario of every variant against its FMUs and the perturbation of sample 0
    against the FMUs' parameters; raise :class:`CampaignError` naming the first problem.
    """
    if campaign.samples < 1:
        raise CampaignError(f"--samples must be at least 1, got {campaign.samples}")
    if not campaign.variants:
        raise CampaignError("the campaign has no variant to run")
    overrides = _check_overrides(campaign.perturb(0, campaign.seed), 0)
    for variant in campaign.variants:
        sc = campaign.scenario.with_variant(variant)
        mds, problems = read_model_descriptions(sc)
        problems = problems or validate_against_fmus(sc, mds)
        if problems:
            raise CampaignError(f"{sc.label}" + (f" (variant '{variant}')" if variant else "") + f": {problems[0]}")
        for comp, values in overrides.items():
            if comp not in sc.components:
                raise CampaignError(f"the perturbation names the component '{comp}', which the scenario "
                                    f"does not have")
            variables = {v.name: v for v in mds[comp].modelVariables}
            for name, value in values.items():
                problem = parameter_problem(comp, variables, name, value, sc.components[comp].fmu.name)
                if problem:
                    raise CampaignError(f"perturbation: {problem}")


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

    ``progress(k, n)`` is called after each finished task (n = tasks of this invocation);
    ``on_row(row)`` after each row is on disk (tests use it to kill workers mid-campaign).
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
        workers = _workers(client)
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
                text = _one_line(exc)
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
