"""bench_which_method's records stand only for the settings they were made with: a run with a preset is
recorded with what the preset sets, so a record made before the preset changed is measured again."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import bench_which_method  # noqa: E402
from run_records import RunRecords  # noqa: E402


def args():
    return argparse.Namespace(task="KukaReach-v0", steps=10_000, bc_steps=5000, adversarial_steps=300_000,
                              adversarial_eval_every=10_000, record=20, validation_episodes=50, held_out_episodes=100)


def test_a_teleop_run_is_recorded_with_what_its_preset_sets():
    from dac_ros.core.config import PRESETS

    settings = bench_which_method.run_settings(args(), ("novice", 20, 1, "dac", 0))
    assert settings["flags"] == ["--preset", "teleop"]
    assert settings["preset"] == PRESETS["teleop"]
    assert "preset" not in bench_which_method.run_settings(args(), ("scripted", 20, 1, "dac", 0))
    assert "preset" not in bench_which_method.run_settings(args(), ("novice", 20, 1, "bc", 0))


def test_a_record_made_before_the_preset_changed_is_not_this_run(tmp_path, monkeypatch):
    from dac_ros.core import config

    run = ("novice", 20, 1, "dac", 0)
    records = RunRecords("which_method_kukareach", root=tmp_path)
    records.save(bench_which_method.run_name(run), bench_which_method.run_settings(args(), run), {"reach_90": 3000},
                 revision="abc", machine="here", measured="2026-01-01")
    assert records.load(bench_which_method.run_name(run), bench_which_method.run_settings(args(), run)) is not None
    monkeypatch.setitem(config.PRESETS, "teleop", {**config.PRESETS["teleop"], "catch_up": False})
    assert records.load(bench_which_method.run_name(run), bench_which_method.run_settings(args(), run)) is None


def test_the_report_covers_every_cell_and_seed_whichever_runs_a_command_made():
    asked = argparse.Namespace(**vars(args()), sources=["novice"], counts=[4], subsampling=[20], seeds=[1])
    whole = bench_which_method.whole_plan(asked)
    assert whole.seeds == [0, 1, 2]
    assert whole.sources == list(bench_which_method.PLANS["KukaReach-v0"].sources)
    assert (whole.counts, whole.subsampling) == ([1, 4, 20], [1, 20])
    assert bench_which_method.whole_plan(argparse.Namespace(**{**vars(asked), "seeds": [3]})).seeds == [0, 1, 2, 3]


def test_a_run_holds_when_its_last_evaluation_is_within_5_points_of_its_best():
    def run(reach, xs, ys):
        return {"reach_90": reach, "curve": [xs, ys], "best": max(ys), "final": ys[-1]}

    runs = [run(2000, [1000, 2000, 3000, 4000], [0.2, 0.92, 0.80, 0.96]),   # dips, ends within 5 points
            run(1000, [1000, 2000, 3000], [0.98, 1.0, 0.90]),               # ends 10 points below its best
            run(None, [1000, 2000], [0.1, 0.5])]                           # never got there: not counted
    assert bench_which_method.after_reaching(runs[0]) == [0.92, 0.80, 0.96]
    assert bench_which_method.after_reaching(runs[2]) == []
    text = bench_which_method.holding(runs, "90 %")
    assert bench_which_method.holding(runs, "90 %", "from people").startswith("Of DAC's 2 runs at 90 % from people, 1 end")
    assert text.startswith("Of DAC's 2 runs at 90 %, 1 end within 5 points of their best evaluation")
    assert "a median 0.85 (the lowest of all 0.80)" in text
    assert bench_which_method.holding(runs[2:], "90 %") == ""
    one = bench_which_method.holding(runs[1:], "80 %", "from scripted ones")
    assert one.startswith("DAC's one run at 80 % from scripted ones ends more than 5 points below")
    assert "its lowest is 0.90" in one
    assert "ends within 5 points" in bench_which_method.holding(runs[:1], "90 %")
