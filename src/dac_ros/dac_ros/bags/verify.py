"""``dac_bag verify``: every problem in one bag, from damaged files to episodes that do not add up."""
from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from dac_ros.bags.checksums import check_files, custom_data, read_bag_information
from dac_ros.bags.reader import is_recorder_bag, namespace_of, read_messages
from dac_ros.bags.types import BagError


def _ranges(values: Iterable[int]) -> str:
    """``1, 3-5, 9`` for [1, 3, 4, 5, 9]."""
    values = sorted(values)
    parts, i = [], 0
    while i < len(values):
        j = i
        while j + 1 < len(values) and values[j + 1] == values[j] + 1:
            j += 1
        parts.append(str(values[i]) if i == j else f"{values[i]}-{values[j]}")
        i = j + 1
    return ", ".join(parts)


def _flag(text: str) -> bool | None:
    lowered = text.strip().lower()
    return True if lowered in ("true", "1", "yes") else False if lowered in ("false", "0", "no") else None


def _episode_problems(label: str, msgs: list, summary: Any, may_start_late: bool, may_stay_open: bool) -> list[str]:
    """What is wrong with one Transition episode (its messages sorted by step)."""
    problems = []
    steps = [int(m.step) for m in msgs]
    if steps[0] != 0 and not may_start_late:
        problems.append(f"{label} starts at step {steps[0]}, not 0")
    repeated = sorted(s for s, n in Counter(steps).items() if n > 1)
    if repeated:
        problems.append(f"{label}: step {_ranges(repeated)} recorded more than once")
    missing = sorted(set(range(steps[0], steps[-1] + 1)) - set(steps))
    if missing:
        problems.append(f"{label}: step {_ranges(missing)} missing")
    early_end = [int(m.step) for m in msgs[:-1] if m.terminated or m.truncated]
    if early_end:
        problems.append(f"{label}: step {_ranges(early_end)} ends the episode, but later steps follow")
    last = msgs[-1]
    if not (last.terminated or last.truncated or summary is not None or may_stay_open):
        problems.append(f"{label} never ends (its last step, {steps[-1]}, is neither terminated nor truncated, "
                        "and no EpisodeSummary)")
    for name in ("observation", "action", "next_observation"):
        sizes = Counter(len(getattr(m, name)) for m in msgs)
        if len(sizes) > 1:
            counts = ", ".join(f"{n} steps of {size}" for size, n in sorted(sizes.items()))
            problems.append(f"{label}: {name} sizes vary ({counts})")
    obs_sizes = {len(m.observation) for m in msgs}
    next_sizes = {len(m.next_observation) for m in msgs}
    if len(obs_sizes) == len(next_sizes) == 1 and obs_sizes != next_sizes:
        problems.append(f"{label}: observations have {obs_sizes.pop()} entries, next observations {next_sizes.pop()}")
    for name in ("observation", "action", "next_observation", "reward"):
        bad = [int(m.step) for m in msgs if not np.all(np.isfinite(np.asarray(getattr(m, name), dtype=np.float64)))]
        if bad:
            problems.append(f"{label}: non-finite {name} (NaN or infinity) at step {_ranges(bad)}")
    if summary is not None:
        if int(summary.length) != len(msgs):
            problems.append(f"{label}: its EpisodeSummary says {int(summary.length)} steps, the bag holds {len(msgs)}")
        if (last.terminated or last.truncated) and bool(summary.success) != bool(last.terminated):
            problems.append(f"{label}: its EpisodeSummary says success={bool(summary.success)}, "
                            f"but its last step says terminated={bool(last.terminated)}")
    return problems


def _recorder_problems(metadata: dict[str, str], key: tuple[str, int], msgs: list, summary: Any) -> list[str]:
    """What in a demo_recorder bag's custom data disagrees with its one episode."""
    problems = []
    topic, episode_id = key
    last = msgs[-1]
    success = bool(summary.success) if summary is not None else bool(last.terminated)
    checks = [("episode_id", episode_id, int), ("length", len(msgs), int), ("success", success, _flag)]
    if summary is not None:
        checks.append(("target", int(summary.target), int))
    if metadata.get("task"):
        checks.append(("task", str(last.task), str))
    for name, actual, parse in checks:
        if name not in metadata:
            continue
        try:
            stated = parse(metadata[name])
        except ValueError:
            stated = None
        if stated != actual:
            problems.append(f"metadata says {name}={metadata[name]}, the bag's episode has {actual}")
    return problems


def verify_bag(path: Path | str) -> list[str]:
    """Every problem found in one bag, each a line of text; an empty list: the bag is good.

    Checks, in order: metadata.yaml is readable; every data file exists and
    matches its checksums (mcap CRCs, sqlite3 SHA-256), and has some (a bag
    without any cannot show damage); metadata.yaml's custom data matches the copy
    inside the data file; then, decoding the Transition episodes: steps 0..T-1
    with no gap and no repeat, nothing after a terminal step, an end (a
    terminal or truncated last step, or an EpisodeSummary), finite numbers,
    one observation and action size per episode, the EpisodeSummary's length
    and success agree with the steps. For ``demo_recorder`` bags also: exactly
    one episode, and the custom data's episode_id, length, success, target and
    task agree with it. In bags from ``ros2 bag record`` the first episode on a
    topic may start late and the last may stay open (the recording cut them).
    """
    path = Path(path)
    try:
        info = read_bag_information(path)
        checks = check_files(path, info)
    except BagError as error:
        return [str(error)]
    problems = [f"{c.file.name}: {c.problem}" for c in checks if c.problem is not None]
    if problems:
        return problems                      # damaged data: its content says nothing
    if not checks:
        return ["metadata.yaml names no data file"]
    unchecked = [c.file.name for c in checks if not c.checksums]
    if unchecked:
        problems.append(f"{', '.join(unchecked)}: no checksum stored (no CRC, no digest), so damage would go unseen")
    metadata = custom_data(info)
    for check in checks:
        if check.embedded_metadata is not None and custom_data(check.embedded_metadata) != metadata:
            problems.append(f"metadata.yaml's custom_data differs from the copy inside {check.file.name}")

    try:
        messages = read_messages(path)
    except BagError as error:
        return problems + [str(error).removeprefix(f"{path}: ")]
    by_topic: dict[str, list[int]] = {}
    for topic, episode_id in sorted(messages.transitions):
        by_topic.setdefault(topic, []).append(episode_id)
    recorder = is_recorder_bag(metadata)
    for (topic, episode_id), msgs in sorted(messages.transitions.items()):
        ids = by_topic[topic]
        summary = messages.summaries.get((namespace_of(topic), episode_id))
        problems += _episode_problems(f"episode {episode_id} on {topic}", msgs, summary,
                                      may_start_late=not recorder and episode_id == ids[0],
                                      may_stay_open=not recorder and episode_id == ids[-1])
    if recorder:
        keys = sorted(messages.transitions)
        if len(keys) != 1:
            problems.append(f"a demo_recorder bag holds one episode; this one holds {len(keys)}"
                            + (f" ({', '.join(f'{t} episode {e}' for t, e in keys)})" if keys else ""))
        else:
            [key] = keys
            summary = messages.summaries.get((namespace_of(key[0]), key[1]))
            problems += _recorder_problems(metadata, key, messages.transitions[key], summary)
    return problems
