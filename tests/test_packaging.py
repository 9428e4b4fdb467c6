"""The package data: every file the packages read at run time besides their modules is in the wheel."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fmus", "orchestrator", "analysis", "robot_cosim")


def test_every_file_of_the_packages_but_their_modules_is_package_data():
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    missing = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*")):
            relative = path.relative_to(ROOT / package)
            if path.is_dir() or path.suffix in (".py", ".pyc") or "__pycache__" in relative.parts:
                continue
            if not any(relative.match(pattern) and len(relative.parts) == len(Path(pattern).parts)
                       for pattern in globs.get(package, ())):
                missing.append(f"{package}/{relative.as_posix()}")
    assert not missing, f"not in [tool.setuptools.package-data] (a wheel would lack them): {missing}"
