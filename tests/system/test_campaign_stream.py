"""Reading a campaign back as a stream: the compact table, the samples done, the shipped references."""

from __future__ import annotations

import pickle
from dataclasses import dataclass

import pytest

from analysis.campaign import summarise_campaign, worst_sample
from orchestrator.campaigns import sweep
from orchestrator.campaigns.cache import WorkerCache
from orchestrator.campaigns.content import ShippedFile, WithFiles, file_sha256
from orchestrator.campaigns.result_file import RowWriter
from orchestrator.campaigns.rows import ColumnNotReadError, SampleSet

CELLS = ["0", "1", "-3", "42", "9007199254740993", "007", "-0", "", "ok", "failed", "1e-05", "4.321239072363366e-05",
         "0.1", "nan", "inf", "-inf", "1.0", "2.5e+20", "a, quoted \"text\"", "rmpct-dc", "True"]


def _write(path, rows):
    writer = RowWriter(path, None, 0)
    for row in rows:
        writer.write(row, has_metrics=True)
    writer.close()


def _rows():
    rows = []
    for i in range(60):
        status = "failed" if i % 17 == 5 else "ok"
        rows.append({"sample_id": i % 30, "variant": "rmpct" if i < 30 else "rmpct-dc", "seed": 0, "status": status,
                     "error": "plant left its reach" if status == "failed" else None, "wall_time_s": 0.1 + i,
                     "cell": CELLS[i % len(CELLS)], "mpc": 1, "mse": None if status == "failed" else 1e-5 * (1 + i),
                     "violations.state_outside_X": i % 7 == 0, "violations.torque_over_limit": 0,
                     "infeasible_steps": i % 11 == 0, "within_design": i % 5 != 0, "plant_mass_ratio": 1 + i / 60})
    return rows


def test_the_column_table_reads_back_every_cell_exactly(tmp_path):
    path = tmp_path / sweep.CSV_NAME
    _write(path, _rows())
    header, rows, valid = sweep.read_rows(path)
    table = sweep.read_table(path)
    assert len(table) == len(rows) == 60 and table.header == header
    assert [dict(r) for r in table] == rows  # every cell, as the file has it
    assert summarise_campaign(table) == summarise_campaign(rows)
    assert dict(worst_sample(table, "rmpct")) == dict(worst_sample(rows, "rmpct"))
    small = sweep.read_table(path, ["sample_id", "variant", "mse", "no_such_column"])
    assert small.columns == ["sample_id", "variant", "mse"] and small[3]["mse"] == rows[3]["mse"]
    assert small[-1]["variant"] == "rmpct-dc"
    with pytest.raises(ColumnNotReadError):
        small[0].get("status")  # a column left out is loud, not None
    assert small[0].get("nowhere") is None


def test_streaming_readers_keep_the_file_contract(tmp_path):
    path = tmp_path / sweep.CSV_NAME
    _write(path, _rows() + _rows()[:3])  # three duplicates: the first row of each sample counts
    data = path.read_bytes()
    path.write_bytes(data + b"7,rmpct,0,o")  # and a last line cut short
    header, valid, done = sweep.scan_done(path)
    assert valid == len(data) and ("rmpct", 7) in done and ("rmpct", "29") in done and ("rmpct", 30) not in done
    assert done.count("rmpct", 30) == 30 and done.count("rmpct", 10) == 10 and done.count("other", 30) == 0
    assert len(sweep.read_table(path)) == len(sweep.read_rows(path)[1]) == 60
    assert sweep.read_table(tmp_path / "missing.csv").header == [] and sweep.scan_done(tmp_path / "none")[1] == 0


def test_a_sample_set_counts_bits_per_variant():
    done = SampleSet()
    assert done.add("a", 3) and not done.add("a", "3") and done.add("b", 3) and done.add("a", 17)
    assert done.add("a", "x1") and ("a", "x1") in done and ("a", 4) not in done
    assert [done.count("a", n) for n in (0, 3, 4, 17, 18, 1000)] == [0, 0, 1, 1, 2, 2]


@dataclass(frozen=True)
class _Echo:
    path: str
    n: int

    def __call__(self):
        return self.path, self.n


def test_a_shipped_reference_carries_no_path_of_the_client(tmp_path):
    source = tmp_path / "design.json"
    source.write_text('{"x": 1}')
    ref = ShippedFile.of(source)
    assert ref.sha256 == file_sha256(source) and ref.name == "design.json"
    again = pickle.loads(pickle.dumps(ref))
    assert again == ref and again.source is None and str(tmp_path) not in repr(pickle.dumps(ref))
    made = WithFiles.of(_Echo, path=ref, n=2)
    assert made() == (str(source), 2)  # called here: the client's copy
    shipped = pickle.loads(pickle.dumps(made))
    assert shipped == made and shipped.files == (ref,)
    built = shipped.build(lambda r: tmp_path / "cache" / r.sha256 / r.name)
    assert built() == (str(tmp_path / "cache" / ref.sha256 / "design.json"), 2)
    with pytest.raises(sweep.ShippingError, match="only through a worker cache"):
        shipped()  # received from elsewhere: no source to fall back on


def test_a_worker_cache_fetches_verifies_and_replaces_a_corrupted_entry(tmp_path):
    source = tmp_path / "Plant5R.fmu"
    source.write_bytes(b"PK" + bytes(range(256)) * 40)
    ref, fetched = ShippedFile.of(source), []

    def fetch(r):
        fetched.append(r.name)
        return source.read_bytes()

    cache = WorkerCache(tmp_path / "cache")
    path = cache.path(ref, fetch)
    assert path == tmp_path / "cache" / ref.sha256 / "Plant5R.fmu" and file_sha256(path) == ref.sha256
    assert cache.path(ref, fetch) == path and fetched == ["Plant5R.fmu"]  # reused
    data = bytearray(path.read_bytes())
    data[100] ^= 0xFF
    path.write_bytes(bytes(data))
    notes: list[str] = []
    assert WorkerCache(tmp_path / "cache").path(ref, fetch, notes) == path  # another process, same folder
    assert len(notes) == 1 and "failed its hash check" in notes[0] and "Plant5R.fmu" in notes[0]
    assert fetched == ["Plant5R.fmu"] * 2 and file_sha256(path) == ref.sha256
    with pytest.raises(sweep.ShippingError, match="does not match its sha256"):
        WorkerCache(tmp_path / "other").path(ref, lambda r: b"something else")
