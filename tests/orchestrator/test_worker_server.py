"""The server a local cluster's workers are forked from (orchestrator.campaigns.worker_server), in a process of its own.

The script runs in a fresh interpreter (one thread: the server is forked from it): a process
started with the fork server is a child of the server, not of the script, and starts with
what ``prepare`` computed in the server (which the script itself never computes); a killed
server is replaced by the next call.
"""

from __future__ import annotations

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
    folder = os.path.dirname(worker_server._server()._forkserver_address)
    child = os.fork()
    if child == 0:  # a process forked from this one inherits the server's state, not the server
        worker_server._running()  # the server is not its child: it forgets it, and leaves the folder alone
        os._exit(0)
    os.waitpid(child, 0)
    print("kept", os.path.isdir(folder), run_one()[1][0] == server)
    os.kill(server, signal.SIGKILL)
    time.sleep(0.2)
    assert worker_server.start_worker_server(prepare=prepare)
    code, (replaced, prepared) = run_one()
    print("replaced", code, replaced not in (server, os.getpid()), prepared == replaced)
    print("removed", not os.path.exists(folder))  # the killed server's folder, which it could not remove
    print("last", os.path.dirname(worker_server._server()._forkserver_address))
'''


def test_workers_are_forks_of_a_server_that_prepared_them_and_a_killed_server_is_replaced(tmp_path):
    """... leaving no socket folder behind: the killed server's (it left its ``rmpct-forkserver-*``) and the last;
    a process forked after the server started leaves the live server's folder alone."""
    script = tmp_path / "server_script.py"
    script.write_text(SCRIPT)
    proc = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.split("\n")
    assert lines[:5] == ["first 0 True True", "again True", "kept True True", "replaced 0 True True",
                         "removed True"], proc.stdout
    last = Path(lines[5].removeprefix("last "))
    deadline = time.monotonic() + 30  # the last server removes its folder once the script has ended
    while last.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert last.name.startswith("rmpct-forkserver-") and not last.exists()
