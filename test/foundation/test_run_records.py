"""Benchmark run records: a finished run's summary, kept in the repository, is used only for the run
it describes (same settings), and a damaged record is a one-line error naming it."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import run_records  # noqa: E402

SETTINGS = {"task": "KukaReach-v0", "method": "dac", "seed": 1, "budget": 10_000, "flags": ["--absorbing-weight", "4"]}
SUMMARY = {"seed": 1, "reach_90": 4500, "held_out": 0.99, "curve": [[0, 250], [0.0, 0.1]]}


def test_a_record_comes_back_for_the_same_settings_only(tmp_path):
    records = run_records.RunRecords("which_method_kukareach", root=tmp_path)
    records.save("novice-4-sub1/dac-s1", SETTINGS, SUMMARY, revision="abc1234")
    back = records.load("novice-4-sub1/dac-s1", SETTINGS)
    assert back is not None and back.summary == SUMMARY and back.revision == "abc1234"
    assert records.load("novice-4-sub1/dac-s1", {**SETTINGS, "budget": 20_000}) is None   # planned longer: rerun
    assert records.load("novice-4-sub1/dac-s1", {**SETTINGS, "flags": []}) is None
    assert records.load("novice-4-sub1/dac-s2", SETTINGS) is None
    assert len(list((tmp_path / "which_method_kukareach").glob("*.json"))) == 1   # one file per run


def test_saving_the_same_run_again_keeps_its_revision_and_date(tmp_path):
    records = run_records.RunRecords("s", root=tmp_path)
    records.save("r", SETTINGS, SUMMARY, revision="old0001")
    path = records.path("r")
    row = json.loads(path.read_text())
    row["measured"] = "2026-01-01"
    path.write_text(json.dumps(row))
    records.save("r", SETTINGS, SUMMARY, revision="new0002")
    assert records.load("r", SETTINGS).revision == "old0001"
    assert records.load("r", SETTINGS).measured == "2026-01-01"
    records.save("r", SETTINGS, {**SUMMARY, "held_out": 0.5}, revision="new0002")   # measured again: replaced
    assert records.load("r", SETTINGS).revision == "new0002"

    records.save("r", SETTINGS, {**SUMMARY, "held_out": 0.5, "first": (250, 0.1)}, revision="new0003")
    # The same run again, with tuples where the record read back has lists: still the same run.
    records.save("r", SETTINGS, {**SUMMARY, "held_out": 0.5, "first": (250, 0.1)}, revision="new0004")
    assert records.load("r", SETTINGS).revision == "new0003"


@pytest.mark.parametrize("text", ["{not json", json.dumps({"settings": {}}), json.dumps([1, 2])])
def test_a_damaged_record_is_a_one_line_error_naming_it(tmp_path, text):
    records = run_records.RunRecords("s", root=tmp_path)
    records.folder.mkdir(parents=True)
    records.path("r").write_text(text)
    with pytest.raises(SystemExit) as raised:
        records.load("r", SETTINGS)
    message = str(raised.value)
    assert "\n" not in message and str(records.path("r")) in message and "not a run record" in message


def test_the_note_names_the_revisions_and_dates_of_carried_runs():
    carried = {"a": run_records.Carried({}, "0b7f845", "2026-12-17", "Xeon"),
               "b": run_records.Carried({}, "1f5727c", "2026-12-18", "EPYC")}
    note = run_records.carried_note(carried, "benchmarks/results/records/x/")
    assert note.startswith("2 of the runs are carried")
    assert "0b7f845, 1f5727c" in note and "2026-12-17, 2026-12-18" in note and "EPYC; Xeon" in note and "benchmarks/results/records/x/" in note
    assert run_records.carried_note({}, "x") == ""
