"""dac_ros.bags.mcap_check: the mcap library's CRC validation plus the checks it lacks find damage anywhere."""
from __future__ import annotations

import pytest
from mcap.writer import CompressionType, Writer

from dac_ros.bags import check_mcap


def write(path, messages=40, chunk_size=300, finish=True, crcs=True):
    """An MCAP file as EpisodeBagWriter's storage writes them (zstd chunks, every CRC), several chunks long."""
    with path.open("wb") as stream:
        writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_crcs=crcs,
                        enable_data_crcs=crcs)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/Bool", "ros2msg", b"bool data")
        channels = [writer.register_channel(topic, "cdr", schema, {"offered_qos_profiles": ""})
                    for topic in ("/a", "/b")]
        for i in range(messages):
            writer.add_message(channels[i % 2], log_time=1000 + i, data=bytes([0, 1, 0, 0, i % 2]),
                               publish_time=1000 + i)
        writer.add_metadata("rosbag2", {"serialized_metadata": "version: 9"})
        if finish:
            writer.finish()
        else:
            writer.flush()
    return path


def flip(source, target, offset, bit=0x01):
    data = bytearray(source.read_bytes())
    data[offset] ^= bit
    target.write_bytes(bytes(data))
    return target


def test_every_crc_is_stored_and_matches(tmp_path):
    result = check_mcap(write(tmp_path / "a.mcap"))
    assert result.problem is None and result.checksums == {"chunk", "data", "summary"}
    assert result.metadata == {"rosbag2": {"serialized_metadata": "version: 9"}}


def test_damage_anywhere_is_found(tmp_path):
    """One flipped bit at every byte of the file, including those no CRC covers (the closing magic, say)."""
    original = write(tmp_path / "a.mcap", messages=6, chunk_size=60)        # small, still several chunks
    damaged = tmp_path / "b.mcap"
    size = original.stat().st_size
    for offset in range(size):
        problem = check_mcap(flip(original, damaged, offset, 0x01 << (offset % 8))).problem
        assert problem is not None and "\n" not in problem, f"a flip at byte {offset} of {size} went unseen"


def test_each_crc_is_checked_where_it_applies(tmp_path):
    """A flip in a chunk, in the rosbag2 metadata record (data section) and in the summary, each named."""
    from mcap.reader import make_reader

    original = write(tmp_path / "a.mcap")
    with original.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    chunk = summary.chunk_indexes[1]
    [metadata] = summary.metadata_indexes
    footer_summary_start = original.stat().st_size - 8 - 29 + 9
    start = int.from_bytes(original.read_bytes()[footer_summary_start:footer_summary_start + 8], "little")
    cases = {
        # The chunk's last byte is its zstd frame's checksum or data: the CRC of what it decompresses to, or
        # the decompression itself, fails.
        chunk.chunk_start_offset + chunk.chunk_length - 1: "chunk 2 ",
        metadata.offset + metadata.length - 1: "data section fails its CRC check",
        start + 20: "summary section fails its CRC check",
    }
    for offset, phrase in cases.items():
        problem = check_mcap(flip(original, tmp_path / "b.mcap", offset)).problem
        assert problem is not None and phrase in problem, (offset, problem)


def test_an_unfinished_or_cut_file_is_named_as_such(tmp_path):
    assert "never closed" in check_mcap(write(tmp_path / "a.mcap", finish=False)).problem
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(write(tmp_path / "b.mcap").read_bytes()[:-100])
    assert "cut short" in check_mcap(cut).problem
    cut.write_bytes(cut.read_bytes()[:20])
    assert "cut short" in check_mcap(cut).problem
    assert "cannot be read" in check_mcap(tmp_path / "missing.mcap").problem


def test_files_without_crcs_pass_unchecked(tmp_path):
    """A stored CRC of 0 means 'not stored' (the format's rule), as in files from rosbags' writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer as BagWriter
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    with BagWriter(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection("/x", "std_msgs/msg/Bool", typestore=ts)
        writer.write(connection, 1, ts.serialize_cdr(ts.types["std_msgs/msg/Bool"](data=True), "std_msgs/msg/Bool"))
    result = check_mcap(tmp_path / "bag" / "bag.mcap")
    assert result.problem is None and result.checksums == set()
    result = check_mcap(write(tmp_path / "a.mcap", crcs=False))
    assert result.problem is None and result.checksums == set()


@pytest.mark.parametrize("tail", [b"\x00", b"\x89MCAP0\r\n"])
def test_bytes_after_the_closing_magic_are_damage(tmp_path, tail):
    file = write(tmp_path / "a.mcap")
    file.write_bytes(file.read_bytes() + tail)
    assert check_mcap(file).problem is not None
