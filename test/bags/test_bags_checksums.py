"""Bag checksums: stored by the writer, checked on every read, checkable by an independent MCAP reader."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from bags.bag_samples import data_file, write_episode
from dac_ros.bags import BagError, check_files, check_mcap, read_bag, read_demonstrations, read_episodes


def flip_bits(file: Path, count: int, rng: np.random.Generator) -> None:
    data = bytearray(file.read_bytes())
    for bit in rng.choice(len(data) * 8, size=count, replace=False):
        data[bit // 8] ^= 1 << (bit % 8)
    file.write_bytes(bytes(data))


def episodes_of(bag: Path) -> list:
    return [(e.topic, e.episode_id, e.observations.tobytes(), e.actions.tobytes(), e.next_observations.tobytes(),
             e.rewards.tobytes(), e.terminated, e.truncated, e.success, e.target) for e in read_bag(bag).episodes]


@pytest.fixture
def bag(tmp_path, request):
    path = tmp_path / "episode_000000"
    write_episode(path, 0, 12, terminated=True, storage=getattr(request, "param", "mcap"))
    return path


def test_mcap_stores_every_crc_and_they_match(bag):
    result = check_mcap(data_file(bag))
    assert result.problem is None and result.checksums == {"chunk", "data", "summary"}
    assert read_bag(bag).checksums == ["mcap chunk CRCs", "mcap data section CRC", "mcap summary CRC"]


@pytest.mark.parametrize("bag", ["sqlite3"], indirect=True)
def test_sqlite3_bag_carries_a_sha256_in_sha256sum_format(bag):
    import hashlib

    file = data_file(bag)
    digest, name = (file.parent / (file.name + ".sha256")).read_text().split()
    assert name == file.name and digest == hashlib.sha256(file.read_bytes()).hexdigest()
    assert read_bag(bag).checksums == ["SHA-256 digest"]


@pytest.mark.parametrize("bag", ["mcap", "sqlite3"], indirect=True)
def test_flipped_bits_are_never_read_as_data(bag, tmp_path):
    """Seeded random bit flips anywhere in the data file: every one is refused, none reads as other data."""
    original = episodes_of(bag)
    rng = np.random.default_rng(7)
    outcomes = {"refused": 0, "identical": 0, "silent": 0}
    for trial in range(30):
        for count in (1, 3, 10):
            damaged = tmp_path / "damaged" / bag.name
            shutil.rmtree(damaged.parent, ignore_errors=True)
            shutil.copytree(bag, damaged)
            flip_bits(data_file(damaged), count, rng)
            try:
                loaded = episodes_of(damaged)
            except BagError as error:
                message = str(error)
                assert "\n" not in message and str(data_file(damaged)) in message
                outcomes["refused"] += 1
                continue
            outcomes["identical" if loaded == original else "silent"] += 1
    assert outcomes["silent"] == 0, outcomes
    assert outcomes["refused"] == 90, outcomes    # the checksums cover every byte


@pytest.mark.parametrize("bag", ["mcap", "sqlite3"], indirect=True)
def test_truncated_data_file_is_refused_by_every_load_path(bag):
    file = data_file(bag)
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    for load in (lambda: read_bag(bag), lambda: read_episodes([bag]), lambda: read_demonstrations(bag, "KukaReach-v0")):
        with pytest.raises(BagError) as error:
            load()
        message = str(error.value)
        assert "\n" not in message and message.startswith(f"{file}:")
    if file.suffix == ".mcap":
        assert "cut short" in check_mcap(file).problem


def test_missing_data_file_is_refused(bag):
    data_file(bag).unlink()
    with pytest.raises(BagError, match="missing"):
        read_bag(bag)


def test_a_bag_without_checksums_still_reads(tmp_path):
    from bags.bag_samples import plain_rosbags_bag

    bag = plain_rosbags_bag(tmp_path / "plain")
    [check] = check_files(bag)
    assert check.checksums == [] and check.problem is None
    assert read_bag(bag).checksums == []


def test_the_mcap_library_reads_and_checks_our_files(bag, tmp_path):
    """An independent reader (the mcap package) decodes the same messages, as rosbag2 Jazzy lays them out."""
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader

    from dac_ros.bags import typestore

    file = data_file(bag)
    with file.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 13 and len(summary.chunk_indexes) == 1
        assert summary.chunk_indexes[0].compression == "zstd"
        channels = {c.topic: c for c in summary.channels.values()}
        transitions = channels["/sim/transition"]
        assert transitions.message_encoding == "cdr"
        assert transitions.metadata["offered_qos_profiles"].startswith("- history: keep_last")
        assert transitions.metadata["topic_type_hash"] == typestore().hash_rihs01("dac_msgs/msg/Transition")
        schema = summary.schemas[transitions.schema_id]
        assert schema.name == "dac_msgs/msg/Transition" and schema.encoding == "ros2msg"
        steps = [typestore().deserialize_cdr(message.data, "dac_msgs/msg/Transition").step
                 for _, channel, message in reader.iter_messages(topics=["/sim/transition"])]
        [metadata] = list(reader.iter_metadata())
        [metadata_index] = summary.metadata_indexes
    assert steps == list(range(12)) and metadata.name == "rosbag2"
    assert yaml.safe_load(metadata.metadata["serialized_metadata"]) == \
        yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    with file.open("rb") as stream:        # reads every record, checking chunk and data-section CRCs
        assert sum(1 for _ in StreamReader(stream, validate_crcs=True).records) > 13

    damaged = tmp_path / "damaged.mcap"
    data = bytearray(file.read_bytes())
    data[metadata_index.offset + metadata_index.length - 1] ^= 0x10      # in the rosbag2 metadata record
    damaged.write_bytes(bytes(data))
    with damaged.open("rb") as stream, pytest.raises(Exception, match="crc validation failed in DataEnd"):
        for _ in StreamReader(stream, validate_crcs=True).records:
            pass
