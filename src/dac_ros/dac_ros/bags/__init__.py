"""rosbag2 bags <-> demonstration episodes: writing, checking and reading them, without a ROS graph.

The recorder writes with :class:`EpisodeBagWriter`; the bag tools and the
learner read with :func:`read_episodes` / :func:`read_demonstrations` (through
the pure-Python ``rosbags`` reader), on bags of this project and on bags made by
``ros2 bag record`` alike; :func:`verify_bag` checks one bag thoroughly.

Layout of a recording made by ``demo_recorder`` (one bag per episode, so that a
crash can lose at most the episode in progress)::

    <output_dir>/<session>/
        episode_000000/              a complete rosbag2 bag:
            metadata.yaml                rosbag2 Jazzy's metadata (version 9)
            episode_000000_0.mcap        the data file, named as rosbag2 names it
        episode_000001/
        episode_000002.partial/      an episode in progress, or one cut short by a crash: ignored

Checksums, so that damage is detected instead of read as data: mcap files
(the default) store every CRC the MCAP format has (each chunk, the data
section, the summary), written and checked with the ``mcap`` library; sqlite3
files, which SQLite stores without a checksum, get their SHA-256 next to them.
Every read (:func:`read_bag`, hence :func:`read_episodes` and
:func:`read_demonstrations`) checks them first and refuses a damaged bag with
a one-line :class:`BagError` naming the file.

The modules, each with one concern:

* :mod:`~dac_ros.bags.types`: message type names, file names, rosbag2 versions, the typestore, :class:`BagError`;
* :mod:`~dac_ros.bags.qos`: :class:`TopicQos`, a topic's offered QoS;
* :mod:`~dac_ros.bags.storage`: the mcap and sqlite3 data files;
* :mod:`~dac_ros.bags.writer`: :class:`EpisodeBagWriter`, one episode per bag, made visible atomically;
* :mod:`~dac_ros.bags.paths`: finding bags, and the ``.partial`` bags a crash leaves;
* :mod:`~dac_ros.bags.mcap_check`: an MCAP file against its CRCs;
* :mod:`~dac_ros.bags.checksums`: a bag's metadata.yaml and data files, checked;
* :mod:`~dac_ros.bags.reader`: episodes and demonstrations out of bags;
* :mod:`~dac_ros.bags.verify`: every problem in a bag, for ``dac_bag verify``.
"""
from dac_ros.bags.checksums import FileCheck, check_files
from dac_ros.bags.mcap_check import McapCheck, check_mcap
from dac_ros.bags.paths import find_bags, partial_bag_in_use, remove_partial_bags, scan_paths
from dac_ros.bags.qos import TopicQos
from dac_ros.bags.reader import (BagContents, RecordedEpisode, is_recorder_bag, read_bag, read_demonstrations,
                                 read_episodes)
from dac_ros.bags.types import (DATA_SUFFIX, DIGEST_SUFFIX, INFINITE_NS, METADATA_VERSION, PARTIAL_SUFFIX, ROS_DISTRO,
                                SQLITE_SCHEMA_VERSION, STORAGES, SUMMARY_TYPE, TRANSITION_TYPE, BagError,
                                dac_msgs_definitions, safe_name, typestore)
from dac_ros.bags.verify import verify_bag
from dac_ros.bags.writer import EpisodeBagWriter, next_episode_index

__all__ = [
    "BagContents", "BagError", "DATA_SUFFIX", "DIGEST_SUFFIX", "EpisodeBagWriter", "FileCheck", "INFINITE_NS",
    "METADATA_VERSION", "McapCheck", "PARTIAL_SUFFIX", "ROS_DISTRO", "RecordedEpisode", "SQLITE_SCHEMA_VERSION",
    "STORAGES", "SUMMARY_TYPE", "TRANSITION_TYPE", "TopicQos", "check_files", "check_mcap", "dac_msgs_definitions",
    "find_bags", "is_recorder_bag", "next_episode_index", "partial_bag_in_use", "read_bag", "read_demonstrations",
    "read_episodes", "remove_partial_bags", "safe_name", "scan_paths", "typestore", "verify_bag",
]
