"""Demonstration files (.npz): loading, refusing bad files, and the same subsampled data for every learner."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from dac_ros.core import AgentConfig, BCAgent, DACAgent, variant
from dac_ros.core.absorbing import expert_transitions
from dac_ros.demo_files import load_npz_demonstrations, normalized_score, read_provenance, select_trajectories

ROOT = Path(__file__).resolve().parents[2]
LENGTHS = [30, 45, 25, 60, 41, 50]


def _arrays(lengths=LENGTHS, obs_dim=3, act_dim=2, seed=0) -> dict[str, np.ndarray]:
    """Trajectories whose step t of trajectory i has observation [i, t, ...] (so slices are checkable)."""
    rng = np.random.default_rng(seed)
    total = sum(lengths)
    traj = np.repeat(np.arange(len(lengths)), lengths)
    step = np.concatenate([np.arange(n) for n in lengths])
    obs = np.concatenate([traj[:, None], step[:, None], rng.normal(size=(total, obs_dim - 2))], axis=1)
    return {"observations": obs.astype(np.float32), "next_observations": (obs + 0.5).astype(np.float32),
            "actions": rng.uniform(-1, 1, (total, act_dim)).astype(np.float32),
            "rewards": rng.normal(size=total).astype(np.float32), "lengths": np.array(lengths, dtype=np.int64),
            "terminated": np.array([i % 2 == 0 for i in range(len(lengths))]),
            "truncated": np.array([i % 2 == 1 for i in range(len(lengths))])}


def _write(tmp_path: Path, arrays: dict[str, np.ndarray], name: str = "demo.npz") -> Path:
    path = tmp_path / name
    np.savez_compressed(path, **arrays)
    return path


def test_loads_each_trajectory_with_its_steps_and_end(tmp_path):
    path = _write(tmp_path, _arrays())
    episodes = load_npz_demonstrations(path)
    assert [len(e) for e in episodes] == LENGTHS
    for i, ep in enumerate(episodes):
        assert np.all(ep.observations[:, 0] == i)
        assert np.array_equal(ep.observations[:, 1], np.arange(LENGTHS[i]))
        assert np.allclose(ep.next_observations, ep.observations + 0.5, atol=1e-6)
        # time-limit ends are truncation: no absorbing state for them
        assert (ep.terminated, ep.truncated) == ((True, False) if i % 2 == 0 else (False, True))
        assert ep.rewards is not None and ep.rewards.shape == (LENGTHS[i],)
        assert ep.metadata["trajectory"] == i


def test_a_trajectory_that_neither_terminated_nor_truncated_is_read_as_truncated(tmp_path):
    arrays = _arrays()
    arrays["terminated"][:] = False
    del arrays["truncated"]
    episodes = load_npz_demonstrations(_write(tmp_path, arrays))
    assert all(ep.truncated and not ep.terminated for ep in episodes)


def test_count_and_seed_choose_which_trajectories(tmp_path):
    path = _write(tmp_path, _arrays())
    assert [e.metadata["trajectory"] for e in load_npz_demonstrations(path, 2)] == [0, 1]
    chosen = [e.metadata["trajectory"] for e in load_npz_demonstrations(path, 3, seed=5)]
    assert chosen == select_trajectories(len(LENGTHS), 3, 5)
    assert chosen == [e.metadata["trajectory"] for e in load_npz_demonstrations(path, 3, seed=5)]  # reproducible
    assert len(set(chosen)) == 3 and chosen == sorted(chosen)
    assert len({tuple(select_trajectories(len(LENGTHS), 3, s)) for s in range(10)}) > 1
    with pytest.raises(ValueError, match="asked for 7 trajectories, the file has 6"):
        load_npz_demonstrations(path, 7)


_UNPICKLED: list[str] = []


def _mark() -> str:
    _UNPICKLED.append("ran")
    return "payload"


class _Payload:
    def __reduce__(self):
        return (_mark, ())


def test_a_file_with_pickled_objects_is_refused_without_running_them(tmp_path):
    arrays = _arrays()
    arrays["metadata"] = np.array([_Payload()], dtype=object)
    path = _write(tmp_path, arrays)
    _UNPICKLED.clear()
    with pytest.raises(ValueError) as info:
        load_npz_demonstrations(path)
    message = str(info.value)
    assert str(path) in message and "pickled" in message and "\n" not in message
    assert _UNPICKLED == []


def test_a_truncated_file_is_refused(tmp_path):
    path = _write(tmp_path, _arrays())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=f"^{path}: not"):
        load_npz_demonstrations(path)


def test_a_missing_or_foreign_file_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no such demonstration file"):
        load_npz_demonstrations(tmp_path / "absent.npz")
    text = tmp_path / "notes.npz"
    text.write_text("observations, actions\n")
    with pytest.raises(ValueError, match=f"^{text}: not an .npz"):
        load_npz_demonstrations(text)


def _drop(key):
    def edit(a):
        del a[key]
    return edit


def _set(key, value):
    def edit(a):
        a[key] = value(a)
    return edit


@pytest.mark.parametrize("edit, words", [
    (_drop("actions"), "lacks the arrays ['actions']"),
    (_drop("lengths"), "lacks the arrays ['lengths']"),
    (_set("lengths", lambda a: a["lengths"] + 1), "'observations' has shape"),
    (_set("lengths", lambda a: a["lengths"].astype(np.float32)), "'lengths' must be"),
    (_set("lengths", lambda a: np.concatenate([[0], a["lengths"]])), "'lengths' must be"),
    (_set("next_observations", lambda a: a["next_observations"][:, :2]), "'next_observations'"),
    (_set("actions", lambda a: a["actions"][:-1]), "'actions' has shape"),
    (_set("terminated", lambda a: a["terminated"][:-1]), "'terminated' must be 6 booleans"),
    (_set("truncated", lambda a: np.full(6, 2)), "'truncated' must be 6 booleans"),
    (_set("rewards", lambda a: a["rewards"][:-3]), "'rewards' has shape"),
    (_set("observations", lambda a: np.where(np.arange(len(a["observations"]))[:, None] == 7, np.nan,
                                            a["observations"])), "'observations' holds non-finite"),
])
def test_inconsistent_arrays_are_refused_naming_the_file(tmp_path, edit, words):
    arrays = _arrays()
    edit(arrays)
    path = _write(tmp_path, arrays)
    with pytest.raises(ValueError) as info:
        load_npz_demonstrations(path)
    assert str(info.value).startswith(f"{path}: ") and words in str(info.value) and "\n" not in str(info.value)


def test_provenance_gives_the_normalised_score(tmp_path):
    path = _write(tmp_path, _arrays())
    with pytest.raises(ValueError, match="no provenance file"):
        read_provenance(path)
    path.with_suffix(".json").write_text(json.dumps({"expert_return_mean": 3000.0}))
    with pytest.raises(ValueError, match="lacks the number 'random_return_mean'"):
        read_provenance(path)
    path.with_suffix(".json").write_text(json.dumps({"expert_return_mean": 3000.0, "random_return_mean": 20.0}))
    provenance = read_provenance(path)
    assert normalized_score(3000.0, provenance) == 1.0
    assert normalized_score(20.0, provenance) == 0.0
    assert normalized_score(1510.0, provenance) == pytest.approx(0.5)


def _runner():
    spec = importlib.util.spec_from_file_location("run_imitation", ROOT / "benchmarks" / "imitation" / "run_imitation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("seed", [0, 3])
def test_dac_bc_and_the_imitation_runner_learn_from_the_same_subsampled_steps(tmp_path, seed):
    arrays = _arrays(lengths=[100, 120, 90, 110, 95, 130])
    path = _write(tmp_path, arrays)
    episodes = load_npz_demonstrations(path, 4, seed=seed)
    runner = _runner()
    assert runner.select_trajectories(6, 4, seed) == select_trajectories(6, 4, seed)
    theirs = runner.subsampled_transitions(runner.load_arrays(path), 4, seed, 20)

    expected = expert_transitions(episodes, absorbing=False, subsampling=20, rng=np.random.default_rng([seed, 1]))
    assert np.array_equal(theirs["obs"], expected.observations[:, :-1])
    assert np.array_equal(theirs["acts"], expected.actions)
    assert np.array_equal(theirs["next_obs"], expected.next_observations[:, :-1])
    assert 4 * 90 // 20 <= len(theirs["obs"]) <= 4 * 130 // 20 + 4

    obs_dim, act_dim = episodes[0].obs_dim, episodes[0].act_dim
    dac = DACAgent(obs_dim, act_dim, variant("dac", AgentConfig(subsampling=20)), episodes, seed=seed)
    rows = dac.expert.all()
    ordinary = rows.masks.numpy() != -1
    # DAC (absorbing states on) keeps the same ordinary steps and adds absorbing ones with weight 1/20
    assert np.array_equal(rows.act.numpy()[ordinary], expected.actions)
    assert np.allclose(rows.weights.numpy()[~ordinary], 1 / 20)
    assert (~ordinary).sum() == sum(e.terminated for e in episodes)
    bc = BCAgent(obs_dim, act_dim, expert_episodes=episodes, subsampling=20, seed=seed)
    assert np.array_equal(bc.actions.numpy(), expected.actions)


@pytest.mark.parametrize("path", sorted((ROOT / "data" / "mujoco").glob("*.npz")), ids=lambda p: p.stem)
def test_the_shipped_demonstrations_load_and_agree_with_their_provenance(path):
    provenance = read_provenance(path)
    episodes = load_npz_demonstrations(path)
    assert len(episodes) == provenance["trajectories"]
    assert sum(len(e) for e in episodes) == provenance["steps"]
    returns = [float(np.sum(e.rewards)) for e in episodes]
    assert np.mean(returns) == pytest.approx(provenance["expert_return_mean"], rel=1e-4)
    assert np.std(returns) == pytest.approx(provenance["expert_return_std"], rel=1e-3, abs=1e-3)
    assert provenance["expert_return_mean"] > provenance["random_return_mean"]
    assert normalized_score(provenance["expert_return_mean"], provenance) == pytest.approx(1.0)


def test_the_imitation_runner_stops_at_its_first_evaluation_at_the_stop_rate():
    import argparse

    finished = _runner().finished
    result = {"x_key": "env_steps", "evaluations": []}
    args = argparse.Namespace(steps=10_000, stop_at=0.9, stop_patience=1)
    assert not finished(args, result)
    result["evaluations"].append({"env_steps": 2048, "success_rate": 0.88})
    assert not finished(args, result)
    result["evaluations"].append({"env_steps": 4096, "success_rate": 0.9})
    assert finished(args, result)
    assert not finished(argparse.Namespace(steps=10_000, stop_at=None, stop_patience=1), result)   # to --steps
    result["evaluations"].append({"env_steps": 10_240, "success_rate": 0.0})
    assert finished(argparse.Namespace(steps=10_000, stop_at=None, stop_patience=1), result)


def test_the_imitation_runner_stops_only_once_the_policy_held_on_every_set_of_layouts():
    import argparse

    runner = _runner()
    args = argparse.Namespace(steps=100_000, stop_at=0.9, stop_patience=3, eval_episodes=50)
    result = {"x_key": "env_steps", "evaluations": [{"env_steps": 2048, "success_rate": 0.92}]}
    asked = []

    def evaluate_on(rates):
        def run(seed, k):
            asked.append(seed)
            result["evaluations"].append({"env_steps": 2048, "success_rate": rates[k - 1], "confirms": k})
        return run

    runner.confirm(args, result, evaluate_on([0.86, 1.0]))   # the first confirmation falls short: no second
    assert asked == [1_000_050] and not runner.finished(args, result)
    result["evaluations"].append({"env_steps": 4096, "success_rate": 0.9})
    runner.confirm(args, result, evaluate_on([0.94, 0.9]))
    assert asked == [1_000_050, 1_000_050, 1_000_100] and runner.finished(args, result)
