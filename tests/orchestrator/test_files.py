"""The staged output folder and the output-folder check of :mod:`orchestrator.files`."""

from __future__ import annotations

import pytest

from orchestrator.files import OutputFolderError, check_output_folder, staged_output


def test_a_failed_stage_removes_the_folders_it_created_and_keeps_the_others(tmp_path):
    out = tmp_path / "new" / "results"
    with pytest.raises(RuntimeError), staged_output(out) as stage:
        (stage / "signals.csv").write_text("half")
        raise RuntimeError("the run failed")
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "previous.txt").write_text("kept")
    with pytest.raises(RuntimeError), staged_output(kept) as stage:
        raise RuntimeError("the run failed")
    assert sorted(p.name for p in kept.iterdir()) == ["previous.txt"]


def test_an_output_folder_below_a_file_is_one_line_and_nothing_is_created(tmp_path):
    (tmp_path / "a-file").write_text("keep me")
    with pytest.raises(OutputFolderError, match=r"cannot be created: .*a-file is a file, not a folder"):
        check_output_folder(tmp_path / "a-file" / "results", "--out")
    with pytest.raises(OutputFolderError, match=r"the output folder .*results cannot be created: .*a-file is a file"), \
            staged_output(tmp_path / "a-file" / "results"):
        pass
    with pytest.raises(OutputFolderError, match=r"the output folder .*a-file is a file, not a folder"), \
            staged_output(tmp_path / "a-file"):  # the API's Study.write said "File exists"
        pass
    assert check_output_folder(tmp_path / "new" / "results") == tmp_path / "new" / "results"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]
