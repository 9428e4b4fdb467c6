"""The true-state guarantee at the edge of what the preflight admits, against the paper's tightening.

The default design tightens X for the true state (X̄ = X ⊖ (Φ ⊕ V), ``[sets] guarantee =
"true_state"``): x̂ ∈ x̄* ⊕ Φ and x − x̂ ∈ V give x ∈ X. The test moves the paper's Lissajous
towards X's edges, up (the top edge y = 1.2 m and its cut corners), sideways (x = 0.3 m) and
diagonally (the corner), to the farthest shift the preflight admits for each MPC variant
(bisection to 0.5 mm), runs the loop there, native and pythonfmu under both masters, and
holds the TRUE state to X at every communication point (every row: the controller's samples
and, under the Jacobi-ready configuration, the nine 1 ms points between two of them).
The run must come within a few centimetres of X's boundary: an edge test.

The contrast is the paper's tightening (``fmus/design/paper_tightening.toml``, X̄ = X ⊖ Φ, the
estimate in X): at RMPC-T+DC's own edge the true state leaves X (the estimator's bias there is
V's size), which the true-state tightening ends.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from analysis import signals as sig
from analysis.guarantees import design_for_run
from analysis.metrics import summarise_run
from fmus.runtime.design_data import load_design
from orchestrator.master import simulate
from robot_cosim.preflight import InadmissibleReferenceError
from robot_cosim.system import check_references, default_scenario, read_scenario
from tests.conftest import _fresh, cache_folder, cache_lock, cached_design

ROOT = Path(__file__).resolve().parents[2]
PAPER_TIGHTENING = ROOT / "fmus" / "design" / "paper_tightening.toml"
MPC = ("rmpct", "rmpc", "rmpct-dc")
#: Directions the reference is moved in (unit vectors in x, y) towards X's edges.
DIRECTIONS = {"top": (0.0, 1.0), "side": (1.0, 0.0), "corner": (math.sqrt(0.5), math.sqrt(0.5))}
CENTRE = (0.0, 0.95)   # the paper's
FARTHEST = 0.15        # a shift the preflight refuses in every direction, for every design
_edges: dict = {}


def scenario_at(fmu_dir: Path, shift: tuple[float, float], tmp_path: Path, master: str = "gauss-seidel",
                kind: str = "native"):
    """The paper scenario (FMUs of ``kind`` from ``fmu_dir``) with the Lissajous's centre, where the robot
    starts at rest, moved by ``shift``."""
    x, y = CENTRE[0] + shift[0], CENTRE[1] + shift[1]
    text = default_scenario().read_text()
    for old, new in ((f"center_x = {CENTRE[0]}", f"center_x = {x!r}"), (f"center_y = {CENTRE[1]}", f"center_y = {y!r}"),
                     (f"x0 = {CENTRE[0]}", f"x0 = {x!r}"), (f"y0 = {CENTRE[1]}", f"y0 = {y!r}")):
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / f"edge_{x:.6f}_{y:.6f}.toml"
    path.write_text(text)
    return read_scenario(path, fmu_dir, master=master, fmu_kind=kind)


def admitted(fmu_dir: Path, variant: str, design, shift: tuple[float, float], tmp_path: Path) -> bool:
    try:
        check_references(scenario_at(fmu_dir, shift, tmp_path), [variant], design)
    except InadmissibleReferenceError:
        return False
    return True


def edge_shift(fmu_dir: Path, variant: str, design, direction: str, tmp_path: Path) -> tuple[float, float]:
    """The farthest shift along ``direction`` the preflight admits for ``variant`` (bisection to 0.5 mm)."""
    key = (str(fmu_dir), variant, direction)
    if key not in _edges:
        ux, uy = DIRECTIONS[direction]
        at = lambda s: (ux * s, uy * s)  # noqa: E731
        low, high = 0.0, FARTHEST
        assert admitted(fmu_dir, variant, design, at(low), tmp_path), f"{variant}: the paper scenario is refused"
        assert not admitted(fmu_dir, variant, design, at(high), tmp_path)
        while high - low > 5e-4:
            middle = 0.5 * (low + high)
            low, high = (middle, high) if admitted(fmu_dir, variant, design, at(middle), tmp_path) else (low, middle)
        _edges[key] = at(low)
    return _edges[key]


def true_excess(result, design) -> np.ndarray:
    """Per row, max(H x − h) of the TRUE state against X (> 0: outside)."""
    X = design_for_run(design, result).sets["X"]
    true = np.column_stack([result.column(n) for n in sig.TRUE_STATE])
    return np.max(true @ X.H.T - X.h, axis=1)


@pytest.fixture(scope="module")
def paper_tightening_fmus(tmp_path_factory) -> Path:
    """A build folder of the paper's tightening (X̄ = X ⊖ Φ) with the native FMUs of RMPC-T+DC's loop."""
    from fmus.builder import build_fmus
    from fmus.builder.design_step import adopt_design

    out = (tmp_path_factory.mktemp("paper_tightening") if _fresh() else
           cache_folder("paper_tightening", PAPER_TIGHTENING)) / "fmus"
    with cache_lock("paper_tightening"):
        adopt_design(out, cached_design(PAPER_TIGHTENING), PAPER_TIGHTENING.name)
        build_fmus(out, names=["Reference", "TcpEstimator", "Plant5R", "RmpcTDC"], design_config=PAPER_TIGHTENING,
                   log=lambda _: None, kind="native")   # what the contrast's loop needs
    return out


@pytest.mark.slow
@pytest.mark.parametrize("master, kind", [("gauss-seidel", "native"), ("jacobi", "native"),
                                          ("gauss-seidel", "python"), ("jacobi", "python")])
@pytest.mark.parametrize("direction", DIRECTIONS)
@pytest.mark.parametrize("variant", MPC)
def test_the_true_state_stays_in_X_at_the_edge_the_preflight_admits(project_fmus, variant, direction, master, kind,
                                                                     tmp_path):
    design = load_design(project_fmus / "design.json")
    assert design.guarantee == "true_state"
    shift = edge_shift(project_fmus, variant, design, direction, tmp_path)
    result = simulate(scenario_at(project_fmus, shift, tmp_path, master, kind), variant=variant)
    excess = true_excess(result, design)
    summary = summarise_run(result, design, controller=variant, settings={})
    where = f"{variant} ({direction}, {master}, {kind}), shifted by ({shift[0]:.4f}, {shift[1]:.4f}) m"
    assert np.all(excess <= 1e-9), (f"{where}: the true state leaves X by up to {excess.max() * 1e3:.3f} mm (or mm/s) "
                                    f"on {int(np.sum(excess > 1e-9))} rows")
    assert summary["violations"]["state_outside_X"] == 0 and summary["infeasible_steps"] == 0
    assert excess.max() > -0.03, f"{where}: the run stays {-excess.max():.3g} from X's boundary: not an edge"
    print(f"{where}: closest approach of the true state to X's boundary {-excess.max() * 1e3:.2f} mm")


@pytest.mark.slow
def test_the_papers_tightening_lets_the_true_state_leave_X_at_its_edge(paper_tightening_fmus, tmp_path):
    variant = "rmpct-dc"
    design = load_design(paper_tightening_fmus / "design.json")
    assert design.guarantee == "estimate"
    shift = edge_shift(paper_tightening_fmus, variant, design, "top", tmp_path)
    result = simulate(scenario_at(paper_tightening_fmus, shift, tmp_path), variant=variant)
    excess = true_excess(result, design)
    estimate = np.column_stack([result.column(n) for n in sig.EST_STATE])
    X = design.sets["X"]
    assert np.max(estimate @ X.H.T - X.h) <= 1e-9   # what that tightening keeps: the estimate in X
    assert excess.max() > 1e-4, f"{variant}: the true state stays in X at the paper tightening's edge"
    print(f"{variant} (paper's tightening): edge shift y = {shift[1]:.4f} m; the true state leaves X by up to "
          f"{excess.max() * 1e3:.2f} mm on {int(np.sum(excess > 1e-9))} rows")


@pytest.mark.parametrize("which", ["paper", "compensated"])
def test_every_design_tightens_x_by_its_own_tube_and_estimation_error(project_fmus, which):
    """Along X's axis-aligned facets, h_X − h_X̄ = h_Φ + h_V for each loop delay's design (its own Φ and V_d),
    the paper's RMPC-T and the compensated one (its Φ, the same V): the wiring of the true-state tightening."""
    from fmus.design.sets.polytope import Polytope
    from fmus.runtime.design_data import compensated

    root = load_design(project_fmus / "design.json")
    assert root.guarantee == "true_state" and len(root.loop_delays) >= 2
    vs = []
    for delay in root.loop_delays:
        design = root.for_delay(delay)
        design = compensated(design) if which == "compensated" else design
        sets = {name: Polytope(design.sets[name].H, design.sets[name].h) for name in ("X", "Xbar", "Phi", "V")}
        for j in range(4):
            for sign in (1.0, -1.0):
                e = sign * np.eye(4)[j]
                tightening = sets["X"].support(e) - sets["Xbar"].support(e)
                assert tightening == pytest.approx(sets["Phi"].support(e) + sets["V"].support(e), abs=1e-9), \
                    (which, delay, j, sign)
        vs.append(np.array([sets["V"].support(np.eye(4)[j]) for j in range(4)]))
    assert not np.allclose(vs[0], vs[1])   # each delay's design by its own V_d
