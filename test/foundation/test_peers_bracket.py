"""bench_peers' report: the seeds it covers, and its bracket on the ratio of env steps to 90 %: each method crossed the threshold after its last
evaluation below it and at its first at or above, so the ratio lies between the two bounds."""
from __future__ import annotations

import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import bench_peers  # noqa: E402


def test_the_last_evaluation_below_is_the_one_before_the_first_at_the_threshold():
    curve = ([0, 10_240, 20_480, 30_720, 40_960], [0.0, 0.5, 0.95, 0.8, 1.0])
    # a later dip below does not move it: the crossing is the first one
    assert bench_peers.last_below(curve, 0.9) == 10_240
    assert bench_peers.last_below(curve, 0.5) == 0
    assert bench_peers.last_below(curve, 1.0) == 30_720


def test_a_run_at_the_threshold_from_its_first_evaluation_crossed_after_step_zero():
    assert bench_peers.last_below(([500, 1000], [0.9, 1.0]), 0.9) == 0


def test_the_median_of_an_odd_and_an_even_count_is_the_upper_middle():
    assert bench_peers.median_of([3, 1, 2]) == 2
    assert bench_peers.median_of([4, 1, 3, 2]) == 3


def test_the_report_covers_every_seed_whichever_a_command_ran():
    import argparse

    assert bench_peers.every_seed(argparse.Namespace(seeds=[4], demos=20)).seeds == [0, 1, 2, 3, 4]
    assert bench_peers.every_seed(argparse.Namespace(seeds=[7], demos=20)).seeds == [0, 1, 2, 3, 4, 7]


def _summary(curve, complete=True):
    reached = next((x for x, r in zip(*curve) if r >= 0.9), None)
    return {"curve": curve, "complete": complete, "reach_90": reached}


def test_each_round_runs_are_planned_only_for_settings_that_reached_90_on_every_seed(monkeypatch):
    import argparse

    args = argparse.Namespace(seeds=[0, 1], demos=20)
    runs = {("airl", 0, "kuka"): _summary(([0, 10_240], [0.0, 1.0])),
            ("airl", 0, "seals-hopper"): _summary(([0, 10_240], [0.0, 0.1])),
            ("airl", 1, "kuka"): _summary(([0, 10_240], [0.0, 0.95])),
            ("gail", 0, "kuka"): _summary(([0, 10_240], [0.0, 0.2])),
            ("gail", 0, "seals-hopper"): _summary(([0, 10_240], [0.0, 0.1])),
            ("gail", 1, "kuka"): _summary(([0, 10_240], [0.0, 0.2]))}
    monkeypatch.setattr(bench_peers, "summary", lambda a, m, s, t: runs.get((m, s, t)))
    plan = bench_peers.planned(args)
    assert [r for r in plan if r[2].endswith(bench_peers.EACH_ROUND)] == [("airl", 0, "kuka-each-round"),
                                                                          ("airl", 1, "kuka-each-round")]
    runs["airl", 1, "kuka"] = _summary(([0, 10_240], [0.0, 0.85]))   # one seed short of 90 %: none planned
    assert not [r for r in bench_peers.planned(args) if r[2].endswith(bench_peers.EACH_ROUND)]


def test_an_each_round_run_evaluates_every_ppo_round_of_its_settings_and_stops_at_90():
    import argparse

    args = argparse.Namespace(seeds=[0], demos=20, steps=10_000, bc_steps=5_000, adversarial_steps=300_000,
                              adversarial_eval_every=10_000, held_out_episodes=100, work=Path("/tmp/w"))
    fine = bench_peers.command(args, "airl", 0, "kuka-each-round")
    coarse = bench_peers.command(args, "airl", 0, "kuka")
    assert fine[fine.index("--eval-every") + 1] == "2048"   # kuka_airl.json: 8 envs x 256 steps a round
    assert fine[fine.index("--stop-at") + 1] == "0.9" and "--stop-at" not in coarse
    assert fine[fine.index("--stop-patience") + 1] == "3"
    assert fine[fine.index("--settings") + 1] == coarse[coarse.index("--settings") + 1]
    assert bench_peers.run_settings(args, "airl", 0, "kuka-each-round")["eval_every"] == 2048
    assert bench_peers.label_of("airl", "kuka-each-round") == "airl (kuka settings, evaluated each round)"


def test_shared_agreement_counts_the_shared_evaluations_with_the_same_success():
    fine = _summary(([0, 2048, 4096, 10_240, 12_288, 20_480], [0.0, 0.1, 0.2, 0.3, 0.5, 0.9]))
    coarse = _summary(([0, 10_240, 20_480, 30_720], [0.0, 0.3, 0.88, 1.0]))
    assert bench_peers.shared_agreement(fine, coarse) == (2, 3)


def test_a_pinned_run_is_at_90_where_its_policy_held_on_three_sets_of_layouts_not_at_a_lucky_evaluation():
    evals = [{"x": 2000, "success_rate": 0.5}, {"x": 2250, "success_rate": 0.92},
             {"x": 2250, "success_rate": 0.84, "confirms": 1},                  # the lucky one: not confirmed
             {"x": 2500, "success_rate": 0.9}, {"x": 2500, "success_rate": 0.94, "confirms": 1},
             {"x": 2500, "success_rate": 0.96, "confirms": 2}]
    assert bench_peers.held_at(evals, 0.9) == 2500
    assert bench_peers.held_at(evals[:5], 0.9) is None            # confirmation 2 not there yet
    assert bench_peers.held_at(evals[:3], 0.9) is None
    run = {"curve": ([2000, 2250, 2500], [0.5, 0.92, 0.9]), "reach_90": 2500}
    assert bench_peers.crossed_after(run, True) == 2250            # the policy before the one that held
    assert bench_peers.crossed_after(run, False) == 2000           # the coarse rule: the first evaluation at 90 %


def test_a_dense_dac_run_is_the_coarse_one_evaluated_every_50_env_steps_and_stopped_at_90():
    import argparse

    args = argparse.Namespace(seeds=[0], demos=20, steps=10_000, bc_steps=5_000, adversarial_steps=300_000,
                              adversarial_eval_every=10_000, held_out_episodes=100, work=Path("/tmp/w"))
    for coarse in ("dac", "dac-catch-up"):
        dense = bench_peers.command(args, coarse + "-dense", 0, "")
        plain = bench_peers.command(args, coarse, 0, "")
        assert dense[dense.index("--dense-eval-every") + 1] == "50" and "--dense-eval-every" not in plain
        assert dense[dense.index("--stop-at-success") + 1] == "0.9" and dense[dense.index("--stop-patience") + 1] == "3"
        assert "--stop-confirm" in dense
        extra = [a for a in dense if a not in plain]
        assert set(extra) <= {"--dense-eval-every", "50", "--stop-at-success", "0.9", "--stop-confirm",
                              "--stop-patience", "3"} | {
            str(p) for p in (args.work / "KukaReach-v0" / f"{coarse}-dense-s0",)}
        assert bench_peers.coarse_of(coarse + "-dense", 0, "") == (coarse, 0, "")
    assert bench_peers.label_of("dac-catch-up-dense", "") == "dac-catch-up (evaluated every 50 env steps)"
    assert bench_peers.pinned("dac-dense", "") and bench_peers.pinned("airl", "kuka-each-round")
    assert not bench_peers.pinned("dac", "") and not bench_peers.pinned("airl", "kuka")
