"""dac_ros.mcap_file: the MCAP writer stores every CRC; the checker finds damage anywhere in the file."""
from __future__ import annotations

import struct
import zlib

import pytest

from dac_ros.mcap_file import MAGIC, McapWriter, check_mcap


def write(path, messages=40, chunk_size=300, finish=True):
    with path.open("wb") as stream:
        writer = McapWriter(stream, profile="ros2", library="test", chunk_size=chunk_size)
        schema = writer.add_schema("std_msgs/msg/Bool", "ros2msg", b"bool data")
        channels = [writer.add_channel(topic, schema, "cdr", {"offered_qos_profiles": ""}) for topic in ("/a", "/b")]
        for i in range(messages):
            # Out of time order on purpose: readers must still see every message, sorted.
            writer.write(channels[i % 2], 1000 + (i * 7) % messages, bytes([0, 1, 0, 0, i % 2]))
        writer.add_metadata("rosbag2", {"serialized_metadata": "version: 9"})
        if finish:
            writer.finish()
    return path


def test_every_crc_is_stored_and_matches(tmp_path):
    file = write(tmp_path / "a.mcap")
    data = file.read_bytes()
    result = check_mcap(file)
    assert result.problem is None and result.checksums == {"chunk", "data", "summary"}
    assert result.metadata == {"rosbag2": {"serialized_metadata": "version: 9"}}
    # The footer's CRC, by hand: from the summary's start through the footer's summary_offset_start.
    summary_start, summary_offset_start, summary_crc = struct.unpack_from("<QQI", data, len(data) - 8 - 20)
    assert summary_crc == zlib.crc32(data[summary_start:len(data) - 8 - 4])
    assert data.startswith(MAGIC) and data.endswith(MAGIC)


def test_the_mcap_library_reads_every_message_in_time_order(tmp_path):
    mcap_reader = pytest.importorskip("mcap.reader")
    file = write(tmp_path / "a.mcap")
    with file.open("rb") as stream:
        reader = mcap_reader.make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        times = [message.log_time for _, _, message in reader.iter_messages(log_time_order=True)]
    assert len(summary.chunk_indexes) > 3                      # several chunks at this chunk size
    assert summary.statistics.message_count == 40 and summary.statistics.channel_message_counts == {1: 20, 2: 20}
    assert times == sorted(1000 + (i * 7) % 40 for i in range(40))


def test_damage_anywhere_is_found(tmp_path):
    file = write(tmp_path / "a.mcap", messages=6, chunk_size=60)      # small, still several chunks
    original = file.read_bytes()
    damaged = tmp_path / "b.mcap"
    for offset in range(len(original)):       # one flipped bit at every byte of the file
        data = bytearray(original)
        data[offset] ^= 0x01 << (offset % 8)
        damaged.write_bytes(bytes(data))
        assert check_mcap(damaged).problem is not None, f"a flip at byte {offset} of {len(original)} went unseen"


def test_an_unfinished_or_cut_file_is_named_as_such(tmp_path):
    unfinished = write(tmp_path / "a.mcap", finish=False)
    assert "never closed" in check_mcap(unfinished).problem
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(write(tmp_path / "b.mcap").read_bytes()[:20])
    assert "cut short" in check_mcap(cut).problem
    assert "cannot be read" in check_mcap(tmp_path / "missing.mcap").problem


def test_files_without_crcs_pass_unchecked(tmp_path):
    """A stored CRC of 0 means 'not stored' (the format's rule), as in files from writers without CRCs."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection("/x", "std_msgs/msg/Bool", typestore=ts)
        writer.write(connection, 1, ts.serialize_cdr(ts.types["std_msgs/msg/Bool"](data=True), "std_msgs/msg/Bool"))
    result = check_mcap(tmp_path / "bag" / "bag.mcap")
    assert result.problem is None and result.checksums == set()
