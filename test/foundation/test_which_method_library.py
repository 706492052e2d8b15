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


# ------------------------------------------------------------------ what the library's runs learn from
def episode_with_pauses():
    import numpy as np
    from dac_ros.core.episodes import Episode

    rng = np.random.default_rng(0)
    obs = rng.normal(size=(6, 3)).astype(np.float32)
    nxt = np.vstack([obs[1:], rng.normal(size=(1, 3))]).astype(np.float32)
    actions = np.array([[0.5, 0, 0], [0, 0, 0], [0, -0.2, 0], [0, 0, 0], [0.01, 0, 0], [0, 0, 0]], np.float32)
    return Episode(obs, actions, nxt, terminated=True, metadata={"success": True})


def test_the_library_gets_the_demonstration_steps_the_project_keeps():
    import numpy as np
    from dac_ros.core.absorbing import ABSORBING, expert_transitions

    episode = episode_with_pauses()
    kept = bench_which_method.kept_steps(episode)
    # the ordinary zero-action steps go (rows 1 and 3); a small action stays, and so does the step into the
    # terminal state although its action is zero
    assert np.array_equal(kept.actions, episode.actions[[0, 2, 4, 5]])
    assert np.array_equal(kept.observations, episode.observations[[0, 2, 4, 5]])
    assert np.array_equal(kept.next_observations, episode.next_observations[[0, 2, 4, 5]])
    assert kept.terminated and kept.metadata == {"success": True}
    # the same steps as the expert buffer of every project learner (absorbing rows and indicator aside)
    ours = expert_transitions([episode], absorbing=True)
    ordinary = ours.masks != ABSORBING
    assert np.array_equal(ours.observations[ordinary, :-1], kept.observations)
    assert np.array_equal(ours.actions[ordinary], kept.actions)


def test_the_library_bc_is_timed_and_evaluated_as_the_project_bc():
    import argparse

    args = argparse.Namespace(bc_steps=5000, adversarial_steps=300_000, adversarial_eval_every=10_000, steps=10_000)
    assert bench_which_method.budget(args, "imitation-bc") == bench_which_method.budget(args, "bc") == 5000
    assert bench_which_method.library_eval_every(args, "imitation-bc") == bench_which_method.BC_EVAL_EVERY
    assert bench_which_method.budget(args, "imitation-airl") == 300_000
    assert bench_which_method.library_eval_every(args, "imitation-airl") == 10_000
