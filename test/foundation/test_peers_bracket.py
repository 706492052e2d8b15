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
