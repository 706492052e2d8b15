"""``dac_bag``: inspect, filter and export demonstration bags (no ROS graph needed).

    dac_bag info   PATH...                       bags, topics, episodes, success, lengths, durations
    dac_bag list   PATH... [filters]             one line per episode
    dac_bag export PATH... -o demos.npz [filters] numpy arrays for other tools
    dac_bag verify PATH...                       checksums, step continuity, values, metadata vs content
    dac_bag clean  PATH... [--dry-run]           remove .partial bags left by a crash

PATH is a bag directory, a recording session directory (a folder of bags) or a
glob; bags made by ``ros2 bag record`` work too, as long as they hold a
``dac_msgs/msg/Transition`` topic for episodes. Every command checks a bag's
checksums before reading it and refuses a damaged one. ``.partial`` bags (an
episode being recorded, or one cut short by a crash) are never read; info,
list and verify name them. Exit status: 0 on success, 1 when a bag cannot be
read, nothing matched (the message names the file) or verify found a problem,
2 on bad usage.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dac_ros.bag_play import add_play_command
from dac_ros.bags.filters import add_episode_filters, keep_episode
from dac_ros.bags import (BagError, RecordedEpisode, partial_bag_in_use, read_bag, remove_partial_bags, scan_paths,
                          verify_bag)


def _length_stats(lengths: list[int]) -> str:
    if not lengths:
        return "-"
    return f"min {min(lengths)}, median {float(np.median(lengths)):g}, max {max(lengths)}"


def _partial_state(path: Path) -> str:
    return "being written now" if partial_bag_in_use(path) else "left by a crash or a kill; dac_bag clean removes it"


def _report_partials(partials: list[Path]) -> None:
    for path in partials:
        print(f"unfinished: {path} ({_partial_state(path)})")


def cmd_info(args: argparse.Namespace) -> int:
    bags, partials = scan_paths(args.paths)
    total_episodes, total_success, all_lengths = 0, 0, []
    for bag in bags:
        contents = read_bag(bag)
        episodes = contents.episodes
        successes = sum(e.success for e in episodes)
        print(f"{bag}")
        print(f"  storage: {contents.storage or '?'}   duration: {contents.duration_s:.2f} s   "
              f"checked against: {', '.join(contents.checksums) or 'no checksum'}")
        for topic, (msgtype, count) in sorted(contents.topics.items()):
            print(f"  topic {topic:<40} {msgtype:<32} {count} messages")
        lengths = [e.length for e in episodes]
        tasks = sorted({e.task for e in episodes})
        print(f"  episodes: {len(episodes)} complete ({successes} successful), "
              f"{contents.incomplete_episodes} incomplete skipped; tasks: {', '.join(tasks) or '-'}")
        print(f"  lengths: {_length_stats(lengths)}")
        for key, value in sorted(contents.metadata.items()):
            print(f"  {key}: {value}")
        total_episodes += len(episodes)
        total_success += successes
        all_lengths += lengths
    _report_partials(partials)
    rate = f"{100.0 * total_success / total_episodes:.0f}%" if total_episodes else "-"
    print(f"total: {total_episodes} episodes, {total_success} successful ({rate}), lengths {_length_stats(all_lengths)}"
          + (f"; {len(partials)} unfinished (.partial) bags" if partials else ""))
    return 0


def _selected(args: argparse.Namespace) -> list[RecordedEpisode]:
    bags, _ = scan_paths(args.paths)
    return [e for bag in bags for e in read_bag(bag).episodes if keep_episode(e, args)]


def cmd_list(args: argparse.Namespace) -> int:
    _, partials = scan_paths(args.paths)
    episodes = _selected(args)
    print(f"{'bag':<40} {'episode':>7} {'task':<16} {'target':>6} {'length':>6} {'success':>7}  operator")
    for e in episodes:
        print(f"{str(e.bag)[-40:]:<40} {e.episode_id:>7} {e.task:<16} {e.target:>6} {e.length:>6} "
              f"{'yes' if e.success else 'no':>7}  {e.metadata.get('operator', '-')}")
    _report_partials(partials)
    print(f"{len(episodes)} episodes")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    bags, partials = scan_paths(args.paths)
    bad = 0
    for bag in bags:
        problems = verify_bag(bag)
        bad += bool(problems)
        print(f"BAD  {bag}: {'; '.join(problems)}" if problems else f"OK   {bag}")
    crashed = [p for p in partials if not partial_bag_in_use(p)]
    for path in partials:
        print(f"{'BAD ' if path in crashed else 'BUSY'} {path}: unfinished ({_partial_state(path)})")
    print(f"verified {len(bags)} bags: {len(bags) - bad} OK, {bad} with problems"
          + (f"; {len(crashed)} unfinished bags left by a crash" if crashed else "")
          + (f"; {len(partials) - len(crashed)} being written" if len(partials) > len(crashed) else ""))
    return 1 if bad or crashed else 0


def cmd_clean(args: argparse.Namespace) -> int:
    _, partials = scan_paths(args.paths)
    if not partials:
        print("no unfinished (.partial) bags")
        return 0
    if args.dry_run:
        for path in partials:
            print(f"would remove {path}" if not partial_bag_in_use(path) else f"would keep {path} (being written now)")
        return 0
    removed, in_use = remove_partial_bags(partials)
    for path in removed:
        print(f"removed {path}")
    for path in in_use:
        print(f"kept {path} (being written now)")
    print(f"removed {len(removed)} unfinished bags" + (f", kept {len(in_use)} being written" if in_use else ""))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from dac_ros.core.episodes import Episode
    from dac_ros.demo_files import write_npz_demonstrations

    episodes = _selected(args)
    if not episodes:
        raise BagError(f"no episode in {', '.join(args.paths)} matches the filters")
    output = write_npz_demonstrations(
        args.output,
        [Episode.from_dict(e.as_dict()) for e in episodes],
        success=np.array([e.success for e in episodes]),
        target=np.array([e.target for e in episodes], dtype=np.int64),
        task=np.array([e.task for e in episodes]), bag=np.array([str(e.bag) for e in episodes]),
        episode_id=np.array([e.episode_id for e in episodes], dtype=np.int64))
    print(f"wrote {len(episodes)} episodes, {sum(e.length for e in episodes)} transitions to {output}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dac_bag", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="summarise bags: topics, episodes, success, lengths")
    info.add_argument("paths", nargs="+", help="bags, session directories or globs")
    info.set_defaults(func=cmd_info)
    lister = sub.add_parser("list", help="one line per episode, with filters")
    lister.add_argument("paths", nargs="+")
    add_episode_filters(lister)
    lister.set_defaults(func=cmd_list)
    export = sub.add_parser("export", help="write the selected episodes' arrays to a .npz file")
    export.add_argument("paths", nargs="+")
    export.add_argument("-o", "--output", required=True, help="output .npz path")
    add_episode_filters(export)
    export.set_defaults(func=cmd_export)
    verify = sub.add_parser("verify", help="check bags: checksums, steps, values, metadata vs content")
    verify.add_argument("paths", nargs="+", help="bags, session directories or globs")
    verify.set_defaults(func=cmd_verify)
    clean = sub.add_parser("clean", help="list, then remove, the .partial bags a crash left behind")
    clean.add_argument("paths", nargs="+", help="session directories, .partial bags or globs")
    clean.add_argument("--dry-run", action="store_true", help="only list what would be removed")
    clean.set_defaults(func=cmd_clean)
    add_play_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BagError as error:
        print(f"dac_bag: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
