"""Episode bags: writing, atomic completion, reading back, and the dac_bag tool."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dac_kuka_sim.layout import LAYOUT_VERSION

from dac_ros import bag_cli
from dac_ros.bags import (BagError, EpisodeBagWriter, find_bags, load_demonstrations, next_episode_index, read_bag,
                          read_episodes, safe_name, typestore)

OBS_DIM = 5


def transition_cdr(episode_id: int, step: int, obs: np.ndarray, action: np.ndarray, nxt: np.ndarray,
                   terminated: bool, truncated: bool, task: str = "KukaReach-v0") -> bytes:
    ts = typestore()
    T = ts.types
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=step, nanosec=0), frame_id="world")
    msg = T["dac_msgs/msg/Transition"](
        header=header, episode_id=episode_id, step=step, task=task,
        observation=obs.astype(np.float32), action=action.astype(np.float32), next_observation=nxt.astype(np.float32),
        reward=float(terminated), terminated=terminated, truncated=truncated)
    return bytes(ts.serialize_cdr(msg, "dac_msgs/msg/Transition"))


def summary_cdr(episode_id: int, length: int, success: bool, target: int) -> bytes:
    ts = typestore()
    T = ts.types
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
    msg = T["dac_msgs/msg/EpisodeSummary"](header=header, episode_id=episode_id, task="KukaReach-v0", target=target,
                                           length=length, success=success, episode_return=float(success),
                                           evaluation=False)
    return bytes(ts.serialize_cdr(msg, "dac_msgs/msg/EpisodeSummary"))


RECORDER_METADATA = {"operator": "alice", "task": "KukaReach-v0", "observation_layout": str(LAYOUT_VERSION)}


def write_episode(path: Path, episode_id: int, length: int, terminated: bool, storage: str = "mcap",
                  rng: np.random.Generator | None = None, target: int = 1, with_summary: bool = True,
                  metadata: dict | None = None):
    rng = rng or np.random.default_rng(episode_id)
    obs = rng.normal(size=(length + 1, OBS_DIM)).astype(np.float32)
    actions = rng.uniform(-1, 1, size=(length, 3)).astype(np.float32)
    writer = EpisodeBagWriter(path, storage=storage)
    for t in range(length):
        last = t == length - 1
        writer.write("/sim/transition", "dac_msgs/msg/Transition", (t + 1) * 100_000_000,
                     transition_cdr(episode_id, t, obs[t], actions[t], obs[t + 1], last and terminated,
                                    last and not terminated))
    if with_summary:
        writer.write("/sim/episode_summary", "dac_msgs/msg/EpisodeSummary", (length + 1) * 100_000_000,
                     summary_cdr(episode_id, length, terminated, target))
    writer.close(RECORDER_METADATA if metadata is None else metadata)
    return obs, actions


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_episode_round_trips_through_a_bag(tmp_path, storage):
    obs, actions = write_episode(tmp_path / "episode_000000", 0, 7, terminated=True, storage=storage)
    contents = read_bag(tmp_path / "episode_000000")
    assert contents.metadata == RECORDER_METADATA
    assert contents.topics["/sim/transition"] == ("dac_msgs/msg/Transition", 7)
    [episode] = contents.episodes
    assert episode.length == 7 and episode.success and episode.terminated and not episode.truncated
    assert episode.target == 1 and episode.task == "KukaReach-v0"
    np.testing.assert_array_equal(episode.observations, obs[:-1])
    np.testing.assert_array_equal(episode.next_observations, obs[1:])
    np.testing.assert_array_equal(episode.actions, actions)


def test_writer_is_atomic_and_never_overwrites(tmp_path):
    path = tmp_path / "episode_000000"
    writer = EpisodeBagWriter(path)
    writer.write("/sim/transition", "dac_msgs/msg/Transition", 1,
                 transition_cdr(0, 0, np.zeros(OBS_DIM), np.zeros(3), np.zeros(OBS_DIM), False, False))
    assert not path.exists() and (tmp_path / "episode_000000.partial").is_dir()
    with pytest.raises(BagError, match="already exists"):
        EpisodeBagWriter(path)
    writer.close()
    assert path.is_dir() and not (tmp_path / "episode_000000.partial").exists()
    with pytest.raises(BagError, match="already exists"):
        EpisodeBagWriter(path)


def test_discard_removes_the_partial_bag(tmp_path):
    writer = EpisodeBagWriter(tmp_path / "episode_000003")
    writer.discard()
    assert list(tmp_path.iterdir()) == []


def test_session_directory_skips_partial_and_incomplete_episodes(tmp_path):
    write_episode(tmp_path / "episode_000000", 0, 5, terminated=True)
    write_episode(tmp_path / "episode_000001", 1, 9, terminated=False)   # time limit: unsuccessful
    crashed = EpisodeBagWriter(tmp_path / "episode_000002")             # left as .partial, like a kill -9
    crashed.write("/sim/transition", "dac_msgs/msg/Transition", 1,
                  transition_cdr(2, 0, np.zeros(OBS_DIM), np.zeros(3), np.zeros(OBS_DIM), False, False))
    assert [p.name for p in find_bags([tmp_path])] == ["episode_000000", "episode_000001"]
    assert next_episode_index(tmp_path) == 3
    assert len(read_episodes([tmp_path])) == 2
    demos = load_demonstrations(tmp_path, "KukaReach-v0")
    assert len(demos) == 1 and demos[0].terminated and demos[0].observations.shape == (5, OBS_DIM)
    assert len(load_demonstrations(str(tmp_path / "episode_*"), "KukaReach-v0", only_successful=False)) == 2


def test_episode_with_missing_steps_is_incomplete(tmp_path):
    writer = EpisodeBagWriter(tmp_path / "b")
    for step in (0, 2):  # step 1 missing: e.g. recording started late or dropped messages
        writer.write("/t", "dac_msgs/msg/Transition", step + 1,
                     transition_cdr(0, step, np.zeros(OBS_DIM), np.zeros(3), np.zeros(OBS_DIM), step == 2, False))
    writer.close()
    contents = read_bag(tmp_path / "b")
    assert contents.episodes == [] and contents.incomplete_episodes == 1


def plain_rosbags_bag(path: Path) -> Path:
    """A bag written with rosbags' own Writer, holding only standard messages."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Bool = ts.types["std_msgs/msg/Bool"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/clutch", "std_msgs/msg/Bool", typestore=ts)
        for i in range(4):
            writer.write(conn, i, ts.serialize_cdr(Bool(data=bool(i % 2)), "std_msgs/msg/Bool"))
    return path


def test_tools_on_a_plain_bag_of_standard_messages(tmp_path, capsys):
    bag = plain_rosbags_bag(tmp_path / "plain")
    assert bag_cli.main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "/clutch" in out and "std_msgs/msg/Bool" in out and "4 messages" in out and "0 complete" in out
    assert bag_cli.main(["list", str(bag)]) == 0
    assert "0 episodes" in capsys.readouterr().out
    with pytest.raises(BagError, match="no complete successful KukaReach-v0 episodes"):
        load_demonstrations(bag, "KukaReach-v0")


def test_tools_on_a_recorded_session(tmp_path, capsys):
    write_episode(tmp_path / "s" / "episode_000000", 0, 5, terminated=True)
    write_episode(tmp_path / "s" / "episode_000001", 1, 8, terminated=False)
    assert bag_cli.main(["info", str(tmp_path / "s")]) == 0
    out = capsys.readouterr().out
    assert "total: 2 episodes, 1 successful (50%)" in out and "operator: alice" in out
    assert bag_cli.main(["list", str(tmp_path / "s"), "--successful"]) == 0
    out = capsys.readouterr().out
    assert "1 episodes" in out and "alice" in out
    target = tmp_path / "out" / "demos.npz"
    assert bag_cli.main(["export", str(tmp_path / "s"), "-o", str(target)]) == 0
    data = np.load(target)
    assert data["observations"].shape == (13, OBS_DIM)
    assert list(data["episode_lengths"]) == [5, 8] and list(data["episode_starts"]) == [0, 5]
    assert list(data["success"]) == [True, False]


def test_tool_errors_name_the_file(tmp_path, capsys):
    missing = tmp_path / "nowhere"
    assert bag_cli.main(["info", str(missing)]) == 1
    assert str(missing) in capsys.readouterr().err
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("not: [a, bag")
    assert bag_cli.main(["info", str(broken)]) == 1
    assert "metadata.yaml" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["", "../up", "a/b", ".hidden", "x" * 101, "sp ace"])
def test_unsafe_names_are_refused(name):
    with pytest.raises(ValueError, match="unsafe"):
        safe_name(name)


def test_safe_names_pass():
    assert safe_name("alice_2026-12-13.v1") == "alice_2026-12-13.v1"


def test_recorder_bags_of_another_observation_layout_are_refused_for_training(tmp_path):
    write_episode(tmp_path / "old" / "episode_000000", 0, 5, terminated=True,
                  metadata={"operator": "alice", "task": "KukaReach-v0"})          # before layouts had versions
    with pytest.raises(BagError, match="observation layout 1.*re-record"):
        load_demonstrations(tmp_path / "old", "KukaReach-v0")
    assert len(read_bag(tmp_path / "old" / "episode_000000").episodes) == 1       # still readable for inspection
    write_episode(tmp_path / "plain" / "episode_000000", 0, 5, terminated=True, metadata={})  # not a recorder bag
    assert len(load_demonstrations(tmp_path / "plain", "KukaReach-v0")) == 1
