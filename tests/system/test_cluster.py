"""Campaigns on a real cluster: a scheduler and workers as separate processes that cannot see the client's files.

The workers run in mount namespaces (``unshare -m``) with an empty tmpfs over the client's
FMU folder and over the project's ``build/``: the FMUs and ``design.json`` reach them by
content only. Every process is started with a timeout on what is waited for and killed at
the end of the module, also on failure.
"""

from __future__ import annotations

import csv
import functools
import json
import os
import shlex
import signal
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pytest

from orchestrator.campaigns import cluster as orchestrator_cluster
from orchestrator.campaigns import sweep
from orchestrator.campaigns.cache import cache_listing
from orchestrator.campaigns.content import file_sha256
from robot_cosim.campaigns.samples import SampleMetrics, perturbation_for
from robot_cosim.cli import main as orchestrator_main

from .conftest import paper_scenario

ROOT = Path(__file__).resolve().parents[2]
DASK = Path(sys.executable).parent / "dask"
#: Measured durations: the only columns that differ between two runs of a sample.
TIMING_COLUMNS = ("wall_time_s", "solve_time_median_s", "solve_time_p99_s", "compute_time_median_s")
SWEEP = ("--samples", "4", "--controller", "rmpct,rmpct-dc", "--stop-time", "0.5")


def _can_unshare() -> bool:
    try:
        return subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs none /mnt"], capture_output=True,
                              timeout=10).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


pytestmark = pytest.mark.skipif(not (DASK.is_file() and _can_unshare()),
                                reason="needs the dask command and mount namespaces (root)")


class ExternalCluster:
    """A ``dask scheduler`` and ``dask worker`` processes; :meth:`stop` kills them all."""

    def __init__(self, base: Path) -> None:
        self.base = base
        self.processes: list[subprocess.Popen] = []
        self.client = None
        self.scheduler_file = base / "scheduler.json"
        self._start([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(self.scheduler_file)], "scheduler")
        self.address = self._read_address(time.monotonic() + 60)

    def _read_address(self, deadline: float) -> str:
        """The scheduler's address from its file, once the scheduler has written it whole (it may be empty first)."""
        while time.monotonic() < deadline:
            try:
                return json.loads(self.scheduler_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.05)
        raise AssertionError(f"the scheduler wrote no address into {self.scheduler_file}:\n{self.log('scheduler')}")

    def log(self, name: str) -> str:
        path = self.base / f"{name}.log"
        return path.read_text()[-3000:] if path.exists() else ""

    def _start(self, cmd: list[str], name: str, env: dict | None = None) -> None:
        with open(self.base / f"{name}.log", "w") as log:
            self.processes.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=self.base,
                                                   env=env, start_new_session=True))

    def start_worker(self, name: str, hide: list[Path], env: dict | None = None) -> None:
        """A worker (a nanny and its worker process) in a mount namespace where ``hide`` are empty."""
        worker = [str(DASK), "worker", "--scheduler-file", str(self.scheduler_file), "--nthreads", "1",
                  "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard", "--name", name,
                  "--local-directory", str(self.base / f"local-{name}")]
        mounts = " && ".join(f"mount -t tmpfs none {shlex.quote(str(p))}" for p in hide)
        self._start(["unshare", "-m", "sh", "-c", f"{mounts} && exec {shlex.join(worker)}"], name,
                    env={**os.environ, **(env or {})})

    def start_worker_without_the_project(self, name: str) -> None:
        """A worker whose Python has dask but not the project (no site processing: no editable install)."""
        code = (f"import sys; sys.path.append({sysconfig.get_paths()['purelib']!r}); "
                f"from distributed.cli.dask_worker import main; main()")
        self._start([sys.executable, "-S", "-c", code, "--scheduler-file", str(self.scheduler_file),
                     "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1", "--no-dashboard", "--name", name,
                     "--local-directory", str(self.base / f"local-{name}")], name)

    def connect(self, workers: int) -> None:
        from distributed import Client

        if self.client is None:
            self.client = Client(self.address, timeout=30)
        self.client.wait_for_workers(workers, timeout=90)

    def worker_named(self, name: str) -> str:
        info = self.client.scheduler_info()["workers"]
        return next(address for address, worker in info.items() if worker.get("name") == name)

    def stop(self) -> None:
        if self.client is not None:
            try:
                self.client.close(timeout=5)
            except Exception:  # noqa: BLE001 - the cluster goes anyway
                pass
        for proc in self.processes:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        for proc in self.processes:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass


@pytest.fixture(scope="module")
def cluster(project_fmus, tmp_path_factory):
    """A scheduler and two workers that see neither the client's FMU folder nor build/.

    Worker ``wA`` keeps its cache in a folder of the test (``ORCHESTRATOR_CACHE_DIR``),
    ``wB`` in its Dask local directory (the default: a restarted ``wB`` starts empty).
    """
    base = tmp_path_factory.mktemp("cluster")
    hidden = [project_fmus, ROOT / "build"]
    (ROOT / "build").mkdir(exist_ok=True)
    external = ExternalCluster(base)
    try:
        external.start_worker("wA", hidden, env={"ORCHESTRATOR_CACHE_DIR": str(base / "cache-wA")})
        external.start_worker("wB", hidden)
        try:
            external.connect(2)
        except Exception:
            pytest.fail("the workers did not join:\n" + external.log("wA") + external.log("wB"))
        yield external
    finally:
        external.stop()


def _sweep(project_fmus, out, *extra, timeout=180):
    cmd = [sys.executable, "-m", "orchestrator", "sweep", "--no-build", "--fmu-dir", str(project_fmus),
           "--out", str(out), *SWEEP, *extra]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def _rows(out):
    with open(out / sweep.CSV_NAME, newline="") as f:
        return list(csv.DictReader(f))


def _by_sample(rows):
    return {(r["variant"], r["sample_id"]): {k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows}


@pytest.fixture(scope="module")
def local_rows(project_fmus, tmp_path_factory):
    """The rows of the test sweep on a local cluster of two workers."""
    out = tmp_path_factory.mktemp("local") / "campaign"
    proc = _sweep(project_fmus, out, "--workers", "2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return _by_sample(_rows(out))


def _leftover_variables(client):
    return client.run_on_scheduler(lambda dask_scheduler: sorted(
        n for n in dask_scheduler.extensions["variables"].variables if n.startswith("orchestrator-campaign-")))


def test_workers_that_cannot_see_the_fmus_give_the_rows_of_a_local_cluster(cluster, project_fmus, local_rows,
                                                                           tmp_path):
    client = cluster.client
    assert (project_fmus / "RmpcT.fmu").is_file()
    for folder in (project_fmus, ROOT / "build"):  # really hidden from every worker (empty, or not there)
        seen = client.run(lambda path: os.listdir(path) if os.path.isdir(path) else [], str(folder))
        assert len(seen) == 2 and all(entries == [] for entries in seen.values()), seen
    assert not any(client.run(os.path.exists, str(project_fmus / "RmpcT.fmu")).values())

    proc = _sweep(project_fmus, tmp_path / "campaign", "--scheduler", cluster.address)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _rows(tmp_path / "campaign")
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert _by_sample(rows) == local_rows  # every column but the measured durations

    # each worker holds the FMUs and the design by sha256, verified; nothing is left on the scheduler
    needed = {"Reference.fmu", "TcpEstimator.fmu", "RmpcT.fmu", "RmpcTDC.fmu", "Plant5R.fmu", "design.json"}
    for address, listing in client.run(cache_listing).items():
        names = {name for _, name, _ in listing["files"]}
        assert needed <= names and all(good for _, _, good in listing["files"]), (address, listing)
        assert not listing["root"].startswith(str(project_fmus))
    assert _leftover_variables(client) == []


def test_native_fmus_reach_the_workers_by_content_too(cluster, project_fmus, tmp_path):
    """``--fmu-kind native``: the CTC system, every block native, gives the rows of a local cluster."""
    native = ("--fmu-kind", "native", "--controller", "ctc")
    local = _sweep(project_fmus, tmp_path / "local", "--workers", "2", *native)
    remote = _sweep(project_fmus, tmp_path / "remote", "--scheduler", cluster.address, *native)
    assert local.returncode == 0 and remote.returncode == 0, (local.stderr[-2000:], remote.stderr[-2000:])
    rows = _rows(tmp_path / "remote")
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert _by_sample(rows) == _by_sample(_rows(tmp_path / "local"))
    shipped = {file_sha256(project_fmus / "native" / f"{name}.fmu") for name in ("Plant5R", "Ctc")}
    assert shipped.isdisjoint({file_sha256(project_fmus / f"{name}.fmu") for name in ("Plant5R", "Ctc")})
    for address, listing in cluster.client.run(cache_listing).items():
        held = {sha for sha, _, good in listing["files"] if good}
        assert shipped <= held, address  # the native builds, by their own content


def test_a_corrupted_fmu_in_a_worker_cache_is_one_line_and_fetched_again(cluster, project_fmus, local_rows,
                                                                        tmp_path):
    cache = cluster.base / "cache-wA"
    entry = cache / file_sha256(project_fmus / "Plant5R.fmu") / "Plant5R.fmu"  # the pythonfmu plant's entry
    if not entry.is_file():  # the module's first test fills it; run alone, fill it here
        assert _sweep(project_fmus, tmp_path / "fill", "--scheduler", cluster.address).returncode == 0
    data = bytearray(entry.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte, same size
    entry.write_bytes(bytes(data))

    proc = _sweep(project_fmus, tmp_path / "campaign", "--scheduler", cluster.address)
    assert proc.returncode == 0, proc.stderr[-3000:]
    reported = [line for line in (proc.stdout + proc.stderr).splitlines() if "failed its hash check" in line]
    assert len(reported) == 1 and "Plant5R.fmu" in reported[0] and "fetched again" in reported[0], reported
    print(reported[0])
    assert file_sha256(entry) == entry.parent.name  # replaced by the good content
    assert _by_sample(_rows(tmp_path / "campaign")) == local_rows
    summary = json.loads((tmp_path / "campaign" / "summary.json").read_text())
    assert summary["settings"]["notes"] == [reported[0]]


def test_killing_an_external_worker_mid_sweep_loses_and_duplicates_nothing(cluster, project_fmus, tmp_path):
    """``wB``'s worker process is killed while it runs a task; its nanny starts a new one,
    which joins late with an empty cache and gets the files on its first task."""
    client = cluster.client
    samples = 40
    scenario = paper_scenario(project_fmus, stop_time=1.0)
    campaign = sweep.Campaign(scenario, ("rmpct",), samples, 0, perturbation_for(scenario),
                              sweep.WithFiles.of(SampleMetrics,
                                                 design_path=sweep.ShippedFile.of(project_fmus / "design.json")))
    victim = cluster.worker_named("wB")
    others = set(client.scheduler_info()["workers"]) - {victim}
    state: dict = {}

    def on_row(row):
        if state or victim not in {w for w, keys in client.processing().items() if keys}:
            return
        pid = client.run(os.getpid, workers=[victim])[victim]
        os.kill(pid, signal.SIGKILL)
        state["rows_at_kill"] = len(_rows(tmp_path / "campaign"))
        deadline = time.monotonic() + 60  # hold the client until the new worker has joined
        while time.monotonic() < deadline:
            joined = set(client.scheduler_info()["workers"]) - others - {victim}
            if joined:
                state["joined"] = joined
                break
            time.sleep(0.1)

    outcome = sweep.run_campaign(campaign, tmp_path / "campaign", client, on_row=on_row)
    assert state.get("joined"), f"wB was never killed or did not come back: {state}\n{cluster.log('wB')}"
    assert state["rows_at_kill"] < samples
    assert outcome.lost == [] and outcome.new_rows == samples
    rows = _rows(tmp_path / "campaign")
    assert sorted(int(r["sample_id"]) for r in rows) == list(range(samples))  # each exactly once
    assert all(r["status"] == "ok" for r in rows)
    (late,) = state["joined"]
    files = client.run(cache_listing, workers=[late])[late]["files"]  # it joined after the warm-up
    print(f"killed wB ({victim}) with {state['rows_at_kill']} of {samples} rows on disk; {late} joined; "
          f"{outcome.new_rows} rows, none lost")
    assert {"Plant5R.fmu", "RmpcT.fmu", "design.json"} <= {name for _, name, good in files if good}, files


def test_a_cluster_that_cannot_run_the_campaign_is_one_line_and_writes_nothing(project_fmus, tmp_path,
                                                                              tmp_path_factory, capsys,
                                                                              monkeypatch):
    out = tmp_path / "campaign"
    argv = ["sweep", "--no-build", "--fmu-dir", str(project_fmus), "--out", str(out), "--samples", "2",
            "--stop-time", "0.1"]

    def refused(*extra):
        code = orchestrator_main([*argv, *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 1 and len(err) == 1 and err[0].startswith("error: "), err
        assert not out.exists()
        return err[0]

    monkeypatch.setattr(sweep, "open_client", functools.partial(orchestrator_cluster.open_client, timeout=1.0))
    assert "cannot connect to the Dask scheduler at tcp://127.0.0.1:1" in refused("--scheduler", "tcp://127.0.0.1:1")

    external = ExternalCluster(tmp_path_factory.mktemp("bare"))
    try:
        monkeypatch.setattr(sweep, "WORKER_WAIT_S", 1.0)
        assert "no Dask worker is connected" in refused("--scheduler", external.address)
        external.start_worker_without_the_project("bare")
        try:
            external.connect(1)
        except Exception:
            pytest.fail("the worker did not join:\n" + external.log("bare"))
        line = refused("--scheduler", external.address)
        print(line)
        assert "cannot run the campaign" in line and "No module named 'orchestrator'" in line, line
    finally:
        external.stop()
