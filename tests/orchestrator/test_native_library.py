"""Host libraries compiled once and kept by content: the same files give the same library, a changed one a new one."""

from __future__ import annotations

import ctypes

import pytest

from orchestrator import native_library
from orchestrator.native_library import KEPT, cached_library, find_compiler

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")

FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Werror")
SOURCE = b'#include "answer.h"\nint answer(void) { return ANSWER; }\n'


@pytest.fixture
def cache(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    return tmp_path / "rmpct-5r" / "probe"


def _answer(path) -> int:
    return ctypes.CDLL(str(path)).answer()


def test_the_same_files_give_the_library_built_before(cache):
    files = {"answer.c": SOURCE, "answer.h": b"#define ANSWER 42\n"}
    first = cached_library("probe", files, ["answer.c"], FLAGS)
    built = first.stat().st_mtime_ns
    again = cached_library("probe", dict(files), ["answer.c"], FLAGS)
    assert again == first and again.stat().st_mtime_ns == built and _answer(first) == 42
    assert [p.name for p in cache.iterdir()] == [first.name]  # no working folder or partial file left


def test_a_changed_header_gives_a_new_library_and_only_the_given_files_take_part(cache, tmp_path):
    old = cached_library("probe", {"answer.c": SOURCE, "answer.h": b"#define ANSWER 1\n"}, ["answer.c"], FLAGS)
    (cache / "answer.h").write_text("#define ANSWER 99\n")  # a stray header beside the cache is never read
    new = cached_library("probe", {"answer.c": SOURCE, "answer.h": b"#define ANSWER 2\n"}, ["answer.c"], FLAGS)
    assert new != old and _answer(old) == 1 and _answer(new) == 2


def test_a_failed_build_is_an_oserror_naming_the_compiler_and_leaves_nothing(cache):
    with pytest.raises(OSError, match="failed: .*error"):
        cached_library("probe", {"answer.c": b"int answer(void) { return }\n"}, ["answer.c"], FLAGS)
    assert not [p for p in cache.iterdir() if p.suffix != ".h"]


def test_no_compiler_is_an_oserror(cache, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-here")
    with pytest.raises(OSError, match="no C compiler"):
        cached_library("probe", {"answer.c": SOURCE, "answer.h": b"#define ANSWER 3\n"}, ["answer.c"], FLAGS)


def test_the_cache_keeps_the_newest_libraries_of_a_kind(cache, monkeypatch):
    monkeypatch.setattr(native_library, "KEPT", 2)
    built = [cached_library("probe", {"answer.c": SOURCE, "answer.h": f"#define ANSWER {k}\n".encode()},
                            ["answer.c"], FLAGS) for k in range(4)]
    kept = sorted(p.name for p in cache.glob("probe-*.so"))
    assert kept == sorted(p.name for p in built[-2:]) and KEPT >= 2
