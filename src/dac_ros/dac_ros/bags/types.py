"""The names a bag uses: message types, file names, rosbag2 Jazzy's versions, the typestore, the error type."""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import yaml

TRANSITION_TYPE = "dac_msgs/msg/Transition"
SUMMARY_TYPE = "dac_msgs/msg/EpisodeSummary"
PARTIAL_SUFFIX = ".partial"
STORAGES = ("mcap", "sqlite3")
DATA_SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}
DIGEST_SUFFIX = ".sha256"
ROS_DISTRO = "jazzy"
METADATA_VERSION = 9          # rosbag2 Jazzy's metadata.yaml version
SQLITE_SCHEMA_VERSION = 4     # rosbag2 Jazzy's sqlite3 storage schema
INFINITE_NS = 2**63 - 1       # rmw's "infinite" duration, written by rosbag2 as sec 9223372036, nsec 854775807


class BagError(ValueError):
    """A bag could not be read or written; the message names the file and the problem."""


def dac_msgs_definitions() -> dict[str, str]:
    """``{"dac_msgs/msg/Name": msg text}`` for every dac_msgs message, from the installed package.

    Looked up through the ament index only (the ``dac_msgs`` the nodes use),
    never in a source tree, so bags describe the interfaces that were built.
    """
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        raise BagError("cannot look up dac_msgs: ament_index_python is not installed "
                       "(source tools/env.sh, or a ROS 2 setup file)") from None
    try:
        directory = Path(get_package_share_directory("dac_msgs")) / "msg"
    except (PackageNotFoundError, ValueError):
        raise BagError("dac_msgs is not installed where the ament index looks (AMENT_PREFIX_PATH): "
                       "build the workspace and source install/setup.sh (here: tools/env.sh)") from None
    files = sorted(directory.glob("*.msg"))
    if not files:
        raise BagError(f"{directory}: the installed dac_msgs has no .msg files; rebuild the workspace")
    return {f"dac_msgs/msg/{f.stem}": f.read_text() for f in files}


@functools.lru_cache(maxsize=1)
def typestore():
    """A rosbags typestore with ROS 2 Jazzy's standard types plus dac_msgs."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in dac_msgs_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def safe_name(name: str, what: str = "name") -> str:
    """Return ``name`` if it is a single safe path component, else raise ValueError.

    Allowed: letters, digits, ``_``, ``-``, ``.``; not empty, not starting with
    ``.``, at most 100 characters. No separators, so a name can never escape
    its parent directory.
    """
    if not name or len(name) > 100 or name.startswith(".") or not all(c.isalnum() or c in "_-." for c in name):
        raise ValueError(f"unsafe {what} {name!r}: use 1-100 letters, digits, '_', '-', '.', not starting with '.'")
    return name


# libyaml's parser when PyYAML has it: the pure-Python one takes ~40 ms for one bag's metadata.
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def dump_yaml(data: Any) -> str:
    """YAML as rosbag2 writes it: keys in the given order, block style."""
    return yaml.dump(data, Dumper=_YAML_DUMPER, sort_keys=False, default_flow_style=False)


def load_yaml(text: str) -> Any:
    return yaml.load(text, Loader=_YAML_LOADER)
