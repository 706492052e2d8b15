"""Finding bags: paths, session directories and globs into bag directories; unfinished (``.partial``) bags."""
from __future__ import annotations

import fcntl
import glob
import os
import shutil
from pathlib import Path
from typing import Iterable

from dac_ros.bags.types import PARTIAL_SUFFIX, BagError


def _expand(text: str) -> tuple[list[Path], list[Path]]:
    """The (bags, partial bags) one path or glob names."""
    matches = [Path(p) for p in sorted(glob.glob(os.path.expanduser(text)))] if glob.has_magic(text) \
        else [Path(text).expanduser()]
    bags: list[Path] = []
    partials: list[Path] = []
    for match in matches:
        if match.name.endswith(PARTIAL_SUFFIX) and match.is_dir():
            partials.append(match)
        elif (match / "metadata.yaml").is_file():
            bags.append(match)
        elif match.is_dir():
            bags.extend(sorted(p.parent for p in match.glob("*/metadata.yaml")))
            partials.extend(sorted(p for p in match.glob(f"*{PARTIAL_SUFFIX}") if p.is_dir()))
        elif match.suffix in (".mcap", ".db3") and (match.parent / "metadata.yaml").is_file():
            bags.append(match.parent)
    return [b for b in bags if not b.name.endswith(PARTIAL_SUFFIX)], partials


def _unique(paths: list[Path]) -> list[Path]:
    return sorted({p.resolve(): p for p in paths}.values(), key=lambda p: str(p))


def scan_paths(paths: Iterable[Path | str]) -> tuple[list[Path], list[Path]]:
    """(bags, partial bags) at ``paths``: bag directories, session directories or globs, sorted.

    Raises BagError naming a path that holds neither.
    """
    bags: list[Path] = []
    partials: list[Path] = []
    for raw in paths:
        found, unfinished = _expand(str(raw))
        if not found and not unfinished:
            raise BagError(f"{raw}: no rosbag2 bag there (a bag is a directory holding metadata.yaml)")
        bags += found
        partials += unfinished
    return _unique(bags), _unique(partials)


def find_bags(paths: Iterable[Path | str]) -> list[Path]:
    """Expand paths and globs into rosbag2 bag directories, sorted, without duplicates.

    A path may be a bag directory (holding ``metadata.yaml``), a directory of
    bags (e.g. a recording session), or a glob of either. Bags with the
    ``.partial`` suffix (in progress or cut short by a crash) are left out.
    Raises BagError naming any path that matches no bag.
    """
    found: list[Path] = []
    for raw in paths:
        bags, _ = _expand(str(raw))
        if not bags:
            raise BagError(f"{raw}: no rosbag2 bag there (a bag is a directory holding metadata.yaml)")
        found.extend(bags)
    return _unique(found)


def partial_bag_in_use(path: Path) -> bool:
    """Whether a ``.partial`` bag is being written now (its writer holds its lock)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def remove_partial_bags(partials: Iterable[Path]) -> tuple[list[Path], list[Path]]:
    """Delete the ``.partial`` bags that no writer holds; returns (removed, left because in use)."""
    removed, in_use = [], []
    for path in partials:
        if not path.name.endswith(PARTIAL_SUFFIX):
            raise BagError(f"{path}: not a partial bag (its name does not end in {PARTIAL_SUFFIX}); not removing it")
        if partial_bag_in_use(path):
            in_use.append(path)
            continue
        shutil.rmtree(path)
        removed.append(path)
    return removed, in_use
