"""Episode bags: writing (rosbag2 Jazzy's layout and metadata), atomic completion, reading back, the dac_bag tool."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from bags.bag_samples import (OBS_DIM, RECORDER_METADATA, plain_rosbags_bag, summary_cdr, transition_cdr,
                              write_episode)
from dac_ros import bag_cli
from dac_ros.bags import (BagError, EpisodeBagWriter, TopicQos, check_files, dac_msgs_definitions, find_bags,
                          next_episode_index, read_bag, read_demonstrations, read_episodes, safe_name)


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
    demos = read_demonstrations(tmp_path, "KukaReach-v0")
    assert len(demos) == 1 and demos[0].terminated and demos[0].observations.shape == (5, OBS_DIM)
    assert len(read_demonstrations(str(tmp_path / "episode_*"), "KukaReach-v0", only_successful=False)) == 2


def test_episode_with_missing_steps_is_incomplete(tmp_path):
    writer = EpisodeBagWriter(tmp_path / "b")
    for step in (0, 2):  # step 1 missing: e.g. recording started late or dropped messages
        writer.write("/t", "dac_msgs/msg/Transition", step + 1,
                     transition_cdr(0, step, np.zeros(OBS_DIM), np.zeros(3), np.zeros(OBS_DIM), step == 2, False))
    writer.close()
    contents = read_bag(tmp_path / "b")
    assert contents.episodes == [] and contents.incomplete_episodes == 1


def test_tools_on_a_plain_bag_of_standard_messages(tmp_path, capsys):
    bag = plain_rosbags_bag(tmp_path / "plain")
    assert bag_cli.main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "/clutch" in out and "std_msgs/msg/Bool" in out and "4 messages" in out and "0 complete" in out
    assert bag_cli.main(["list", str(bag)]) == 0
    assert "0 episodes" in capsys.readouterr().out
    with pytest.raises(BagError, match="no complete successful KukaReach-v0 episodes"):
        read_demonstrations(bag, "KukaReach-v0")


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
    data = np.load(target, allow_pickle=False)
    assert data["observations"].shape == (13, OBS_DIM)
    assert list(data["lengths"]) == [5, 8] and list(data["terminated"]) == [True, False]
    assert list(data["success"]) == [True, False]
    # The demonstration-file format: dac_train --demo-source reads it back, the same steps as the bags.
    from dac_ros.bags import read_demonstrations
    from dac_ros.demo_files import load_npz_demonstrations

    back = load_npz_demonstrations(target)
    bags = read_demonstrations([tmp_path / "s"], "KukaReach-v0", only_successful=False)
    assert [(len(e), e.terminated) for e in back] == [(len(e), e.terminated) for e in bags] == [(5, True), (8, False)]
    for ours, theirs in zip(back, bags):
        np.testing.assert_array_equal(ours.observations, theirs.observations)
        np.testing.assert_array_equal(ours.actions, theirs.actions)
        np.testing.assert_array_equal(ours.next_observations, theirs.next_observations)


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
        read_demonstrations(tmp_path / "old", "KukaReach-v0")
    assert len(read_bag(tmp_path / "old" / "episode_000000").episodes) == 1       # still readable for inspection
    write_episode(tmp_path / "plain" / "episode_000000", 0, 5, terminated=True, metadata={})  # not a recorder bag
    assert len(read_demonstrations(tmp_path / "plain", "KukaReach-v0")) == 1


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_finished_bag_has_rosbag2_jazzy_layout_and_metadata(tmp_path, storage):
    bag = tmp_path / "episode_000004"
    write_episode(bag, 4, 6, terminated=True, storage=storage)
    data_name = f"episode_000004_0.{'mcap' if storage == 'mcap' else 'db3'}"
    expected_files = {"metadata.yaml", data_name} | ({data_name + ".sha256"} if storage == "sqlite3" else set())
    assert {p.name for p in bag.iterdir()} == expected_files
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["ros_distro"] == "jazzy" and info["storage_identifier"] == storage
    assert info["relative_file_paths"] == [data_name] and [f["path"] for f in info["files"]] == [data_name]
    assert info["message_count"] == 7 and info["custom_data"] == RECORDER_METADATA
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/sim/transition"]["message_count"] == 6
    [qos] = topics["/sim/transition"]["topic_metadata"]["offered_qos_profiles"]
    assert qos["reliability"] == "reliable" and qos["durability"] == "volatile" and qos["history"] == "keep_last"
    assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert topics["/sim/transition"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    # The data file holds the same bag information, as rosbag2's storage plugins store it.
    [check] = check_files(bag)
    assert check.embedded_metadata == info
    if storage == "sqlite3":
        import sqlite3

        with sqlite3.connect(bag / data_name) as db:
            assert db.execute("SELECT schema_version, ros_distro FROM schema").fetchall() == [(4, "jazzy")]


def test_offered_qos_is_stored_per_topic_and_read_back_by_rosbags(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability, QosReliability

    from dac_ros.bags import typestore

    writer = EpisodeBagWriter(tmp_path / "b")
    pose_qos = TopicQos(reliability="best_effort", depth=100)
    writer.write("/controller_pose", "std_msgs/msg/Bool", 1, b"\x00\x01\x00\x00\x01", qos=pose_qos)
    writer.write("/controller_pose", "std_msgs/msg/Bool", 2, b"\x00\x01\x00\x00\x00", qos=TopicQos())  # first wins
    writer.write("/status", "std_msgs/msg/Bool", 3, b"\x00\x01\x00\x00\x01", qos=TopicQos(durability="transient_local"))
    writer.close()
    with AnyReader([tmp_path / "b"], default_typestore=typestore()) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert qos["/controller_pose"][0].reliability == QosReliability.BEST_EFFORT and qos["/controller_pose"][0].depth == 100
    assert qos["/status"][0].durability == QosDurability.TRANSIENT_LOCAL


def test_topic_qos_from_an_rclpy_profile():
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    profile = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         deadline=Duration(seconds=1, nanoseconds=500))
    qos = TopicQos.from_profile(profile)
    assert qos == TopicQos(reliability="best_effort", durability="transient_local", depth=5,
                           deadline_ns=1_000_000_500)
    assert qos.as_metadata()["deadline"] == {"sec": 1, "nsec": 500}
    assert qos.as_metadata()["lifespan"] == {"sec": 9223372036, "nsec": 854775807}   # unset: infinite


def test_an_operator_stopped_episode_is_complete_and_truncated(tmp_path):
    def stopped(name, with_summary):
        writer = EpisodeBagWriter(tmp_path / name)
        for step in range(3):   # no step ends the episode: the operator stopped it
            writer.write("/sim/transition", "dac_msgs/msg/Transition", step + 1,
                         transition_cdr(0, step, np.zeros(OBS_DIM), np.zeros(3), np.zeros(OBS_DIM), False, False))
        if with_summary:
            writer.write("/sim/episode_summary", "dac_msgs/msg/EpisodeSummary", 9, summary_cdr(0, 3, False, 2))
        writer.close()
        return read_bag(tmp_path / name)

    [episode] = stopped("with", True).episodes
    assert episode.truncated and not episode.terminated and not episode.success and episode.target == 2
    assert stopped("without", False).incomplete_episodes == 1


def test_interfaces_come_from_the_installed_package_only(monkeypatch, tmp_path):
    from ament_index_python import packages

    assert set(dac_msgs_definitions()) >= {"dac_msgs/msg/Transition", "dac_msgs/msg/EpisodeSummary"}

    def not_installed(name):
        raise packages.PackageNotFoundError(name)

    monkeypatch.setattr(packages, "get_package_share_directory", not_installed)
    with pytest.raises(BagError, match="dac_msgs is not installed") as error:
        dac_msgs_definitions()      # the source tree next to dac_ros is not a fallback
    assert "\n" not in str(error.value)
    monkeypatch.setattr(packages, "get_package_share_directory", lambda name: str(tmp_path))
    with pytest.raises(BagError, match="no .msg files"):
        dac_msgs_definitions()
