"""``python -m orchestrator --version``: the package's version from its metadata (pyproject.toml)."""

import importlib.metadata
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_version_prints_the_version_of_pyproject():
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert importlib.metadata.version("rmpct-5r") == declared
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "--version"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == f"rmpct-5r {declared}", proc.stdout + proc.stderr


def test_the_project_carries_its_licence_citation_and_changelog():
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    citation = (ROOT / "CITATION.cff").read_text()
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert "cff-version: 1.2.0" in citation and f"version: {declared}" in citation
    assert (ROOT / "CHANGELOG.md").read_text().startswith("# Changelog")
