"""bench_which_method's comparison of the imitation library's runs with DAC's in the same cell: medians over
seeds, a seed that never got there counted as later than any that did, a bound where the median never did."""
from __future__ import annotations

import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import bench_which_method  # noqa: E402


def runs(*reached, last=300_000):
    return [{"seed": i, "reach_90": r, "curve": [[0, last], [0.0, 1.0]]} for i, r in enumerate(reached)]


def test_the_ratio_is_of_the_medians_over_seeds():
    assert bench_which_method.against_dac(runs(90_000, 60_000, 120_000), runs(3000, 2000, 4000)) == "30.0x"


def test_a_seed_that_never_got_there_counts_as_the_latest():
    # medians 120k (the never is above it) against 3000
    assert bench_which_method.against_dac(runs(None, 60_000, 120_000), runs(3000, 2000, 4000)) == "40.0x"


def test_a_median_that_never_got_there_is_a_bound_from_the_steps_run():
    assert bench_which_method.against_dac(runs(None, None, 120_000, last=300_000), runs(3000)) == "> 100.0x"


def test_no_ratio_without_a_dac_time_to_compare():
    assert bench_which_method.against_dac(runs(90_000), runs(None)) == "-"
    assert bench_which_method.against_dac(runs(90_000), []) == "-"
