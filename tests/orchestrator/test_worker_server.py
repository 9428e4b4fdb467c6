"""The server a local cluster's workers are forked from (orchestrator.campaigns.worker_server), in a process of its own.

The script runs in a fresh interpreter (one thread: the server is forked from it): a process
started with the fork server is a child of the server, not of the script, and starts with
what ``prepare`` computed in the server (which the script itself never computes); a killed
server is replaced by the next call.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = '''
import multiprocessing, os, signal, sys, time, types

from orchestrator.campaigns import worker_server


def prepare():
    sys.modules["prepared_in_server"] = types.SimpleNamespace(pid=os.getpid())


def report(queue):
    prepared = sys.modules.get("prepared_in_server")
    queue.put((os.getppid(), None if prepared is None else prepared.pid))


def run_one():
    context = multiprocessing.get_context(worker_server.WORKER_START_METHOD)
    queue = context.SimpleQueue()
    process = context.Process(target=report, args=(queue,))
    process.start()
    process.join(30)
    return process.exitcode, queue.get()


if __name__ == "__main__":
    assert worker_server.can_fork_here()
    assert worker_server.start_worker_server(prepare=prepare)
    assert "prepared_in_server" not in sys.modules
    code, (server, prepared) = run_one()
    print("first", code, server != os.getpid(), prepared == server)
    assert worker_server.start_worker_server(prepare=prepare)  # running: nothing changes
    print("again", run_one()[1][0] == server)
    os.kill(server, signal.SIGKILL)
    time.sleep(0.2)
    assert worker_server.start_worker_server(prepare=prepare)
    code, (replaced, prepared) = run_one()
    print("replaced", code, replaced not in (server, os.getpid()), prepared == replaced)
'''


def test_workers_are_forks_of_a_server_that_prepared_them_and_a_killed_server_is_replaced(tmp_path):
    """... leaving no socket folder behind: the killed server's (it left its ``rmpct-forkserver-*``) and the last."""
    script, temporary = tmp_path / "server_script.py", tmp_path / "tmp"
    script.write_text(SCRIPT)
    temporary.mkdir()
    proc = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "TMPDIR": str(temporary)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split("\n")[:3] == ["first 0 True True", "again True", "replaced 0 True True"], proc.stdout
    deadline = time.monotonic() + 30  # the last server removes its folder once the script has ended
    while list(temporary.glob("rmpct-forkserver-*")) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not list(temporary.glob("rmpct-forkserver-*"))
