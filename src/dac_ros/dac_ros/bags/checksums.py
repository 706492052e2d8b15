"""A bag's files: its metadata.yaml, its data files, and checking each data file against its checksums.

* mcap: the CRCs inside the file (see :mod:`dac_ros.bags.mcap_check`); bags
  from ``ros2 bag record`` carry chunk and summary CRCs, also checked.
* sqlite3: the SHA-256 in ``<data file>.sha256`` next to it
  (``sha256sum -c episode_000000_0.db3.sha256`` checks it by hand).
"""
from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from dac_ros.bags.mcap_check import check_mcap
from dac_ros.bags.storage import sha256_of
from dac_ros.bags.types import DIGEST_SUFFIX, BagError, load_yaml


def read_bag_information(path: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of the bag at ``path``, from its metadata.yaml."""
    try:
        info = load_yaml((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        if not isinstance(info, dict):
            raise TypeError("rosbag2_bagfile_information is not a mapping")
    except (OSError, KeyError, TypeError, yaml.YAMLError) as error:
        raise BagError(f"{path / 'metadata.yaml'}: not a rosbag2 metadata file ({error})") from None
    return info


def custom_data(info: dict[str, Any]) -> dict[str, str]:
    """The bag's custom data (the recorder's metadata), as strings."""
    return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}


def _data_files(path: Path, info: dict[str, Any]) -> list[Path]:
    names = info.get("relative_file_paths") or [f.get("path") for f in info.get("files") or []]
    return [path / str(name) for name in names if name]


@dataclass
class FileCheck:
    """What the checksums of one data file of a bag say."""

    file: Path
    checksums: list[str]                 # e.g. ["mcap chunk CRCs", ...]; empty: nothing to check against
    problem: str | None                  # None: every stored checksum matches
    embedded_text: str | None = None     # the copy of the bag information inside the file (YAML), if any

    @property
    def embedded_metadata(self) -> dict[str, Any] | None:
        """The copy of the bag information the data file holds, parsed; None if absent or unreadable."""
        try:
            loaded = load_yaml(self.embedded_text) if self.embedded_text else None
        except yaml.YAMLError:
            return None
        return loaded if isinstance(loaded, dict) else None


def check_files(path: Path | str, info: dict[str, Any] | None = None) -> list[FileCheck]:
    """Check the checksums of every data file of the bag at ``path`` (mcap CRCs, sqlite3 digests).

    ``info``: the bag's metadata.yaml information, if already read.
    """
    path = Path(path)
    info = info if info is not None else read_bag_information(path)
    checks = []
    for file in _data_files(path, info):
        if not file.is_file():
            checks.append(FileCheck(file, [], "missing (named in metadata.yaml)"))
        elif file.suffix == ".mcap":
            result = check_mcap(file)
            names = {"chunk": "chunk CRCs", "data": "data section CRC", "summary": "summary CRC"}
            checks.append(FileCheck(file, [f"mcap {names[k]}" for k in sorted(result.checksums)], result.problem,
                                    result.metadata.get("rosbag2", {}).get("serialized_metadata")))
        elif file.suffix == ".db3":
            checks.append(_check_db3(file))
        else:
            checks.append(FileCheck(file, [], None))      # e.g. a compressed .mcap.zstd: nothing to check
    return checks


def _check_db3(file: Path) -> FileCheck:
    sidecar = file.with_name(file.name + DIGEST_SUFFIX)
    if not sidecar.is_file():
        return FileCheck(file, [], None, _db3_metadata(file))
    try:
        expected = sidecar.read_text().split()[0]
    except (OSError, IndexError):
        return FileCheck(file, ["SHA-256 digest"], f"its digest file {sidecar.name} is unreadable")
    if sha256_of(file) != expected:
        return FileCheck(file, ["SHA-256 digest"], f"does not match its SHA-256 digest ({sidecar.name})")
    return FileCheck(file, ["SHA-256 digest"], None, _db3_metadata(file))


def _db3_metadata(file: Path) -> str | None:
    """The bag information a rosbag2 sqlite3 file keeps in its metadata table (schema 4+), if any."""
    try:
        db = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
        try:
            row = db.execute("SELECT metadata FROM metadata ORDER BY id DESC LIMIT 1").fetchone()
        finally:
            db.close()
    except sqlite3.Error:
        return None
    return str(row[0]) if row else None


def refuse_damaged(path: Path, info: dict[str, Any]) -> list[str]:
    """Raise BagError for the first data file of ``path`` whose checksum fails; return the checksums found."""
    found = []
    for check in check_files(path, info):
        if check.problem is not None:
            raise BagError(f"{check.file}: {check.problem}; not reading this bag")
        found += check.checksums
    return sorted(set(found))
