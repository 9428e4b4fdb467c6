"""A report's figures drawn by two processes or copied from the cache: the same bytes as drawn by one.

Every test has a cache folder of its own (``XDG_CACHE_HOME``); the reference figures are
drawn by one process without a cache.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from analysis.errors import AnalysisError
from analysis.figures import cache as figure_cache
from analysis.figures import plots
from analysis.figures import render as figures
from analysis.figures.set_views import projection_2d
from analysis.guarantees import design_for_delay_of
from analysis.report import FIGURES, load_run
from fmus.runtime.design_data import HalfSpaces

from .test_report import make_run_dir

_DRAW_IN_WORKER = figures._draw_group_in_worker
#: Two cheap groups for the fallback tests (the whole report is drawn once per mode only).
SMALL_GROUPS = (("torques.png",), ("speed.png",))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    design, results, summaries = load_run(make_run_dir(tmp_path_factory.mktemp("figures") / "run"))
    return design_for_delay_of(design, results.values()), results, summaries


@pytest.fixture(scope="module")
def drawn_in_process(run, tmp_path_factory) -> dict[str, bytes]:
    folder = tmp_path_factory.mktemp("in_process")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(figure_cache.CACHE_VARIABLE, "0")
        figures.render_figures(folder, *run, processes=1)
    return pngs(folder)


@pytest.fixture(autouse=True)
def own_cache(tmp_path_factory, monkeypatch) -> Path:
    """An empty cache folder for each test."""
    base = tmp_path_factory.mktemp("cache")
    monkeypatch.setenv("XDG_CACHE_HOME", str(base))
    return base / "rmpct-5r" / "figures"


def pngs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _draw_and_sign(names, folder):
    """The worker's task, leaving the worker's pid beside the figure folder."""
    (Path(folder).parent / "worker.pid").write_text(str(os.getpid()))
    return _DRAW_IN_WORKER(names, folder)


def _die(names, folder):
    os._exit(3)


def _fail(run, path):
    raise ValueError(f"cannot draw {path.name}")


class _NoPool:
    def __init__(self, *args, **kwargs):
        raise OSError("no semaphores here")


@pytest.mark.parametrize("set_figure", ["drawn", "kept"])
def test_figures_drawn_by_two_processes_are_the_bytes_drawn_by_one(run, drawn_in_process, tmp_path, monkeypatch,
                                                                   own_cache, set_figure):
    design = run[0]
    if set_figure == "kept":  # the cache holds the set figure of this design: it is copied, not drawn
        key = figure_cache.figure_key("sets.png", design.sets, (plots.DPI,))
        figure_cache.draw_or_reuse(tmp_path / "sets.png", key, lambda path: plots.plot_sets(design, path))
        monkeypatch.setattr(plots, "plot_sets", _fail)
    monkeypatch.setattr(figures, "_draw_group_in_worker", _draw_and_sign)
    folder = tmp_path / "figures"
    folder.mkdir()
    written = figures.render_figures(folder, *run, processes=2)
    assert int((tmp_path / "worker.pid").read_text()) != os.getpid()  # a worker drew a group
    groups = figures.GROUPS_SETS_KEPT if set_figure == "kept" else figures.GROUPS
    assert [p.name for p in written] == [n for group in groups for n in group if n in FIGURES]
    assert set(drawn_in_process) == set(FIGURES)  # no fault in the runs: no stop figure
    assert pngs(folder) == drawn_in_process
    assert [p.name.split("-")[0] for p in own_cache.iterdir()] == ["sets"]


@pytest.mark.parametrize("breakage", ["no pool", "worker dies"])
def test_the_calling_process_draws_what_no_worker_did(run, drawn_in_process, tmp_path, monkeypatch, breakage):
    monkeypatch.setattr(figures, "GROUPS", SMALL_GROUPS)
    if breakage == "no pool":
        monkeypatch.setattr(figures, "ProcessPoolExecutor", _NoPool)
    else:
        monkeypatch.setattr(figures, "_draw_group_in_worker", _die)
    written = figures.render_figures(tmp_path, *run, processes=2)
    assert [p.name for p in written] == ["torques.png", "speed.png"]
    assert pngs(tmp_path) == {name: drawn_in_process[name] for name in ("torques.png", "speed.png")}


def test_an_error_drawing_in_a_worker_reaches_the_caller(run, tmp_path, monkeypatch):
    monkeypatch.setattr(figures, "GROUPS", SMALL_GROUPS)
    monkeypatch.setitem(figures._DRAW, "speed.png", _fail)
    with pytest.raises(ValueError, match="cannot draw speed.png"):
        figures.render_figures(tmp_path, *run, processes=2)


def test_the_variable_caps_the_processes(monkeypatch):
    monkeypatch.setenv(figures.WORKERS_VARIABLE, "1")
    assert figures.figure_processes(2) == 1
    monkeypatch.setenv(figures.WORKERS_VARIABLE, "two")
    with pytest.raises(AnalysisError, match=figures.WORKERS_VARIABLE):
        figures.figure_processes(2)
    monkeypatch.delenv(figures.WORKERS_VARIABLE)
    assert 1 <= figures.figure_processes(2) <= 2


def test_a_projection_is_solved_once_and_handed_out_as_a_new_array(monkeypatch):
    from analysis.figures import set_views

    calls = []
    solve = set_views.maximize_linear
    monkeypatch.setattr(set_views, "maximize_linear", lambda *args: calls.append(1) or solve(*args))
    box = HalfSpaces(np.vstack([np.eye(3), -np.eye(3)]), np.array([1.0, 2.0, 3.0, 1.0, 2.0, 3.5]))
    first = projection_2d(box, (0, 1), n_directions=36)
    assert len(calls) == 36
    first[:] = 0.0  # the caller's copy
    again = projection_2d(HalfSpaces(box.H.copy(), box.h.copy()), (0, 1), n_directions=36)  # same content
    assert len(calls) == 36
    assert np.allclose(np.max(np.abs(again), axis=0), [1.0, 2.0], atol=1e-6)
    other = projection_2d(box, (0, 2), n_directions=36)
    assert len(calls) == 72 and np.allclose(np.max(np.abs(other), axis=0), [1.0, 3.5], atol=1e-6)


def test_the_key_covers_every_bit_of_the_sets_and_the_settings(run):
    sets = dict(run[0].sets)
    key = figure_cache.figure_key("sets.png", sets, (120,))
    assert figure_cache.figure_key("sets.png", dict(sets), (120,)) == key
    assert figure_cache.figure_key("sets.png", sets, (100,)) != key
    assert figure_cache.figure_key("paths.png", sets, (120,)) != key
    h = sets["Phi"].h.copy()
    h[0] = np.nextafter(h[0], np.inf)
    assert figure_cache.figure_key("sets.png", {**sets, "Phi": HalfSpaces(sets["Phi"].H, h)}, (120,)) != key


def test_a_cache_that_cannot_be_written_or_is_off_keeps_nothing(tmp_path, monkeypatch):
    draws = []

    def draw(path):
        draws.append(path)
        path.write_bytes(b"figure")
        return path

    (tmp_path / "not-a-folder").write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "not-a-folder"))
    for _ in range(2):
        assert figure_cache.draw_or_reuse(tmp_path / "a.png", "k", draw).read_bytes() == b"figure"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setenv(figure_cache.CACHE_VARIABLE, "0")
    assert figure_cache.cache_dir() is None
    figure_cache.draw_or_reuse(tmp_path / "b.png", "k", draw)
    assert len(draws) == 3 and not (tmp_path / "cache").exists()


def test_the_cache_keeps_the_most_recently_used_figures(own_cache, tmp_path):
    def draw(path):
        path.write_bytes(path.name.encode())
        return path

    for k in range(figure_cache.KEPT_FIGURES + 3):
        figure_cache.draw_or_reuse(tmp_path / "sets.png", f"{k:03d}", draw)
        os.utime(figure_cache.kept_file("sets.png", f"{k:03d}"), (k, k))
    figure_cache.draw_or_reuse(tmp_path / "sets.png", "000", draw)  # used again: the newest
    figure_cache.draw_or_reuse(tmp_path / "sets.png", "new", draw)
    kept = sorted(p.name for p in own_cache.iterdir())
    assert len(kept) == figure_cache.KEPT_FIGURES
    assert "sets-000.png" in kept and "sets-new.png" in kept and "sets-004.png" not in kept


@pytest.mark.parametrize(("guarantee", "label"), [("true_state", r"$\bar{X} = X \ominus (\Phi_K \oplus V)$"),
                                                  ("estimate", r"$\bar{X} = X \ominus \Phi_K$")])
def test_the_paths_legend_names_the_tightening_of_the_design(guarantee, label):
    design = type("Design", (), {"guarantee": guarantee})()
    assert plots.xbar_label(design) == label
