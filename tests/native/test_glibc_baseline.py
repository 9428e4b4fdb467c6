"""The glibc the native FMUs need on Linux: 2.17 or newer, the same for all seven (docs/other-tools.md).

The newest symbol version a ``binaries/linux64/<Model>.so`` may ask for is GLIBC_2.17
(``clock_gettime``); ``exp``, ``log``, ``pow`` and the like are bound to their GLIBC_2.2.5
versions (``fmus/native/glibc_baseline.c``) rather than to the GLIBC_2.29 ones a link against a
newer glibc picks by default.
"""

from __future__ import annotations

import re
import subprocess
import zipfile

import pytest

from fmus.builder.native_fmu import NATIVE_MODELS, platform_folder

#: The oldest glibc the native FMUs run with, as stated in docs/other-tools.md.
GLIBC_BASELINE = (2, 17)


def glibc_versions(binary_path) -> dict[tuple[int, ...], list[str]]:
    """The GLIBC symbol versions a shared object needs, each with its symbols."""
    table = subprocess.run(["objdump", "-T", str(binary_path)], capture_output=True, text=True, check=True).stdout
    versions: dict[tuple[int, ...], list[str]] = {}
    for version, symbol in re.findall(r"\(?GLIBC_([\d.]+)\)?\s+(\S+)$", table, re.M):
        versions.setdefault(tuple(int(part) for part in version.split(".")), []).append(symbol)
    return versions


@pytest.mark.parametrize("model", list(NATIVE_MODELS))
def test_the_linux_binary_needs_no_glibc_newer_than_the_baseline(native_fmus, model, tmp_path):
    if platform_folder() != "linux64":
        pytest.skip("the baseline is of the linux64 binaries")
    with zipfile.ZipFile(native_fmus / f"{model}.fmu") as fmu:
        binary = fmu.extract(f"binaries/linux64/{model}.so", tmp_path)
    versions = glibc_versions(binary)
    assert versions and max(versions) <= GLIBC_BASELINE, {v: s for v, s in versions.items() if v > GLIBC_BASELINE}
