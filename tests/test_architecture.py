"""The import graph is the layering docs/architecture.md draws ('Packages and layering').

Every import statement of every module is read (lazy imports inside functions included):

- ``orchestrator`` (the generic master) imports no other package of the project; its
  ``__main__`` alone hands over to the application;
- ``fmus.runtime`` (embedded in the FMUs) imports nothing outside itself, and only by
  relative imports, the slave scripts by ``from fmus.runtime.X import Y``;
- the rest of ``fmus`` imports ``fmus`` and, for atomic writes and host libraries compiled
  from C, ``orchestrator.files`` and ``orchestrator.native_library``;
- ``analysis`` reads result files: it may import ``fmus`` and ``orchestrator``, never the
  application;
- ``robot_cosim`` is on top and may import everything.

Inside the packages: the core of ``orchestrator`` never imports ``orchestrator.campaigns``
(which builds on the core), and ``fmus.design.sets``, the set mathematics, imports nothing
of ``fmus.runtime.robot`` nor of the rest of ``fmus.design``. No package folder holds more
than 12 modules at one level (``__init__`` and ``__main__`` not counted): more make a
subpackage. Each of these checks is also run on a small tree that breaks it.

No module outside tests/ is over 600 lines, and one over 400 says why in its docstring
(a sentence with "400 lines"); the same for the C sources of the native FMUs, in their
opening comment. Those include no Python header: a native FMU needs no interpreter.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fmus", "orchestrator", "analysis", "robot_cosim")


def _module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, root: Path = ROOT) -> list[tuple[int, str, int]]:
    """``(line, absolute module, level)`` of every import in ``path`` (relative ones resolved)."""
    module = _module_name(path, root)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name, 0) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.append((node.lineno, name, node.level))
    return found


def _imported_names(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """``(line, name)`` of every module an import in ``path`` may name: ``from X import y`` gives ``X`` and ``X.y``."""
    tree = ast.parse(path.read_text(), str(path))
    aliases = {node.lineno: [alias.name for alias in node.names]
               for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    found = []
    for line, name, _ in sorted(_imports(path, root)):
        found += [(line, name)] + [(line, f"{name}.{alias}") for alias in aliases.get(line, [])]
    return found


def _project_imports(package: str, root: Path = ROOT):
    for path in sorted((root / package).rglob("*.py")):
        for line, name, level in _imports(path, root):
            top = name.split(".")[0]
            if top in PACKAGES:
                yield path.relative_to(root), line, name, level


def _offending(package: str, allowed, root: Path = ROOT) -> list[str]:
    return [f"{path}:{line} imports {name}" for path, line, name, level in _project_imports(package, root)
            if not allowed(path, name, level)]


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def _core_importing_the_campaigns(root: Path = ROOT) -> list[str]:
    """Modules of ``orchestrator`` outside ``orchestrator/campaigns/`` that import ``orchestrator.campaigns``."""
    found = []
    for path in sorted((root / "orchestrator").rglob("*.py")):
        relative = path.relative_to(root)
        if relative.parts[1] == "campaigns" or relative == Path("orchestrator", "__main__.py"):
            continue
        found += [f"{relative}:{line} imports {name}" for line, name in _imported_names(path, root)
                  if _within(name, "orchestrator.campaigns")]
    return found


def _set_mathematics_leaving_itself(root: Path = ROOT) -> list[str]:
    """Imports of ``fmus.design.sets`` that reach the robot model or the rest of ``fmus.design``."""
    found = []
    for path in sorted((root / "fmus" / "design" / "sets").rglob("*.py")):
        found += [f"{path.relative_to(root)}:{line} imports {name}" for line, name in _imported_names(path, root)
                  if _within(name, "fmus.runtime.robot")
                  or (_within(name, "fmus.design") and not _within(name, "fmus.design.sets")
                      and name != "fmus.design")]
    return found


MAX_MODULES_PER_FOLDER = 12


def _crowded_folders(root: Path = ROOT) -> list[str]:
    """Package folders with more than :data:`MAX_MODULES_PER_FOLDER` modules at one level."""
    crowded = []
    for package in PACKAGES:
        for folder in sorted({path.parent for path in (root / package).rglob("*.py")}):
            if "__pycache__" in folder.parts:
                continue
            modules = [p.name for p in folder.glob("*.py") if p.name not in ("__init__.py", "__main__.py")]
            if len(modules) > MAX_MODULES_PER_FOLDER:
                crowded.append(f"{folder.relative_to(root)}: {len(modules)} modules")
    return crowded


def test_the_import_reader_sees_every_kind_of_import():
    # the checks below are only as good as this reader: relative, lazy and aliased imports
    probe = ROOT / "orchestrator" / "master.py"
    names = {name for _, name, _ in _imports(probe)}
    assert {"orchestrator.fmu", "orchestrator.results", "numpy"} <= names
    lazy = ROOT / "robot_cosim" / "commands.py"
    assert "orchestrator.ssp" in {name for _, name, _ in _imports(lazy)}  # imported inside a function


def test_orchestrator_imports_no_other_package_of_the_project():
    offending = _offending("orchestrator", lambda path, name, level:
                           name.split(".")[0] == "orchestrator" or path.name == "__main__.py")
    assert not offending, offending


def test_fmu_runtime_is_self_contained():
    def allowed(path, name, level):
        if path.parts[:3] == ("fmus", "runtime", "slaves"):
            return name.startswith("fmus.runtime.") and level == 0
        return name.startswith("fmus.runtime") and level > 0
    offending = [o for o in _offending("fmus", allowed) if o.startswith("fmus/runtime")]
    assert not offending, offending


GENERIC_HELPERS = ("orchestrator.files", "orchestrator.native_library")  # what fmus may use of the orchestrator


def test_fmus_uses_only_itself_the_generic_file_writer_and_library_builder():
    offending = _offending("fmus", lambda path, name, level: name.split(".")[0] == "fmus" or name in GENERIC_HELPERS)
    assert not offending, offending


def test_analysis_does_not_import_the_application():
    offending = _offending("analysis", lambda path, name, level: name.split(".")[0] != "robot_cosim")
    assert not offending, offending


@pytest.mark.parametrize("package", PACKAGES)
def test_no_module_over_600_lines_and_over_400_only_with_a_reason(package):
    problems = []
    for path in sorted((ROOT / package).rglob("*.py")):
        lines = path.read_text().count("\n")
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        if lines > 600 or (lines > 400 and "400 lines" not in doc):
            problems.append(f"{path.relative_to(ROOT)}: {lines} lines")
    assert not problems, problems


def test_native_sources_are_short_with_a_reason_and_need_no_python():
    problems = []
    for path in sorted((ROOT / "fmus" / "native").glob("*.[ch]")):
        text = path.read_text()
        lines, opening = text.count("\n"), text.partition("*/")[0]
        if lines > 600 or (lines > 400 and "400 lines" not in " ".join(opening.replace("*", " ").split())):
            problems.append(f"{path.relative_to(ROOT)}: {lines} lines")
        if "Python.h" in text or "Py_" in text:
            problems.append(f"{path.relative_to(ROOT)}: uses Python's C API")
    assert not problems, problems


def test_the_orchestrator_core_never_imports_the_campaigns():
    offending = _core_importing_the_campaigns()
    assert not offending, offending


def test_the_set_mathematics_knows_no_robot_and_no_design():
    assert (ROOT / "fmus" / "design" / "sets" / "polytope.py").exists()
    offending = _set_mathematics_leaving_itself()
    assert not offending, offending


def test_no_package_folder_has_more_than_12_modules_at_one_level():
    crowded = _crowded_folders()
    assert not crowded, crowded


def _tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_the_layering_checks_catch_a_tree_that_breaks_them(tmp_path):
    root = _tree(tmp_path, {
        "orchestrator/__init__.py": "",
        "orchestrator/campaigns/__init__.py": "",
        "orchestrator/campaigns/sweep.py": "from ..master import simulate\n",  # allowed: the campaigns on the core
        "orchestrator/master.py": "def f():\n    from .campaigns import sweep\n",  # lazy, relative, by name
        "orchestrator/stepping/loop.py": "import orchestrator.campaigns.sweep\n",
        "fmus/design/sets/lp.py": ("from ..robot_sets import W\nfrom ...runtime.robot import REAL\n"
                                   "from .polytope import P\n"),
        "fmus/design/sets/polytope.py": "from fmus.design import config\nimport numpy\n",
    })
    assert _core_importing_the_campaigns(root) == [
        "orchestrator/master.py:2 imports orchestrator.campaigns",
        "orchestrator/master.py:2 imports orchestrator.campaigns.sweep",
        "orchestrator/stepping/loop.py:1 imports orchestrator.campaigns.sweep",
    ]
    assert _set_mathematics_leaving_itself(root) == [
        "fmus/design/sets/lp.py:1 imports fmus.design.robot_sets",
        "fmus/design/sets/lp.py:1 imports fmus.design.robot_sets.W",
        "fmus/design/sets/lp.py:2 imports fmus.runtime.robot",
        "fmus/design/sets/lp.py:2 imports fmus.runtime.robot.REAL",
        "fmus/design/sets/polytope.py:1 imports fmus.design.config",
    ]


def test_the_folder_check_counts_modules_not_packages_nor_entry_points(tmp_path):
    modules = {f"analysis/m{i:02d}.py": "" for i in range(12)}
    root = _tree(tmp_path, {**modules, "analysis/__init__.py": "", "analysis/__main__.py": "",
                            "analysis/figures/__init__.py": "", "analysis/figures/plots.py": ""})
    assert _crowded_folders(root) == []
    (root / "analysis" / "figures" / "__pycache__").mkdir()
    _tree(root, {"analysis/m12.py": ""})
    assert _crowded_folders(root) == ["analysis: 13 modules"]
