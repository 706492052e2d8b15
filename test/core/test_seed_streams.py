"""The reset-seed streams: no evaluation replays a layout that training or a demonstration used."""
import pytest

from dac_kuka_sim.experts import episode_seeds
from dac_ros import tasks
from dac_ros.core.training import LoopConfig

RUN_SEEDS = range(0, 60)          # past the first seeds whose training streams are moved
TRAIN_EPISODES = 20_000            # a 1M-step MuJoCo run of 50-step episodes
FIXED_EPISODES = 1_000
DEMOS = 100


def ranges() -> dict[str, range]:
    out = {name: range(start, start + FIXED_EPISODES) for name, start in (
        ("eval", tasks.EVAL_SEED), ("show", tasks.SHOW_SEED), ("held-out", tasks.HELD_OUT_SEED),
        ("validation", tasks.VALIDATION_SEED))}
    for s in RUN_SEEDS:
        out[f"train {s}"] = range(tasks.train_seed(s), tasks.train_seed(s) + TRAIN_EPISODES)
        out[f"demo {s}"] = range(tasks.demo_seed(s), tasks.demo_seed(s) + DEMOS)
    return out


def test_no_two_streams_share_a_seed():
    spans = sorted(ranges().items(), key=lambda item: item[1].start)
    for (name_a, a), (name_b, b) in zip(spans, spans[1:]):
        assert a.stop <= b.start, f"{name_a} {a} overlaps {name_b} {b}"


def test_the_trainer_evaluates_on_the_eval_stream():
    assert LoopConfig().eval_seed == tasks.EVAL_SEED


def test_scripted_demonstrations_avoid_every_stream():
    """Their seeds are hashed to 32 bits: checked over the seeds and counts studies use."""
    taken = ranges().values()
    for s in range(10):
        for seed in episode_seeds(s, DEMOS):
            assert not any(seed in r for r in taken), (s, seed)


def test_the_first_seeds_keep_their_training_layouts_and_bad_seeds_are_refused():
    assert [tasks.train_seed(s) for s in range(3)] == [0, 100_003, 200_006]
    assert tasks.train_seed(10) > 2 ** 32 > tasks.RESERVED_END > tasks.demo_seed(8999)
    for bad in (-1, 1.5):
        with pytest.raises(ValueError, match="non-negative integer"):
            tasks.train_seed(bad)
    with pytest.raises(ValueError, match="up to 8999"):
        tasks.demo_seed(9000)
