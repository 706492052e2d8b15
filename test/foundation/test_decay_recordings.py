"""bench_decay's runs on more than one recording: a variant run on another recording than the tables' is compared
across recordings, seed by seed, with the revisions its runs were measured at; a variant run on another
recording only is listed there too; one run on the tables' recording only is not."""
from __future__ import annotations

import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import bench_decay  # noqa: E402

PRESET, OTHER = "absorbing-weight-4-idle-0.05-gp-1-noise-0.2", "paper"
NEW = "absorbing-weight-4-idle-0.05-gp-1-noise-0.2-catch-up"


def run(reach):
    return {"reach_90": reach, "best": 1.0, "final": 1.0, "at_3x": None if reach is None else 1.0}


def test_a_variant_on_two_recordings_is_compared_seed_by_seed():
    by_recording = {"main": {PRESET: {0: run(4507), 1: run(3500)}, OTHER: {0: run(5000)}},
                    "sha256-abc": {PRESET: {0: run(3503), 1: run(None), 2: run(4000)}}}
    notes = {"main": "Demonstrations: 619 steps.", "sha256-abc": "Demonstrations: 581 steps."}
    text = bench_decay.other_recordings_note(by_recording, notes, "main")
    rows = [line for line in text.splitlines() if line.startswith(f"| {PRESET}")]
    # no records of these runs: no revisions to give
    assert rows == [f"| {PRESET} | main (the tables') | 0, 1 | 4507, 3500 | 4004 | 1 of 2 | 2 of 2 | - |",
                    f"| {PRESET} | sha256-abc | 0, 1, 2 | 3503, never, 4000 | 4000 | 2 of 3 | 2 of 3 | - |"]
    assert "Recording sha256-abc: 581 steps." in text
    assert f"by 4000, per recording: {PRESET}: 1 of 2 on main, 2 of 3 on sha256-abc." in text
    assert f"| {OTHER} |" not in text   # on one recording only: the tables have it


class Records:
    """Records of two of the new variant's runs, measured at two revisions."""

    @staticmethod
    def rows():
        return {f"{NEW}-s0-sha256-abc": {"revision": "def5678"}, f"{NEW}-s1-sha256-abc": {"revision": "abc1234"}}


def test_a_variant_run_only_on_another_recording_is_listed_with_its_revisions(monkeypatch):
    monkeypatch.setattr(bench_decay, "RECORDS", Records)
    by_recording = {"main": {OTHER: {0: run(5000)}}, "sha256-abc": {NEW: {0: run(3000), 1: run(2500), 2: run(4600)}}}
    text = bench_decay.other_recordings_note(by_recording, {"main": "", "sha256-abc": "581 steps."}, "main")
    rows = [line for line in text.splitlines() if line.startswith(f"| {NEW}")]
    assert rows == [f"| {NEW} | sha256-abc | 0, 1, 2 | 3000, 2500, 4600 | 3000 | 2 of 3 | 3 of 3 | abc1234, def5678 |"]
    assert f"{NEW}: 2 of 3 on sha256-abc." in text
    assert f"| {OTHER} |" not in text


def test_nothing_to_say_with_one_recording():
    assert bench_decay.other_recordings_note({"main": {PRESET: {0: run(3500)}}}, {"main": ""}, "main") == ""
