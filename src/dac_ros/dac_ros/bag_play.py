"""``dac_bag play``: which recorded messages are published, under which names, in which order and when.

No rclpy here: the ROS side (publishers, ``~/pause``, ``~/step``, ``/clock``) is
:mod:`dac_ros.bag_player`, which hands this module a ``publish`` and a ``wait``.

A replay is planned before anything is published (:func:`make_plan`): the bags
(:func:`dac_ros.bags.find_bags`, in its order), the recorded topics to publish
(``--topics``, default all) and their names (``--remap old:=new``), each
topic's recorded type and QoS (:func:`qos_from_offers`), and, when episode
filters are given (``--task``, ``--successful``/``--failed``,
``--min-length``/``--max-length``, the filters of ``dac_bag list``/``export``),
which parts of each bag belong to a kept episode.

Which messages a filter keeps: a Transition when its episode is kept (episodes
are grouped by topic and episode id, as :func:`dac_ros.bags.read_bag` groups
them; incomplete ones are never kept); an EpisodeSummary when an episode of its
namespace and id is kept; any other message when it lies in a kept episode's
span. An episode's span on its Transition topic runs from just after the end of
the episode before it (or from the bag's first message) to its last step or its
summary, whichever comes later; the last episode's span reaches the bag's last
message. A ``demo_recorder`` bag holds one episode: a kept one plays whole, a
dropped one not at all.

Timing: each bag plays on its own recorded timeline (the time stamps the bag
stores), divided by ``rate``; bags follow each other back to back, without the
time that passed between recordings; with filters, the spans left out take no
time either. A message's place on that timeline is its ``at_s``.
"""
from __future__ import annotations

import math
import re
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Sequence

from dac_ros.bags import (SUMMARY_TYPE, TRANSITION_TYPE, BagError, RecordedEpisode, check_files, find_bags, read_bag,
                          typestore)

DEFAULT_DEPTH = 100
DEFAULT_CLOCK_HZ = 40.0
DEFAULT_WAIT_TIMEOUT_S = 60.0
ACK_TIMEOUT_S = 5.0
CLOCK_TOPIC = "/clock"
#: Longest time between two passes of ROS callbacks (pause and step requests), also in a burst.
SERVICE_PERIOD_S = 0.05
#: How much of the coming messages is read ahead of the one being published.
READ_AHEAD_BYTES = 64 * 2**20
#: A message this close to its time goes out now.
DUE_TOLERANCE_S = 1e-6
#: Progress is shown at most this often on a terminal.
PROGRESS_PERIOD_S = 0.25
WAIT_REPORT_PERIOD_S = 5.0
_NAME = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


class PlayError(BagError):
    """Bad play options, or bags that cannot be replayed; the message says which and why."""


# --------------------------------------------------------------------------- options


def topic_name(text: str, what: str = "topic") -> str:
    """``text`` as a fully qualified topic name (``/`` added in front); PlayError if it is not one."""
    text = text.strip()
    if not _NAME.match(text):
        raise PlayError(f"{what} {text!r} is not a topic name (letters, digits and '_' between '/', "
                        "not starting with a digit, e.g. /sim0/transition)")
    return text if text.startswith("/") else "/" + text


def parse_remap(text: str) -> tuple[str, str]:
    """``"old:=new"`` -> ``("/old", "/new")``."""
    old, sep, new = text.partition(":=")
    if not sep or not old.strip() or not new.strip():
        raise PlayError(f"--remap {text!r}: write OLD:=NEW, e.g. /transition:=/demonstrations")
    return topic_name(old, "--remap: topic"), topic_name(new, "--remap: topic")


def parse_wait(text: str) -> tuple[str, int]:
    """``"topic=N"`` -> ``("/topic", N)``, N >= 1."""
    topic, sep, count = text.rpartition("=")
    if not sep or not topic.strip() or not count.strip().isdigit() or int(count) < 1:
        raise PlayError(f"--wait-for-subscribers {text!r}: write TOPIC=N with N >= 1, e.g. /demonstrations=1")
    return topic_name(topic, "--wait-for-subscribers: topic"), int(count)


def positive_number(text: str | float, what: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise PlayError(f"{what} {text!r}: give a number above 0")
    return value


@dataclass(frozen=True)
class PlayOptions:
    """How a planned replay is played."""

    rate: float = 1.0                                    # played seconds of recorded time per second
    loop: bool = False                                   # start again after the last bag, until Ctrl-C
    start_paused: bool = False                           # wait for ~/pause false (or ~/step) first
    clock_hz: float = 0.0                                # publish /clock this often (wall Hz); 0 = off
    waits: dict[str, int] = field(default_factory=dict)  # published topic -> subscribers to wait for
    wait_timeout_s: float = DEFAULT_WAIT_TIMEOUT_S


# --------------------------------------------------------------------------- QoS


@dataclass(frozen=True)
class QosSpec:
    """The QoS a topic is replayed with."""

    reliable: bool = True
    transient_local: bool = False
    depth: int = DEFAULT_DEPTH   # keep-last depth; 0 = keep all


def qos_from_offers(offers: Sequence) -> QosSpec:
    """The QoS to replay a topic with, from its recorded publishers' offered profiles (rosbags ``Qos``).

    Reliable unless a recorded publisher was best effort; transient local only if every one was
    (a subscriber that joins late then gets the latest messages, as it would have from them);
    keep-all if one was, else keep-last with the largest recorded depth, at least 100 on a
    volatile topic (a deeper history only lets a slow subscriber catch up; depth plays no part in
    QoS matching, and a latched topic keeps its own). No profiles recorded (this project's bags so
    far): reliable, volatile, keep-last 100.
    """
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability

    if not offers:
        return QosSpec()
    reliable = not any(o.reliability == QosReliability.BEST_EFFORT for o in offers)
    transient_local = all(o.durability == QosDurability.TRANSIENT_LOCAL for o in offers)
    if any(o.history == QosHistory.KEEP_ALL for o in offers):
        return QosSpec(reliable, transient_local, 0)
    depth = max(int(o.depth) for o in offers)
    if depth <= 0 or not transient_local:
        depth = max(depth, DEFAULT_DEPTH)
    return QosSpec(reliable, transient_local, depth)


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class Output:
    """One publisher of the replay."""

    name: str                    # the topic published (after --remap)
    msgtype: str                 # e.g. dac_msgs/msg/Transition
    qos: QosSpec
    recorded: tuple[str, ...]    # the recorded topics it replays


@dataclass(frozen=True)
class BagPlan:
    """One bag's part of a replay."""

    path: Path
    start_ns: int                          # its first message (recorded time)
    end_ns: int                            # its last message
    spans: tuple[tuple[int, int], ...]     # the parts of its timeline that are played, sorted, disjoint (ns)
    kept: frozenset | None                 # (Transition topic, episode id) kept; None: no filter, all kept
    offset_s: float                        # where it starts in a pass (played seconds)

    @property
    def length_s(self) -> float:
        return played_s(self.spans, self.end_ns)


@dataclass(frozen=True)
class Plan:
    """Everything a replay publishes, in order; one pass over it (``--loop`` repeats passes)."""

    bags: tuple[BagPlan, ...]
    outputs: dict[str, Output]             # recorded topic -> its output
    kept_episodes: int | None              # episodes kept by the filters (None: no filter)

    @property
    def length_s(self) -> float:
        return sum(b.length_s for b in self.bags)

    def publishers(self) -> list[Output]:
        """One output per published topic, in name order."""
        return sorted({o.name: o for o in self.outputs.values()}.values(), key=lambda o: o.name)


def played_s(spans: Sequence[tuple[int, int]], t_ns: int) -> float:
    """Seconds of ``spans`` (sorted, disjoint, ns) that lie before ``t_ns``: a time's place on the played timeline."""
    return sum(max(0, min(t_ns, hi) - lo) for lo, hi in spans) * 1e-9


def merge_spans(spans: Sequence[tuple[int, int]]) -> tuple[tuple[int, int], ...]:
    """Sorted, with overlapping or touching spans joined."""
    merged: list[list[int]] = []
    for lo, hi in sorted(spans):
        if merged and lo <= merged[-1][1] + 1:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return tuple((lo, hi) for lo, hi in merged)


def _namespace(topic: str) -> str:
    return topic.rsplit("/", 1)[0]


@dataclass(frozen=True)
class _BagTopics:
    path: Path
    topics: dict[str, tuple[str, list]]   # topic -> (msgtype, offered QoS profiles)
    start_ns: int
    end_ns: int
    empty: bool
    #: (Transition topic, episode id) -> (its first step's time, its last step's or its summary's, the later);
    #: only when the bag was opened for filtering
    episode_times: dict[tuple[str, int], tuple[int, int]] = field(default_factory=dict)


def _inspect(path: Path, episodes: bool) -> _BagTopics:
    """The bag's topics and time range (and with ``episodes`` when each episode starts and ends),
    after checking its checksums (a damaged bag is refused). Opens the bag once: rosbags parses a
    bag's metadata in pure Python, which takes a while."""
    from rosbags.highlevel import AnyReader

    for check in check_files(path):
        if check.problem is not None:
            raise BagError(f"{check.file}: {check.problem}; not playing this bag")
    first: dict[tuple[str, int], int] = {}
    last: dict[tuple[str, int], int] = {}
    summary_at: dict[tuple[str, int], int] = {}
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            topics: dict[str, tuple[str, list]] = {}
            for c in reader.connections:
                if c.topic in topics and topics[c.topic][0] != c.msgtype:
                    raise PlayError(f"{path}: topic {c.topic} holds two types, {topics[c.topic][0]} and {c.msgtype}")
                offers = list(getattr(c.ext, "offered_qos_profiles", None) or [])
                topics[c.topic] = (c.msgtype, topics.get(c.topic, ("", []))[1] + offers)
            empty = reader.message_count == 0
            start_ns, end_ns = (0, 0) if empty else (reader.start_time, reader.end_time - 1)
            wanted = [c for c in reader.connections if c.msgtype in (TRANSITION_TYPE, SUMMARY_TYPE)]
            # An empty connection list would mean "every connection" to rosbags.
            for connection, t, raw in reader.messages(connections=wanted) if episodes and wanted else ():
                msg = reader.deserialize(raw, connection.msgtype)
                if connection.msgtype == TRANSITION_TYPE:
                    key = (connection.topic, int(msg.episode_id))
                    first.setdefault(key, t)
                    last[key] = t
                else:
                    summary_at[(_namespace(connection.topic), int(msg.episode_id))] = t
    except BagError:
        raise
    except Exception as error:  # noqa: BLE001 - rosbags raises many types; name the file
        raise BagError(f"{path}: cannot read the bag ({type(error).__name__}: {error})") from None
    times = {key: (t0, max(last[key], summary_at.get((_namespace(key[0]), key[1]), last[key])))
             for key, t0 in first.items()}
    return _BagTopics(path, topics, start_ns, end_ns, empty, times)


def episode_spans(bag: _BagTopics,
                  keep: Callable[[RecordedEpisode], bool]) -> tuple[tuple[tuple[int, int], ...], frozenset]:
    """The spans of the bag's kept episodes (see the module docstring) and their (topic, episode id)."""
    contents = read_bag(bag.path)
    kept = frozenset((e.topic, e.episode_id) for e in contents.episodes if keep(e))
    by_topic: dict[str, list[tuple[int, int, tuple[str, int]]]] = {}
    for key, (t0, end) in bag.episode_times.items():
        by_topic.setdefault(key[0], []).append((t0, end, key))
    spans = []
    for episodes in by_topic.values():
        episodes.sort()
        previous_end = bag.start_ns - 1
        for i, (_, end, key) in enumerate(episodes):
            lo = previous_end + 1
            hi = bag.end_ns if i == len(episodes) - 1 else end
            if key in kept and lo <= hi:
                spans.append((lo, hi))
            previous_end = max(previous_end, end)
    return merge_spans(spans), kept


def make_plan(paths: Sequence[str | Path], topics: Sequence[str] = (), remaps: Sequence[tuple[str, str]] = (),
              keep: Callable[[RecordedEpisode], bool] | None = None) -> Plan:
    """Plan a replay of the bags at ``paths`` (see the module docstring).

    Args:
        topics: recorded topics to publish (fully qualified); empty = every topic.
        remaps: ``(recorded topic, published topic)`` pairs.
        keep: the episode filter; None plays everything.
    Raises:
        BagError / PlayError: no bag at a path, a bag that cannot be read, a topic or remap
            naming no recorded topic, two types on one published topic, nothing kept.
    """
    bags = [_inspect(p, episodes=keep is not None) for p in find_bags(paths)]
    recorded: dict[str, tuple[str, list]] = {}
    for bag in bags:
        for topic, (msgtype, offers) in bag.topics.items():
            if topic in recorded and recorded[topic][0] != msgtype:
                raise PlayError(f"topic {topic} is {recorded[topic][0]} in one bag and {msgtype} in {bag.path}; "
                                "play them separately")
            recorded[topic] = (msgtype, recorded.get(topic, ("", []))[1] + offers)
    available = ", ".join(sorted(recorded)) or "none"
    selected = list(dict.fromkeys(topics)) or sorted(recorded)
    for topic in selected:
        if topic not in recorded:
            raise PlayError(f"--topics: no topic {topic} in the bags (they hold: {available})")
    names = {t: t for t in selected}
    for old, new in remaps:
        if old not in recorded:
            raise PlayError(f"--remap {old}:={new}: no topic {old} in the bags (they hold: {available})")
        if old not in names:
            raise PlayError(f"--remap {old}:={new}: {old} is not among the topics played (--topics)")
        names[old] = new
    outputs: dict[str, Output] = {}
    for new in sorted(set(names.values())):
        sources = tuple(t for t in selected if names[t] == new)
        types = sorted({recorded[t][0] for t in sources})
        if len(types) > 1:
            raise PlayError(f"{', '.join(sources)} would all be published on {new} but have different types "
                            f"({', '.join(types)})")
        qos = qos_from_offers([o for t in sources for o in recorded[t][1]])
        output = Output(new, types[0], qos, sources)
        outputs.update({t: output for t in sources})

    plans, offset, kept_total = [], 0.0, 0
    for bag in bags:
        if bag.empty or not any(t in outputs for t in bag.topics):
            continue
        if keep is None:
            spans, kept = ((bag.start_ns, bag.end_ns),), None
        else:
            spans, kept = episode_spans(bag, keep)
            kept_total += len(kept)
            if not kept:
                continue
        plan = BagPlan(bag.path, bag.start_ns, bag.end_ns, spans, kept, offset)
        plans.append(plan)
        offset += plan.length_s
    if keep is not None and not kept_total:
        raise PlayError(f"no episode in {', '.join(map(str, paths))} matches the filters")
    if not plans:
        raise PlayError(f"nothing to play: no message on the selected topics in {', '.join(map(str, paths))}")
    return Plan(tuple(plans), outputs, None if keep is None else kept_total)


# --------------------------------------------------------------------------- messages in order


@dataclass(frozen=True)
class Item:
    """One message to publish."""

    output: Output
    stamp_ns: int        # recorded time
    at_s: float          # its place in a pass (played seconds; the playhead divides by the rate)
    data: bytes          # the serialized message, as recorded
    bag_index: int


def pass_items(plan: Plan) -> Iterator[Item]:
    """One pass over the plan: every message to publish, in recorded order, bag after bag."""
    from rosbags.highlevel import AnyReader

    for index, bag in enumerate(plan.bags):
        summaries = None if bag.kept is None else {(_namespace(t), i) for t, i in bag.kept}
        try:
            with AnyReader([bag.path], default_typestore=typestore()) as reader:
                wanted = [c for c in reader.connections if c.topic in plan.outputs]
                for connection, t, raw in reader.messages(connections=wanted):
                    if bag.kept is not None:
                        if connection.msgtype == TRANSITION_TYPE:
                            episode_id = int(reader.deserialize(raw, connection.msgtype).episode_id)
                            if (connection.topic, episode_id) not in bag.kept:
                                continue
                        elif connection.msgtype == SUMMARY_TYPE:
                            episode_id = int(reader.deserialize(raw, connection.msgtype).episode_id)
                            if (_namespace(connection.topic), episode_id) not in summaries:
                                continue
                        elif not any(lo <= t <= hi for lo, hi in bag.spans):
                            continue
                    yield Item(plan.outputs[connection.topic], t, bag.offset_s + played_s(bag.spans, t),
                               bytes(raw), index)
        except BagError:
            raise
        except Exception as error:  # noqa: BLE001 - rosbags raises many types; name the file
            raise BagError(f"{bag.path}: cannot read the bag ({type(error).__name__}: {error})") from None


class ReadAhead:
    """``items``, read by a background thread up to ``limit_bytes`` of messages ahead of the loop.

    Opening a bag takes a while (rosbags parses its metadata in pure Python): read ahead, the next
    bag is open before the current one has played, and its first messages go out on time. An error
    of the reader is raised here, after the messages read before it."""

    def __init__(self, items: Iterator[Item], limit_bytes: int = READ_AHEAD_BYTES):
        self._items, self._limit = items, limit_bytes
        self._buffer: deque[Item] = deque()
        self._bytes, self._done, self._stop = 0, False, False
        self._error: BaseException | None = None
        self._cond = threading.Condition()
        threading.Thread(target=self._produce, name="dac_bag_play_reader", daemon=True).start()

    def _produce(self) -> None:
        try:
            for item in self._items:
                with self._cond:
                    while self._bytes >= self._limit and not self._stop:
                        self._cond.wait(0.1)
                    if self._stop:
                        return
                    self._buffer.append(item)
                    self._bytes += len(item.data)
                    self._cond.notify_all()
        except Exception as error:  # noqa: BLE001 - handed to the consumer, which raises it
            with self._cond:
                self._error = error
        finally:
            with self._cond:
                self._done = True
                self._cond.notify_all()

    def __iter__(self) -> Iterator[Item]:
        try:
            while True:
                with self._cond:
                    while not self._buffer and not self._done:
                        self._cond.wait(0.1)
                    if not self._buffer:
                        if self._error is not None:
                            raise self._error
                        return
                    item = self._buffer.popleft()
                    self._bytes -= len(item.data)
                    self._cond.notify_all()
                yield item
        finally:
            with self._cond:
                self._stop = True
                self._cond.notify_all()


def read_pass(plan: Plan) -> Iterator[Item]:
    """One pass over the plan, read ahead (:class:`ReadAhead`)."""
    return iter(ReadAhead(pass_items(plan)))


# --------------------------------------------------------------------------- when


class Playhead:
    """The replay's position in played seconds, against a monotonic clock ``now`` (s).

    Running, it advances ``rate`` played seconds per second; paused, it holds."""

    def __init__(self, rate: float, now: Callable[[], float], paused: bool = False):
        self.rate, self._now, self.paused = float(rate), now, paused
        self._origin_s, self._origin_wall = 0.0, now()

    def position(self) -> float:
        if self.paused:
            return self._origin_s
        return self._origin_s + (self._now() - self._origin_wall) * self.rate

    def pause(self) -> None:
        if not self.paused:
            self._origin_s, self.paused = self.position(), True

    def resume(self) -> None:
        if self.paused:
            self._origin_wall, self.paused = self._now(), False

    def jump(self, position_s: float) -> None:
        self._origin_s, self._origin_wall = float(position_s), self._now()

    def due_in(self, at_s: float) -> float | None:
        """Seconds until the playhead reaches ``at_s`` (0 when it has); None while paused."""
        if self.paused:
            return None
        return max(0.0, (at_s - self.position()) / self.rate)


@dataclass
class Progress:
    """Where a replay is, for the progress line."""

    pass_index: int
    bag_index: int
    bags: int
    bag: Path
    position_s: float    # played seconds into the pass
    length_s: float      # of a pass
    published: int
    paused: bool


@dataclass
class Summary:
    """What a replay published."""

    counts: dict[str, int]        # published topic -> messages
    types: dict[str, str]         # published topic -> type
    wall_s: float
    passes: int                   # complete passes over the bags
    interrupted: bool

    @property
    def published(self) -> int:
        return sum(self.counts.values())

    def lines(self) -> list[str]:
        end = "interrupted" if self.interrupted else "done"
        loops = f", {self.passes} complete passes" if self.passes != 1 else ""
        head = f"{end}: {self.published} messages in {self.wall_s:.2f} s{loops}"
        width = max((len(t) for t in self.counts), default=0)
        return [head] + [f"  {topic:<{width}}  {self.types[topic]:<32} {count}"
                         for topic, count in sorted(self.counts.items())]


class Replay:
    """Publishes a plan's messages at their times, with pause, step, loop, /clock and progress.

    What touches ROS comes in as callables: ``publish(item)``; ``wait(seconds)``, which serves the
    ROS callbacks (the pause and step requests that call :meth:`set_paused` and :meth:`step`) for
    at most that long and may raise KeyboardInterrupt (Ctrl-C ends the replay with its summary);
    ``clock(stamp_ns)`` publishes /clock; ``progress(Progress)``.
    """

    def __init__(self, plan: Plan, options: PlayOptions, publish: Callable[[Item], None],
                 wait: Callable[[float], None], now: Callable[[], float] = time.monotonic,
                 clock: Callable[[int], None] | None = None, progress: Callable[[Progress], None] | None = None,
                 items: Callable[[Plan], Iterator[Item]] = read_pass):
        self.plan, self.options = plan, options
        self._publish, self._wait, self._now, self._clock, self._progress = publish, wait, now, clock, progress
        self._items = items
        self.head = Playhead(options.rate, now, paused=options.start_paused)
        self.pending: Item | None = None
        self._pending_at = 0.0
        self._step_requested = False
        self._last: tuple[int, float] | None = None    # (stamp_ns, position) of the last message published
        self._next_clock = self._next_service = self._next_progress = 0.0
        self._pass_index = 0
        self._bag_index = -1
        self.counts: dict[str, int] = {}

    # ------------------------------------------------------------------ requests (from ROS callbacks)

    def set_paused(self, paused: bool) -> str:
        if paused:
            self.head.pause()
            return f"paused at {self.head.position():.3f} s"
        self.head.resume()
        return "playing"

    def step(self) -> tuple[bool, str]:
        """While paused: publish the next message now. Returns (accepted, what happens)."""
        if not self.head.paused:
            return False, "not paused: pause first (~/pause true)"
        if self.pending is None:
            return False, "no message left to publish"
        self._step_requested = True
        return True, f"publishing {self.pending.output.name} recorded at {self.pending.stamp_ns * 1e-9:.6f} s"

    # ------------------------------------------------------------------ the loop

    def run(self) -> Summary:
        start = self._now()
        passes, interrupted = 0, False
        try:
            while True:
                offset = self._pass_index * self.plan.length_s
                for item in self._items(self.plan):
                    self._wait_for(item, offset + item.at_s)
                    self._publish(item)
                    self.counts[item.output.name] = self.counts.get(item.output.name, 0) + 1
                    self._last = (item.stamp_ns, offset + item.at_s)
                self.pending = None
                passes += 1
                if not self.options.loop:
                    break
                self._pass_index += 1
        except KeyboardInterrupt:
            interrupted = True
        self._report(force=True)
        types = {o.name: o.msgtype for o in self.plan.publishers()}
        return Summary(dict(self.counts), {t: types[t] for t in self.counts}, self._now() - start, passes, interrupted)

    def _wait_for(self, item: Item, at_s: float) -> None:
        self.pending, self._pending_at = item, at_s
        if item.bag_index != self._bag_index:
            self._bag_index = item.bag_index
            self._report(force=True)
        while True:
            now = self._now()
            self._tick_clock(now, item)
            self._report()
            if self._step_requested:
                self._step_requested = False
                self.head.jump(at_s)
                return
            due = self.head.due_in(at_s)
            if due is not None and due <= DUE_TOLERANCE_S:
                if now >= self._next_service:  # keep serving pause and step requests during a burst
                    self._next_service = now + SERVICE_PERIOD_S
                    self._wait(0.0)
                    if self.head.paused:
                        continue
                return
            timeout = SERVICE_PERIOD_S if due is None else min(due, SERVICE_PERIOD_S)
            if self._clock is not None:
                timeout = min(timeout, max(0.0, self._next_clock - now))
            self._next_service = now + SERVICE_PERIOD_S
            self._wait(timeout)

    def _tick_clock(self, now: float, item: Item) -> None:
        if self._clock is None or now < self._next_clock:
            return
        self._next_clock = now + 1.0 / self.options.clock_hz
        if self._last is None:
            stamp = item.stamp_ns
        else:
            last_stamp, last_at = self._last
            stamp = last_stamp + int(max(0.0, self.head.position() - last_at) * 1e9)
            if item.stamp_ns >= last_stamp:
                stamp = min(stamp, item.stamp_ns)
        self._clock(stamp)

    def _report(self, force: bool = False) -> None:
        if self._progress is None or self.pending is None:
            return
        now = self._now()
        if not force and now < self._next_progress:
            return
        self._next_progress = now + PROGRESS_PERIOD_S
        item = self.pending
        # Where the replay is: the playhead, or the message it waits to publish when running late.
        position = min(self.head.position(), self._pending_at) - self._pass_index * self.plan.length_s
        self._progress(Progress(self._pass_index, item.bag_index, len(self.plan.bags),
                                self.plan.bags[item.bag_index].path, max(0.0, position), self.plan.length_s,
                                sum(self.counts.values()), self.head.paused))


def wait_for_subscribers(waits: dict[str, int], matched: Callable[[str], int], wait: Callable[[float], None],
                         timeout_s: float, report: Callable[[str], None],
                         now: Callable[[], float] = time.monotonic) -> None:
    """Wait until every topic of ``waits`` has that many matched subscribers; PlayError after ``timeout_s``."""
    deadline, next_report = now() + timeout_s, 0.0
    while True:
        missing = {t: (n, matched(t)) for t, n in waits.items() if matched(t) < n}
        if not missing:
            return
        text = ", ".join(f"{have} of {n} on {t}" for t, (n, have) in sorted(missing.items()))
        if now() >= deadline:
            raise PlayError(f"--wait-for-subscribers: only {text} matched within {timeout_s:g} s "
                            "(is the subscriber running, on this ROS_DOMAIN_ID, with a compatible QoS?)")
        if now() >= next_report:
            report(f"waiting for subscribers: {text} matched")
            next_report = now() + WAIT_REPORT_PERIOD_S
        wait(SERVICE_PERIOD_S)


class ProgressPrinter:
    """On a terminal one line, rewritten in place; otherwise a line per bag (and per pass)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stdout
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_bag: tuple[int, int] | None = None
        self._open_line = False

    def __call__(self, p: Progress) -> None:
        where = f"[{p.bag_index + 1}/{p.bags}] {p.bag}"
        loop = f" pass {p.pass_index + 1}" if p.pass_index else ""
        if self.tty:
            state = " paused" if p.paused else ""
            self.stream.write(f"\r\x1b[K{where}{loop}  {p.position_s:.1f}/{p.length_s:.1f} s  "
                              f"{p.published} published{state}")
            self._open_line = True
        elif self._last_bag != (p.pass_index, p.bag_index):
            self.stream.write(f"{where}{loop}  at {p.position_s:.1f} of {p.length_s:.1f} s\n")
        self._last_bag = (p.pass_index, p.bag_index)
        self.stream.flush()

    def line(self, text: str) -> None:
        """A line of its own (the summary, a warning)."""
        if self._open_line:
            self.stream.write("\n")
            self._open_line = False
        self.stream.write(text + "\n")
        self.stream.flush()


# --------------------------------------------------------------------------- the command


def add_play_command(subparsers) -> None:
    """Register ``dac_bag play`` on ``dac_bag``'s subcommands."""
    from dac_ros.bags.filters import add_episode_filters

    play = subparsers.add_parser(
        "play", help="publish recorded topics as recorded (rate, topics, remaps, loop, pause, /clock)",
        description="Publish bags' topics with their recorded types, QoS, order and timing. Bags play back "
                    "to back; the node (dac_bag_play) has ~/pause (std_srvs/SetBool) and ~/step "
                    "(std_srvs/Trigger: while paused, publish the next message).")
    play.add_argument("paths", nargs="+", help="bags, session directories or globs")
    play.add_argument("--rate", default="1.0", help="playback speed factor (2 = twice as fast); default 1")
    play.add_argument("--topics", nargs="+", action="extend", default=[], metavar="TOPIC",
                      help="play only these recorded topics (default: all)")
    play.add_argument("--remap", nargs="+", action="extend", default=[], metavar="OLD:=NEW",
                      help="publish recorded topic OLD as NEW, e.g. /transition:=/demonstrations")
    play.add_argument("--loop", action="store_true", help="start again after the last bag, until Ctrl-C")
    play.add_argument("--start-paused", action="store_true",
                      help="start paused: ~/pause false resumes, ~/step publishes one message")
    play.add_argument("--clock", nargs="?", const=str(DEFAULT_CLOCK_HZ), default=None, metavar="HZ",
                      help=f"publish /clock (rosgraph_msgs/Clock) from the recorded time, HZ times a second "
                           f"(default {DEFAULT_CLOCK_HZ:g})")
    play.add_argument("--wait-for-subscribers", action="append", default=[], metavar="TOPIC=N",
                      help="before the first message, wait until N subscribers matched TOPIC (a published "
                           "name, after --remap, or /clock); repeatable")
    play.add_argument("--wait-timeout", default=str(DEFAULT_WAIT_TIMEOUT_S), metavar="S",
                      help="give up waiting for subscribers after S seconds (exit 1); "
                           f"default {DEFAULT_WAIT_TIMEOUT_S:g}")
    add_episode_filters(play)
    play.set_defaults(func=cmd_play)


def _episode_filter(args) -> Callable[[RecordedEpisode], bool] | None:
    from dac_ros.bags.filters import filters_active, keep_episode

    return (lambda episode: keep_episode(episode, args)) if filters_active(args) else None


def plan_from_args(args) -> tuple[Plan, PlayOptions]:
    """Check every option, then plan; PlayError / BagError name what is wrong."""
    rate = positive_number(args.rate, "--rate")
    clock_hz = positive_number(args.clock, "--clock") if args.clock is not None else 0.0
    wait_timeout = positive_number(args.wait_timeout, "--wait-timeout")
    topics = [topic_name(t, "--topics: topic") for t in args.topics]
    remaps = [parse_remap(r) for r in args.remap]
    olds = [old for old, _ in remaps]
    if len(set(olds)) != len(olds):
        raise PlayError("--remap: a topic is remapped twice")
    waits: dict[str, int] = {}
    for text in args.wait_for_subscribers:
        topic, count = parse_wait(text)
        waits[topic] = count
    plan = make_plan(args.paths, topics, remaps, _episode_filter(args))
    published = {o.name for o in plan.publishers()}
    if clock_hz and CLOCK_TOPIC in published:
        raise PlayError(f"--clock: the bags hold {CLOCK_TOPIC} too; leave it out with --topics, or drop --clock")
    if clock_hz:
        published.add(CLOCK_TOPIC)
    for topic in waits:
        if topic not in published:
            hint = " (name the published topic, after --remap)" if topic in plan.outputs else ""
            raise PlayError(f"--wait-for-subscribers: {topic} is not published{hint}; published: "
                            f"{', '.join(sorted(published))}")
    return plan, PlayOptions(rate=rate, loop=args.loop, start_paused=args.start_paused, clock_hz=clock_hz,
                             waits=waits, wait_timeout_s=wait_timeout)


def cmd_play(args) -> int:
    plan, options = plan_from_args(args)
    from dac_ros.bag_player import play

    return play(plan, options)
