"""``dac_bag verify`` / :func:`verify_bag` on good and bad bags, and unfinished (.partial) bags: listed, cleaned."""
from __future__ import annotations

import numpy as np
import pytest

from bags.bag_samples import (OBS_DIM, data_file, plain_rosbags_bag, recorder_metadata, summary_cdr, transition_cdr,
                              write_episode)
from dac_ros import bag_cli
from dac_ros.bags import EpisodeBagWriter, find_bags, remove_partial_bags, scan_paths, verify_bag


def good(path, storage="mcap"):
    write_episode(path, 3, 6, terminated=True, storage=storage, metadata=recorder_metadata(3, 6, True))
    return path


def verify(capsys, *paths) -> tuple[int, str]:
    code = bag_cli.main(["verify", *map(str, paths)])
    return code, capsys.readouterr().out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_good_recorder_bag_verifies(tmp_path, capsys, storage):
    bag = good(tmp_path / "s" / "episode_000000", storage)
    assert verify_bag(bag) == []
    code, out = verify(capsys, tmp_path / "s")
    assert code == 0 and f"OK   {bag}" in out and "verified 1 bags: 1 OK, 0 with problems" in out


BAD_BAGS = {
    # name: (write_episode arguments, a phrase the problem must contain)
    "gap": (dict(steps=[0, 1, 2, 4, 5, 6]), "step 3 missing"),
    "repeat": (dict(steps=[0, 1, 2, 2, 3, 4]), "step 2 recorded more than once"),
    "late_start": (dict(steps=[1, 2, 3, 4, 5, 6]), "starts at step 1"),
    "nan": (dict(nan_at=2), "non-finite observation (NaN or infinity) at step 2"),
    "length": (dict(metadata=recorder_metadata(3, 7, True)), "metadata says length=7, the bag's episode has 6"),
    "success": (dict(metadata=recorder_metadata(3, 6, False)), "metadata says success=False"),
    "target": (dict(metadata=recorder_metadata(3, 6, True, target=2)), "metadata says target=2"),
    "episode_id": (dict(metadata=recorder_metadata(9, 6, True)), "metadata says episode_id=9"),
    "summary": (dict(summary_length=8), "its EpisodeSummary says 8 steps, the bag holds 6"),
}


@pytest.mark.parametrize("kind", sorted(BAD_BAGS))
def test_each_kind_of_bad_bag_is_reported(tmp_path, capsys, kind):
    arguments, phrase = BAD_BAGS[kind]
    arguments = {"metadata": recorder_metadata(3, 6, True), **arguments}
    write_episode(tmp_path / "s" / "episode_000001", 3, 6, terminated=True, **arguments)
    good(tmp_path / "s" / "episode_000000")
    problems = verify_bag(tmp_path / "s" / "episode_000001")
    assert any(phrase in p for p in problems), problems
    code, out = verify(capsys, tmp_path / "s")
    assert code == 1
    [line] = [l for l in out.splitlines() if "episode_000001" in l]
    assert line.startswith("BAD ") and phrase in line
    assert "verified 2 bags: 1 OK, 1 with problems" in out


def test_a_flipped_bit_fails_verify(tmp_path, capsys):
    bag = good(tmp_path / "episode_000000")
    file = data_file(bag)
    data = bytearray(file.read_bytes())
    data[200] ^= 0x04
    file.write_bytes(bytes(data))
    [problem] = verify_bag(bag)
    assert problem.startswith(f"{file.name}: ") and "CRC" in problem
    assert verify(capsys, bag)[0] == 1


def test_metadata_yaml_edited_against_the_data_files_copy(tmp_path):
    bag = good(tmp_path / "episode_000000")
    text = (bag / "metadata.yaml").read_text()
    (bag / "metadata.yaml").write_text(text.replace("operator: alice", "operator: mallory"))
    assert any("custom_data differs from the copy inside" in p for p in verify_bag(bag))


def test_a_recorder_bag_holds_exactly_one_episode(tmp_path):
    writer = EpisodeBagWriter(tmp_path / "two")
    for episode_id in (0, 1):
        for step in range(2):
            writer.write("/sim/transition", "dac_msgs/msg/Transition", 10 * episode_id + step + 1,
                         transition_cdr(episode_id, step, np.zeros(OBS_DIM), np.zeros(3), np.zeros(OBS_DIM),
                                        step == 1, False))
    writer.close(recorder_metadata(0, 2, True))
    assert any("holds one episode; this one holds 2" in p for p in verify_bag(tmp_path / "two"))


def test_a_ros2_bag_record_bag_may_be_cut_at_both_ends(tmp_path):
    """No recorder metadata: the first episode may start late and the last stay open; gaps still count."""
    def bag(name, episodes):
        writer = EpisodeBagWriter(tmp_path / name)
        stamp = 0
        for episode_id, steps, ended in episodes:
            for step in steps:
                stamp += 1
                writer.write("/sim/transition", "dac_msgs/msg/Transition", stamp,
                             transition_cdr(episode_id, step, np.zeros(OBS_DIM), np.zeros(3), np.zeros(OBS_DIM),
                                            ended and step == steps[-1], False))
        writer.write("/sim/episode_summary", "dac_msgs/msg/EpisodeSummary", stamp + 1,
                     summary_cdr(1, 3, True, 0))
        writer.close()
        return verify_bag(tmp_path / name)

    assert bag("cut", [(0, [5, 6, 7], True), (1, [0, 1, 2], True), (2, [0, 1], False)]) == []
    problems = bag("gappy", [(0, [5, 6, 7], True), (1, [0, 2], True), (2, [0, 1], False)])
    assert any("episode 1 on /sim/transition: step 1 missing" in p for p in problems), problems


def test_a_bag_without_checksums_fails_verify(tmp_path, capsys):
    bag = plain_rosbags_bag(tmp_path / "plain")
    [problem] = verify_bag(bag)
    assert "no checksum stored" in problem
    assert verify(capsys, bag)[0] == 1


def test_unreadable_metadata_is_a_problem_not_a_crash(tmp_path, capsys):
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "metadata.yaml").write_text("not: [a, bag")
    [problem] = verify_bag(tmp_path / "broken")
    assert "metadata.yaml" in problem
    assert verify(capsys, tmp_path / "broken")[0] == 1


def crashed_partial(session):
    """A .partial bag as a kill -9 leaves it: its writer gone, never closed."""
    writer = EpisodeBagWriter(session / "episode_000001")
    writer.write("/sim/transition", "dac_msgs/msg/Transition", 1,
                 transition_cdr(1, 0, np.zeros(OBS_DIM), np.zeros(3), np.zeros(OBS_DIM), False, False))
    writer._release()          # what the end of the writer's process does to its lock
    return writer.partial_path


def test_partial_bags_are_reported_and_cleaned(tmp_path, capsys):
    session = tmp_path / "s"
    good(session / "episode_000000")
    partial = crashed_partial(session)
    busy = EpisodeBagWriter(session / "episode_000002")           # being recorded right now

    assert scan_paths([session]) == ([session / "episode_000000"], [partial, busy.partial_path])
    assert find_bags([session]) == [session / "episode_000000"]
    for command in ("info", "list"):
        assert bag_cli.main([command, str(session)]) == 0
        out = capsys.readouterr().out
        assert f"unfinished: {partial} (left by a crash" in out and f"{busy.partial_path} (being written now)" in out
    code, out = verify(capsys, session)
    assert code == 1 and f"BAD  {partial}: unfinished" in out and f"BUSY {busy.partial_path}" in out
    assert "1 unfinished bags left by a crash; 1 being written" in out

    assert bag_cli.main(["clean", "--dry-run", str(session)]) == 0
    assert f"would remove {partial}" in capsys.readouterr().out and partial.exists()
    assert bag_cli.main(["clean", str(session)]) == 0
    out = capsys.readouterr().out
    assert f"removed {partial}" in out and f"kept {busy.partial_path} (being written now)" in out
    assert not partial.exists() and busy.partial_path.exists()
    assert verify(capsys, session)[0] == 0                       # only the bag being written is left
    busy.close()
    assert remove_partial_bags([]) == ([], [])
    assert verify(capsys, session)[0] == 0


def test_a_session_holding_only_a_crashed_partial(tmp_path, capsys):
    partial = crashed_partial(tmp_path / "s")
    code, out = verify(capsys, tmp_path / "s")
    assert code == 1 and "verified 0 bags" in out
    assert bag_cli.main(["clean", str(partial)]) == 0 and not partial.exists()
    assert bag_cli.main(["verify", str(tmp_path / "s")]) == 1      # nothing left at all: no bag there
    assert "no rosbag2 bag there" in capsys.readouterr().err
