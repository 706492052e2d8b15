"""Checking an MCAP file against the CRCs it stores, with the ``mcap`` library's own validation.

The MCAP format (https://mcap.dev/spec) has three CRC-32 fields, each optional
(0 = not stored): each Chunk's ``uncompressed_crc`` (the records inside it),
the DataEnd record's ``data_section_crc`` (every byte from the file's start up
to the DataEnd record) and the Footer's ``summary_crc`` (the summary section
and the footer's fields before it). The ``mcap`` library's stream reader checks
the first two; it does not check the summary CRC, so :func:`check_mcap` does,
and it also checks by value what no CRC covers: the closing magic, that nothing
follows it, and that the DataEnd record is where the footer says the data
section ends. Together that covers every byte of a file with all three CRCs.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from mcap.exceptions import EndOfFile, InvalidMagic, RecordLengthLimitExceeded
from mcap.records import Chunk, DataEnd, Footer, Metadata
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

MAGIC = b"\x89MCAP0\r\n"
FOOTER_SIZE = 1 + 8 + 8 + 8 + 4       # opcode, length, summary_start, summary_offset_start, summary_crc
DATA_END = struct.pack("<BQ", 0x0F, 4)  # the DataEnd record's opcode and length; its CRC follows
CRC_BLOCK = 1 << 24                   # bytes read at a time for the summary CRC


@dataclass
class McapCheck:
    """What :func:`check_mcap` found.

    ``checksums`` names the CRCs the file stores: ``chunk`` (every chunk has
    one), ``data`` (data section), ``summary``; ``metadata`` holds its Metadata
    records by name; ``problem`` is None for a sound file, else one line saying
    what is wrong.
    """

    checksums: set[str] = field(default_factory=set)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    problem: str | None = None


class _Damage(Exception):
    """Damage found while checking, in words that follow the file's name and a colon."""


def check_mcap(path: Path | str) -> McapCheck:
    """Check every CRC an MCAP file stores, and its structure.

    Never raises for a damaged file: the damage is in ``problem``. A stored CRC
    of 0 means "not stored" (as the format says) and is not checked.
    """
    result = McapCheck()
    try:
        size = Path(path).stat().st_size
        with open(path, "rb") as stream:
            footer = _check_ends(stream, size)
            _check_records(stream, size, footer, result)
    except OSError as error:
        result.problem = f"cannot be read ({error.strerror or error})"
    except _Damage as error:
        result.problem = str(error)
    return result


def _check_ends(stream: BinaryIO, size: int) -> Footer:
    """The footer, after checking the magic at both ends (the clearest word for a cut or unfinished file)."""
    if size < 2 * len(MAGIC) + FOOTER_SIZE or stream.read(len(MAGIC)) != MAGIC:
        raise _Damage("not an MCAP file, or cut short (no MCAP magic at its start)")
    stream.seek(size - len(MAGIC))
    if stream.read() != MAGIC:
        raise _Damage("cut short, or never closed (no MCAP magic at its end)")
    footer_offset = size - len(MAGIC) - FOOTER_SIZE
    stream.seek(footer_offset)
    opcode, length, summary_start, summary_offset_start, summary_crc = struct.unpack("<BQQQI", stream.read(FOOTER_SIZE))
    if opcode != 0x02 or length != FOOTER_SIZE - 9 or summary_start > footer_offset \
            or summary_offset_start > footer_offset:
        raise _Damage(f"damaged footer at byte {footer_offset}")
    stream.seek(0)
    return Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=summary_crc)


def _check_records(stream: BinaryIO, size: int, footer: Footer, result: McapCheck) -> None:
    """Read every record with the mcap library, validating chunk and data-section CRCs; then the summary CRC."""
    chunks = chunks_with_crc = 0
    data_ends: list[int] = []
    reader = StreamReader(stream, emit_chunks=True, validate_crcs=True, record_size_limit=size)
    try:
        for record in reader.records:
            if isinstance(record, Chunk):
                chunks += 1
                chunks_with_crc += record.uncompressed_crc != 0
                _check_chunk(record, chunks)
            elif isinstance(record, Metadata):
                result.metadata[record.name] = dict(record.metadata)
            elif isinstance(record, DataEnd):
                data_ends.append(record.data_section_crc)
            elif isinstance(record, Footer) and record != footer:
                raise _Damage("damaged: its footer is not at its end")
    except CRCValidationError:
        raise _Damage("data section fails its CRC check") from None
    except InvalidMagic:
        raise _Damage("damaged (no MCAP magic after its footer)") from None
    except EndOfFile:
        raise _Damage("cut short or damaged (a record runs past the end of the file)") from None
    except RecordLengthLimitExceeded:
        raise _Damage("damaged (a record is longer than the file)") from None
    except _Damage:
        raise
    except Exception as error:  # noqa: BLE001 - any record that does not parse is damage
        raise _Damage(f"malformed record ({type(error).__name__}: {error})") from None
    if stream.tell() != size:
        raise _Damage("damaged (bytes follow its footer)")
    data_end = (footer.summary_start or size - len(MAGIC) - FOOTER_SIZE) - len(DATA_END) - 4
    stream.seek(max(data_end, 0))
    if len(data_ends) != 1 or data_end < len(MAGIC) or stream.read(len(DATA_END)) != DATA_END:
        raise _Damage("damaged data section (its DataEnd record is not where the footer says)")
    if chunks and chunks == chunks_with_crc:
        result.checksums.add("chunk")
    if data_ends[0]:
        result.checksums.add("data")            # the stream reader compared it with the bytes it read
    if footer.summary_crc:
        result.checksums.add("summary")
        if _summary_crc(stream, footer, size) != footer.summary_crc:
            raise _Damage("summary section fails its CRC check")


def _check_chunk(chunk: Chunk, number: int) -> None:
    """Decompress a chunk and check its CRC, with the mcap library's own chunk reader."""
    try:
        breakup_chunk(chunk, validate_crc=True)
    except CRCValidationError:
        raise _Damage(f"chunk {number} fails its CRC check") from None
    except Exception as error:  # noqa: BLE001 - zstd, lz4 and record errors alike mean a damaged chunk
        raise _Damage(f"chunk {number} is damaged: it does not decompress or parse "
                      f"({type(error).__name__}: {error})") from None


def _summary_crc(stream: BinaryIO, footer: Footer, size: int) -> int:
    """CRC-32 from the summary's start through the footer's summary_offset_start field, as the format defines it."""
    start = footer.summary_start or size - len(MAGIC) - FOOTER_SIZE
    stop = size - len(MAGIC) - 4
    stream.seek(start)
    crc, left = 0, stop - start
    while left > 0:
        block = stream.read(min(CRC_BLOCK, left))
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc
