"""The import graph is the layering docs/architecture.md draws ('Packages and layering').

Every import statement of every module is read (lazy imports inside functions included):

- ``orchestrator`` (the generic master) imports no other package of the project; its
  ``__main__`` alone hands over to the application;
- ``fmus.runtime`` (embedded in the FMUs) imports nothing outside itself, and only by
  relative imports, the slave scripts by ``from fmus.runtime.X import Y``;
- the rest of ``fmus`` imports ``fmus`` and, for atomic writes, ``orchestrator.files``;
- ``analysis`` reads result files: it may import ``fmus`` and ``orchestrator``, never the
  application;
- ``robot_cosim`` is on top and may import everything.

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


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[int, str, int]]:
    """``(line, absolute module, level)`` of every import in ``path`` (relative ones resolved)."""
    module = _module_name(path)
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


def _project_imports(package: str):
    for path in sorted((ROOT / package).rglob("*.py")):
        for line, name, level in _imports(path):
            top = name.split(".")[0]
            if top in PACKAGES:
                yield path.relative_to(ROOT), line, name, level


def _offending(package: str, allowed) -> list[str]:
    return [f"{path}:{line} imports {name}" for path, line, name, level in _project_imports(package)
            if not allowed(path, name, level)]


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


def test_fmus_uses_only_itself_and_the_generic_file_writer():
    offending = _offending("fmus", lambda path, name, level:
                           name.split(".")[0] == "fmus" or name == "orchestrator.files")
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
