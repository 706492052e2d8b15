"""The episode filters every bag command shares (``dac_bag list``, ``export``, ``play``)."""
from __future__ import annotations

import argparse

from dac_ros.bags.reader import RecordedEpisode


def add_episode_filters(parser: argparse.ArgumentParser) -> None:
    """The filter flags: task, successful or failed only, length bounds."""
    parser.add_argument("--task", help="keep only episodes of this task, e.g. KukaReach-v0")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--successful", action="store_true", help="keep only successful episodes")
    group.add_argument("--failed", action="store_true", help="keep only unsuccessful episodes")
    parser.add_argument("--min-length", type=int, default=0, help="drop episodes shorter than this many steps")
    parser.add_argument("--max-length", type=int, default=None, help="drop episodes longer than this many steps")


def filters_active(args: argparse.Namespace) -> bool:
    return bool(args.task or args.successful or args.failed or args.min_length or args.max_length is not None)


def keep_episode(episode: RecordedEpisode, args: argparse.Namespace) -> bool:
    """Whether ``episode`` passes the filters parsed into ``args``."""
    if args.task and episode.task != args.task:
        return False
    if args.successful and not episode.success:
        return False
    if args.failed and episode.success:
        return False
    if episode.length < args.min_length:
        return False
    return args.max_length is None or episode.length <= args.max_length
