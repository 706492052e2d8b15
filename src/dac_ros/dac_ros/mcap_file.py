"""MCAP files with every checksum the format has, and a checker for them (no ROS, no rosbags).

The MCAP format (https://mcap.dev/spec) has three CRC-32 fields, each optional
(0 = not stored):

* each Chunk's ``uncompressed_crc``: the records inside the chunk;
* the DataEnd record's ``data_section_crc``: every byte from the start of the
  file (leading magic included) up to the DataEnd record;
* the Footer's ``summary_crc``: the summary section and the footer's own
  fields before it.

:class:`McapWriter` stores all three, so that any MCAP reader (the ``mcap``
Python library, Foxglove, ``mcap doctor``) can check a file, and together they
cover every byte except the DataEnd and Footer records' CRC fields and the
closing magic, which :func:`check_mcap` checks by value. Chunks are written
uncompressed, in the layout rosbag2's mcap storage uses: schemas and channels
first seen inside a chunk, a MessageIndex per channel after each chunk, and a
summary (schemas, channels, chunk indexes, metadata index, statistics) with
summary offsets.
"""
from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

MAGIC = b"\x89MCAP0\r\n"
# Record opcodes.
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX = range(0x01, 0x09)
STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END = range(0x0B, 0x10)
FOOTER_SIZE = 1 + 8 + 20         # opcode, length, summary_start, summary_offset_start, summary_crc
DATA_END_SIZE = 1 + 8 + 4
CRC_BLOCK = 1 << 24              # bytes read at a time while checking a whole-file CRC


def _string(text: str) -> bytes:
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def _bytes(data: bytes) -> bytes:
    return struct.pack("<I", len(data)) + data


def _map(values: dict[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in values.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


class McapWriter:
    """Writes an MCAP file to an open binary stream; :meth:`finish` completes it.

    Usage: ``add_schema`` and ``add_channel`` once per type and topic, then
    ``write`` messages (any time order), ``add_metadata`` whenever, ``finish``.
    """

    def __init__(self, stream: BinaryIO, profile: str, library: str, chunk_size: int = 1 << 20):
        self._out = stream
        self._chunk_size = chunk_size
        self._position = 0
        self._crc = 0                                   # running CRC of the data section
        self._schemas: list[bytes] = []                 # record bodies, repeated in the summary
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata: list[tuple[str, dict[str, str]]] = []
        self._counts: dict[int, int] = {}
        self._start_time, self._end_time = 2**64 - 1, 0
        self._new_chunk()
        self._emit(MAGIC + _record(HEADER, _string(profile) + _string(library)))

    def _emit(self, data: bytes) -> None:
        self._out.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._position += len(data)

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._chunk_start_time, self._chunk_end_time = 2**64 - 1, 0
        self._chunk_messages: dict[int, list[tuple[int, int]]] = defaultdict(list)

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema (e.g. ``dac_msgs/msg/Transition``, ``ros2msg``, its text); returns its id."""
        schema_id = len(self._schemas) + 1
        body = struct.pack("<H", schema_id) + _string(name) + _string(encoding) + _bytes(data)
        self._schemas.append(body)
        self._chunk += _record(SCHEMA, body)
        return schema_id

    def add_channel(self, topic: str, schema_id: int, message_encoding: str, metadata: dict[str, str]) -> int:
        """Register a channel (a topic) of schema ``schema_id``; returns its id."""
        channel_id = len(self._channels) + 1
        body = (struct.pack("<HH", channel_id, schema_id) + _string(topic) + _string(message_encoding)
                + _map(metadata))
        self._channels.append(body)
        self._counts[channel_id] = 0
        self._chunk += _record(CHANNEL, body)
        return channel_id

    def write(self, channel_id: int, log_time: int, data: bytes) -> None:
        """Append one message on ``channel_id``, stamped ``log_time`` (ns) for both log and publish time."""
        if channel_id not in self._counts:
            raise ValueError(f"unknown MCAP channel id {channel_id}")
        self._chunk_messages[channel_id].append((log_time, len(self._chunk)))
        self._chunk += _record(MESSAGE, struct.pack("<HIQQ", channel_id, self._counts[channel_id] & 0xFFFFFFFF,
                                                    log_time, log_time) + data)
        self._counts[channel_id] += 1
        self._chunk_start_time = min(self._chunk_start_time, log_time)
        self._chunk_end_time = max(self._chunk_end_time, log_time)
        if len(self._chunk) >= self._chunk_size:
            self._close_chunk()

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """A Metadata record (e.g. rosbag2's ``serialized_metadata``), written when the file is finished."""
        self._metadata.append((name, dict(values)))

    def _close_chunk(self) -> None:
        if not self._chunk:
            return
        records = bytes(self._chunk)
        start, end = (self._chunk_start_time, self._chunk_end_time) if self._chunk_messages else (0, 0)
        chunk_offset = self._position
        self._emit(_record(CHUNK, struct.pack("<QQQI", start, end, len(records), zlib.crc32(records))
                           + _string("") + struct.pack("<Q", len(records)) + records))
        chunk_length = self._position - chunk_offset
        index_offsets = b""
        for channel_id, entries in sorted(self._chunk_messages.items()):
            index_offsets += struct.pack("<HQ", channel_id, self._position)
            pairs = b"".join(struct.pack("<QQ", t, offset) for t, offset in sorted(entries))
            self._emit(_record(MESSAGE_INDEX, struct.pack("<HI", channel_id, len(pairs)) + pairs))
        self._chunk_indexes.append(
            struct.pack("<QQQQ", start, end, chunk_offset, chunk_length) + _bytes(index_offsets)
            + struct.pack("<Q", self._position - chunk_offset - chunk_length) + _string("")
            + struct.pack("<QQ", len(records), len(records)))
        self._start_time, self._end_time = min(self._start_time, start), max(self._end_time, end)
        self._new_chunk()

    def finish(self) -> None:
        """Write the last chunk, the metadata, DataEnd, the summary and the footer. The stream stays open."""
        self._close_chunk()
        metadata_indexes = []
        for name, values in self._metadata:
            offset = self._position
            self._emit(_record(METADATA, _string(name) + _map(values)))
            metadata_indexes.append(struct.pack("<QQ", offset, self._position - offset) + _string(name))
        self._emit(_record(DATA_END, struct.pack("<I", self._crc)))

        summary_start = self._position
        total = sum(self._counts.values())
        channel_counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(self._counts.items()))
        statistics = (struct.pack("<QHIIII", total, len(self._schemas), len(self._channels), 0,
                                  len(self._metadata), len(self._chunk_indexes))
                      + struct.pack("<QQ", self._start_time if total else 0, self._end_time)
                      + _bytes(channel_counts))
        summary, offsets = b"", b""
        for opcode, bodies in ((SCHEMA, self._schemas), (CHANNEL, self._channels),
                               (CHUNK_INDEX, self._chunk_indexes), (METADATA_INDEX, metadata_indexes),
                               (STATISTICS, [statistics])):
            if bodies:
                group = b"".join(_record(opcode, body) for body in bodies)
                offsets += _record(SUMMARY_OFFSET, struct.pack("<BQQ", opcode, summary_start + len(summary),
                                                               len(group)))
                summary += group
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer = struct.pack("<BQQQ", FOOTER, 20, summary_start, summary_offset_start)
        self._emit(summary + footer + struct.pack("<I", zlib.crc32(footer, zlib.crc32(summary))) + MAGIC)


# --------------------------------------------------------------------------- checking


@dataclass
class McapCheck:
    """What :func:`check_mcap` found.

    ``checksums`` names the CRCs the file stores: ``chunk`` (every chunk has
    one), ``data`` (data section), ``summary``; ``metadata`` holds its
    Metadata records by name; ``problem`` is None for a sound file, else one
    line saying what is wrong and where.
    """

    checksums: set[str] = field(default_factory=set)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    problem: str | None = None


class _Damage(Exception):
    """Damage found while checking, in words that follow the file's name and a colon."""


def _decompress(data: bytes, compression: str) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        try:
            from compression import zstd  # Python 3.14
        except ImportError:
            from backports import zstd
        return zstd.decompress(data)
    if compression == "lz4":
        from lz4.frame import decompress

        return decompress(data)
    raise ValueError(f"unsupported chunk compression {compression!r}")


def _read_map(data: bytes, offset: int, end: int) -> dict[str, str]:
    (size,) = struct.unpack_from("<I", data, offset)
    offset, stop = offset + 4, offset + 4 + size
    if stop > end:
        raise ValueError("map runs past its record")
    values = {}
    while offset < stop:
        key, offset = _read_string(data, offset, stop)
        values[key], offset = _read_string(data, offset, stop)
    return values


def _read_string(data: bytes, offset: int, end: int) -> tuple[str, int]:
    (size,) = struct.unpack_from("<I", data, offset)
    if offset + 4 + size > end:
        raise ValueError("string runs past its record")
    return bytes(data[offset + 4:offset + 4 + size]).decode(), offset + 4 + size


def _crc_of(stream: BinaryIO, start: int, stop: int) -> int:
    stream.seek(start)
    crc, left = 0, stop - start
    while left > 0:
        block = stream.read(min(CRC_BLOCK, left))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def _check_chunk(body: bytes, where: str) -> bool:
    """Check one chunk record's body against its CRC; returns whether it has one."""
    _, _, uncompressed_size, crc = struct.unpack_from("<QQQI", body, 0)
    compression, offset = _read_string(body, 28, len(body))
    (compressed_size,) = struct.unpack_from("<Q", body, offset)
    if offset + 8 + compressed_size != len(body):
        raise _Damage(f"chunk {where}: its sizes disagree")
    if crc == 0:
        return False
    try:
        records = _decompress(body[offset + 8:], compression)
    except Exception as error:  # noqa: BLE001 - any decompression failure is corruption
        raise _Damage(f"chunk {where} does not decompress ({error})") from None
    if len(records) != uncompressed_size or zlib.crc32(records) != crc:
        raise _Damage(f"chunk {where} fails its CRC check")
    return True


def check_mcap(path: Path | str) -> McapCheck:
    """Check every CRC an MCAP file stores, and its structure (magics, record bounds, footer).

    Never raises for a damaged file: the damage is in ``problem``. A stored CRC
    of 0 means "not stored" (as the format says) and is not checked.
    """
    result = McapCheck()
    try:
        with open(path, "rb") as stream:
            _check(stream, Path(path).stat().st_size, result)
    except OSError as error:
        result.problem = f"cannot be read ({error.strerror or error})"
    except _Damage as error:
        result.problem = str(error)
    except (ValueError, struct.error) as error:     # a field pointing outside its record, bad UTF-8
        result.problem = f"malformed record ({error})"
    return result


def _check(stream: BinaryIO, size: int, result: McapCheck) -> None:
    if size < 2 * len(MAGIC) + FOOTER_SIZE or stream.read(len(MAGIC)) != MAGIC:
        raise _Damage("not an MCAP file, or cut short (no MCAP magic at its start)")
    footer_offset = size - len(MAGIC) - FOOTER_SIZE
    stream.seek(footer_offset)
    tail = stream.read(FOOTER_SIZE + len(MAGIC))
    if tail[FOOTER_SIZE:] != MAGIC:
        raise _Damage("cut short, or never closed (no MCAP magic at its end)")
    opcode, length, summary_start, summary_offset_start, summary_crc = struct.unpack_from("<BQQQI", tail, 0)
    if opcode != FOOTER or length != 20 or summary_start > footer_offset or summary_offset_start > footer_offset:
        raise _Damage(f"damaged footer at byte {footer_offset}")
    data_limit = summary_start or footer_offset

    position, chunks, chunks_with_crc, data_end = len(MAGIC), 0, 0, None
    while position < data_limit:
        stream.seek(position)
        head = stream.read(9)
        if len(head) < 9:
            raise _Damage(f"record cut short at byte {position}")
        opcode, length = struct.unpack("<BQ", head)
        end = position + 9 + length
        if end > data_limit:
            raise _Damage(f"record at byte {position} runs past the data section (cut short or corrupted)")
        if opcode == CHUNK:
            chunks += 1
            chunks_with_crc += _check_chunk(stream.read(length), f"at byte {position}")
        elif opcode == METADATA:
            body = stream.read(length)
            name, offset = _read_string(body, 0, len(body))
            result.metadata[name] = _read_map(body, offset, len(body))
        elif opcode == DATA_END:
            if length != 4:
                raise _Damage(f"damaged DataEnd record at byte {position}")
            data_end = position
            (data_crc,) = struct.unpack("<I", stream.read(4))
            position = end
            break
        position = end
    if data_end is None or position != data_limit:
        raise _Damage("damaged data section (its DataEnd record is not where the footer says)")
    if chunks and chunks == chunks_with_crc:
        result.checksums.add("chunk")
    if data_crc:
        result.checksums.add("data")
        if _crc_of(stream, 0, data_end) != data_crc:
            raise _Damage("data section fails its CRC check")
    if summary_crc:
        result.checksums.add("summary")
        if _crc_of(stream, data_limit, footer_offset + FOOTER_SIZE - 4) != summary_crc:
            raise _Damage("summary section fails its CRC check")
