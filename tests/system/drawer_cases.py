"""The cases of test_worst_drawer.py, each run in a fresh interpreter of its own.

A :class:`~robot_cosim.campaigns.worst_drawer.WorstSampleDrawer` forks only from a process
that runs one thread, and a test session's process may run others (a Dask client's, left by
an earlier test): each case runs as ``python -c "from tests.system.drawer_cases import CASE;
CASE(FOLDER)"``, with one thread.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

from robot_cosim.campaigns.worst_drawer import WorstSampleDrawer


def _writer(folder: Path, *, die_on: str | None = None, raise_on: str | None = None):
    """A draw function: job ``name`` writes ``folder/name`` holding the pid that drew it."""
    parent = os.getpid()

    def draw(name: str) -> None:
        if name == die_on and os.getpid() != parent:
            os._exit(3)  # the child dies mid-share
        if name == raise_on:
            raise RuntimeError(f"cannot draw {name}")
        (folder / name).write_text(str(os.getpid()))
    return draw


def _drawn_by(folder: Path, names) -> dict[str, int]:
    return {name: int((folder / name).read_text()) for name in names}


def child_draws_every_other_job(folder: str) -> None:
    folder = Path(folder)
    draw = _writer(folder)
    with WorstSampleDrawer(draw) as drawer:
        assert drawer.forked
        here = drawer.submit(["a", "b", "c"])
        assert here == ["b"], here
        for name in here:
            draw(name)
        drawer.finish()
    by = _drawn_by(folder, "abc")
    assert by["b"] == os.getpid(), by
    assert by["a"] == by["c"] != os.getpid(), by  # one child drew both of its share


def dead_childs_rest_drawn_here(folder: str) -> None:
    folder = Path(folder)
    draw = _writer(folder, die_on="c")
    with WorstSampleDrawer(draw) as drawer:
        assert drawer.submit(["a", "b", "c"]) == ["b"]
        draw("b")
        drawer.finish()
    by = _drawn_by(folder, "abc")
    assert by["c"] == by["b"] == os.getpid() != by["a"], by  # what the child confirmed stays its


def failure_in_child_fails_here(folder: str) -> None:
    draw = _writer(Path(folder), raise_on="a")
    try:
        with WorstSampleDrawer(draw) as drawer:
            assert drawer.submit(["a", "b"]) == ["b"]
            draw("b")
            drawer.finish()
    except RuntimeError as exc:
        assert "cannot draw a" in str(exc)
    else:
        raise AssertionError("the figure that failed in the child did not fail here")


def unused_child_ends_with_the_drawer(folder: str) -> None:
    drawer = WorstSampleDrawer(_writer(Path(folder)))
    process = drawer._process
    drawer.close()
    assert process is not None and not process.is_alive() and process.exitcode == 0, process
    assert list(Path(folder).iterdir()) == []


def no_child_where_threads_run(folder: str) -> None:
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:  # a process that runs threads does not fork
        with WorstSampleDrawer(_writer(Path(folder))) as drawer:
            assert not drawer.forked and drawer.submit(["a"]) == ["a"]
    finally:
        stop.set()
        thread.join()


def no_child_with_one_figure_worker(folder: str) -> None:
    assert os.environ.get("RMPCT_FIGURE_WORKERS") == "1"
    with WorstSampleDrawer(_writer(Path(folder))) as drawer:
        assert not drawer.forked and drawer.submit(["a", "b"]) == ["a", "b"]
        drawer.finish()
