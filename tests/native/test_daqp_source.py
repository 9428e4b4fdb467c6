"""DAQP's C sources for the native MPCs: the pinned archive, hash-checked, and what a build without it does."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmus.builder.daqp_source import DAQP_SHA256, DAQP_SOURCES, DAQP_VERSION, SDIST_VARIABLE, daqp_sdist
from fmus.builder.specs import BuildError

ROOT = Path(__file__).parents[2]


def test_the_python_binding_is_the_release_the_c_is_built_from():
    from importlib.metadata import version

    assert version("daqp") == DAQP_VERSION


def test_the_archive_is_checked_against_its_pinned_hash(monkeypatch, tmp_path):
    fake = tmp_path / f"daqp-{DAQP_VERSION}.tar.gz"
    fake.write_bytes(b"not daqp")
    monkeypatch.setenv(SDIST_VARIABLE, str(fake))
    with pytest.raises(BuildError, match=f"is not daqp-{DAQP_VERSION}.tar.gz's {DAQP_SHA256}"):
        daqp_sdist()
    monkeypatch.setenv(SDIST_VARIABLE, str(tmp_path / "nowhere.tar.gz"))
    with pytest.raises(BuildError, match="is not a file"):
        daqp_sdist()


def test_a_native_mpc_carries_daqp_s_sources_and_licence(native_fmus):
    with zipfile.ZipFile(native_fmus / "RmpcT.fmu") as fmu:
        names = set(fmu.namelist())
        assert b"MIT" in fmu.read("sources/daqp/LICENSE")
    assert {f"sources/daqp/{name}" for name in DAQP_SOURCES} <= names and "sources/daqp/api.h" in names
    assert "resources/tube_mpc_qp.bin" in names


def build(tmp_path: Path, project_fmus: Path, *args: str) -> subprocess.CompletedProcess:
    """``python -m fmus build ... Rmpc`` with no DAQP archive, on the session's design (not computed again)."""
    stamps = tmp_path / "b" / ".stamps"
    stamps.mkdir(parents=True)
    shutil.copy2(project_fmus / "design.json", tmp_path / "b" / "design.json")
    shutil.copy2(project_fmus / ".stamps" / "design.sha256", stamps / "design.sha256")
    env = {**os.environ, SDIST_VARIABLE: str(tmp_path / "no-daqp.tar.gz")}
    return subprocess.run([sys.executable, "-m", "fmus", "build", "--out", str(tmp_path / "b"), *args, "Rmpc"],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)


def test_without_daqp_s_sources_the_native_build_says_so_in_one_line(tmp_path, project_fmus):
    proc = build(tmp_path, project_fmus, "--kind", "native")
    assert proc.returncode == 1
    (line,) = proc.stderr.strip().splitlines()
    assert f"{SDIST_VARIABLE}=" in line and "is not a file" in line, line
    assert not (tmp_path / "b" / "native" / "Rmpc.fmu").exists()


def test_without_daqp_s_sources_the_default_build_makes_the_pythonfmu_mpc_and_says_so(tmp_path, project_fmus):
    proc = build(tmp_path, project_fmus)
    assert proc.returncode == 0, proc.stderr
    (line,) = [n for n in proc.stdout.splitlines() if "native MPC FMUs not built" in n]
    assert SDIST_VARIABLE in line
    assert (tmp_path / "b" / "Rmpc.fmu").is_file() and not (tmp_path / "b" / "native" / "Rmpc.fmu").exists()
