"""dac_bag play without a ROS graph: options, which messages, in which order, at which time; pause, step, loop."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from dac_ros import bag_cli
from dac_ros.bags import BagError
from dac_ros.bag_play import (BagPlan, Item, Output, Plan, PlayError, PlayOptions, ProgressPrinter, QosSpec, Replay,
                              make_plan, merge_spans, parse_remap, parse_wait, pass_items, played_s, positive_number,
                              qos_from_offers, topic_name, wait_for_subscribers)
from replay.scripted_bags import bag_messages, failed, qos, scripted_episodes, write_recording, write_session

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def episodes():
    return scripted_episodes(4, seed=3)


# --------------------------------------------------------------------------- options


def test_topic_names_remaps_waits_and_numbers_are_checked():
    assert topic_name("demonstrations") == "/demonstrations"
    assert parse_remap("/transition:=demonstrations") == ("/transition", "/demonstrations")
    assert parse_wait("/sim0/transition=2") == ("/sim0/transition", 2)
    assert positive_number("2.5", "--rate") == 2.5
    for bad in ("/transition", "/transition:=", ":=/x", "/a:=/b c", "/a:=/1b"):
        with pytest.raises(PlayError, match="--remap"):
            parse_remap(bad)
    for bad in ("/x", "/x=0", "/x=-1", "/x=two", "=1"):
        with pytest.raises(PlayError, match="--wait-for-subscribers"):
            parse_wait(bad)
    for bad in ("0", "-1", "abc", "nan", "inf", ""):
        with pytest.raises(PlayError, match="--rate"):
            positive_number(bad, "--rate")
    for bad in ("", "/", "a//b", "/a/", "~/x", "/a b", "/9lives"):
        with pytest.raises(PlayError, match="not a topic name"):
            topic_name(bad)


def test_qos_follows_the_recorded_offers():
    assert qos_from_offers([]) == QosSpec(reliable=True, transient_local=False, depth=100)
    assert qos_from_offers([qos(depth=10)]) == QosSpec(True, False, 100)          # volatile: at least 100
    assert qos_from_offers([qos(depth=500)]) == QosSpec(True, False, 500)
    assert qos_from_offers([qos(), qos(reliable=False)]) == QosSpec(False, False, 100)
    assert qos_from_offers([qos(transient_local=True, depth=1)]) == QosSpec(True, True, 1)  # latched keeps its depth
    assert qos_from_offers([qos(transient_local=True), qos()]).transient_local is False
    from rosbags.interfaces import QosHistory

    assert qos_from_offers([qos()._replace(history=QosHistory.KEEP_ALL)]).depth == 0


def test_qos_recorded_by_the_project_writer_is_replayed(tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Bool

    from dac_ros.bags import EpisodeBagWriter, TopicQos

    writer = EpisodeBagWriter(tmp_path / "b")
    data = serialize_message(Bool(data=True))
    writer.write("/latched", "std_msgs/msg/Bool", 1, data, qos=TopicQos(durability="transient_local", depth=1))
    writer.write("/lossy", "std_msgs/msg/Bool", 2, data, qos=TopicQos(reliability="best_effort", depth=5))
    writer.write("/plain", "std_msgs/msg/Bool", 3, data)
    writer.close()
    by_name = {o.name: o.qos for o in make_plan([tmp_path / "b"]).publishers()}
    assert by_name == {"/latched": QosSpec(True, True, 1), "/lossy": QosSpec(False, False, 100),
                       "/plain": QosSpec(True, False, 100)}


def test_a_damaged_bag_is_refused(tmp_path, episodes):
    [path] = write_session(tmp_path / "s", episodes[:1])
    data = next(path.glob("*.mcap"))
    raw = bytearray(data.read_bytes())
    raw[len(raw) // 2] ^= 0x40
    data.write_bytes(bytes(raw))
    with pytest.raises(BagError, match="not playing this bag"):
        make_plan([path])


def test_spans_and_the_played_timeline():
    assert merge_spans([(5, 9), (0, 3), (4, 4), (20, 30), (25, 26)]) == ((0, 9), (20, 30))
    spans = ((0, 10), (20, 30))
    assert [played_s(spans, t) * 1e9 for t in (0, 5, 10, 15, 20, 25, 30)] == pytest.approx([0, 5, 10, 10, 10, 15, 20])


# --------------------------------------------------------------------------- the plan


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_session_plays_every_message_in_recorded_order_bag_after_bag(tmp_path, episodes, storage):
    paths = write_session(tmp_path / "s", episodes, storage=storage)
    plan = make_plan([tmp_path / "s"])
    assert [b.path for b in plan.bags] == paths and plan.kept_episodes is None
    items = list(pass_items(plan))
    expected = [(i, topic, t, data) for i, p in enumerate(paths) for topic, t, data in bag_messages(p)]
    assert [(it.bag_index, it.output.name, it.stamp_ns, it.data) for it in items] == expected
    # Each bag on its own timeline, the next starting where the last ended.
    offset = 0.0
    for i, path in enumerate(paths):
        own = [it for it in items if it.bag_index == i]
        start = own[0].stamp_ns
        assert [it.at_s for it in own] == pytest.approx([offset + (it.stamp_ns - start) * 1e-9 for it in own])
        offset += (own[-1].stamp_ns - start) * 1e-9
    assert plan.length_s == pytest.approx(offset)
    assert all(o.qos == QosSpec() for o in plan.publishers())  # no profiles recorded: the defaults


def test_topics_and_remaps_choose_what_is_published_and_as_what(tmp_path, episodes):
    write_session(tmp_path / "s", episodes[:2])
    plan = make_plan([tmp_path / "s"], topics=["/transition"], remaps=[("/transition", "/demonstrations")])
    assert [(o.name, o.msgtype, o.recorded) for o in plan.publishers()] == [
        ("/demonstrations", "dac_msgs/msg/Transition", ("/transition",))]
    items = list(pass_items(plan))
    assert {it.output.name for it in items} == {"/demonstrations"}
    assert len(items) == sum(len(e["actions"]) for e in episodes[:2])
    with pytest.raises(PlayError, match="--topics: no topic /nope in the bags .*/transition"):
        make_plan([tmp_path / "s"], topics=["/nope"])
    with pytest.raises(PlayError, match="--remap /nope:=/x: no topic /nope"):
        make_plan([tmp_path / "s"], remaps=[("/nope", "/x")])
    with pytest.raises(PlayError, match="not among the topics played"):
        make_plan([tmp_path / "s"], topics=["/transition"], remaps=[("/delta_twist_cmds", "/x")])
    with pytest.raises(PlayError, match="different types"):
        make_plan([tmp_path / "s"], remaps=[("/transition", "/x"), ("/delta_twist_cmds", "/x")])


def test_filters_drop_whole_recorder_bags_and_close_the_gap(tmp_path, episodes):
    eps = [episodes[0], failed(episodes[1], 6), episodes[2]]
    paths = write_session(tmp_path / "s", eps)
    args = bag_cli.build_parser().parse_args(["play", str(tmp_path / "s"), "--successful"])
    from dac_ros.bag_play import _episode_filter

    plan = make_plan([tmp_path / "s"], keep=_episode_filter(args))
    assert [b.path for b in plan.bags] == [paths[0], paths[2]] and plan.kept_episodes == 2
    items = list(pass_items(plan))
    expected = [(topic, data) for p in (paths[0], paths[2]) for topic, _, data in bag_messages(p)]
    assert [(it.output.name, it.data) for it in items] == expected
    first_of_third = next(it for it in items if it.bag_index == 1)
    assert first_of_third.at_s == pytest.approx(plan.bags[0].length_s)
    short = bag_cli.build_parser().parse_args(["play", str(tmp_path / "s"), "--max-length", "3"])
    with pytest.raises(PlayError, match="no episode .* matches the filters"):
        make_plan([tmp_path / "s"], keep=_episode_filter(short))


def test_filters_on_a_multi_episode_recording_keep_each_episode_with_its_span(tmp_path, episodes):
    """ros2 bag record style: episode 0 cut at the start (incomplete), 1 and 3 successful, 2 failed."""
    eps = [episodes[0], episodes[1], failed(episodes[2], 7), episodes[3]]
    bag = write_recording(tmp_path / "rec", eps, cut_first=2)
    messages = bag_messages(bag)
    plan = make_plan([bag], keep=lambda e: e.success)
    assert plan.kept_episodes == 2
    items = list(pass_items(plan))

    from rclpy.serialization import deserialize_message
    from dac_msgs.msg import EpisodeSummary, Transition

    def episode_of(topic, data):
        if topic.endswith("/transition"):
            return deserialize_message(data, Transition).episode_id
        if topic.endswith("/episode_summary"):
            return deserialize_message(data, EpisodeSummary).episode_id
        return None

    # Episode k's span: after the end of episode k-1 (its summary) up to its own summary.
    ends = [t for topic, t, _ in messages if topic.endswith("/episode_summary")]
    spans = [(ends[k - 1] + 1, ends[k]) for k in (1, 3)]
    spans[-1] = (spans[-1][0], messages[-1][1])
    expected = [(topic, data) for topic, t, data in messages
                if episode_of(topic, data) in (1, 3) or (episode_of(topic, data) is None
                                                         and any(lo <= t <= hi for lo, hi in spans))]
    assert [(it.output.name, it.data) for it in items] == expected
    assert {episode_of(it.output.name, it.data) for it in items} == {1, 3, None}
    assert sum(it.output.name == "/status" for it in items) == 2   # the status lines of episodes 1 and 3
    # The dropped episode's span takes no time: episode 3 starts where episode 1 ended.
    kept_len = sum(hi - lo for lo, hi in spans) * 1e-9
    assert plan.length_s == pytest.approx(kept_len)
    assert [it.at_s for it in items] == sorted(it.at_s for it in items)
    # QoS from the recorded offers: /status was best effort.
    by_name = {o.name: o.qos for o in plan.publishers()}
    assert by_name["/status"] == QosSpec(False, False, 100) and by_name["/sim0/transition"] == QosSpec(True, False, 100)


def test_reading_ahead_keeps_the_order_and_passes_errors_on():
    from dac_ros.bag_play import ReadAhead

    output = Output("/x", "std_msgs/msg/String", QosSpec(), ("/x",))
    items = [Item(output, i, float(i), bytes(100), 0) for i in range(50)]
    assert list(ReadAhead(iter(items), limit_bytes=250)) == items

    def broken():
        yield from items[:3]
        raise BagError("bag: cannot read the bag")

    got = []
    with pytest.raises(BagError, match="cannot read"):
        for item in ReadAhead(broken(), limit_bytes=250):
            got.append(item)
    assert got == items[:3]


# --------------------------------------------------------------------------- when: a fake clock


class FakeTime:
    def __init__(self):
        self.t = 100.0
        self.events: list[tuple[float, object]] = []   # (time, callable) run by wait once due

    def now(self) -> float:
        return self.t

    def wait(self, seconds: float) -> None:
        self.t += seconds
        while self.events and self.events[0][0] <= self.t:
            self.events.pop(0)[1]()


def toy_plan(times_s: list[float]):
    """One bag of messages on /x at ``times_s``; returns the plan and its items function."""
    output = Output("/x", "std_msgs/msg/String", QosSpec(), ("/x",))
    end = int(max(times_s) * 1e9)
    plan = Plan((BagPlan(Path("bag"), 0, end, ((0, end),), None, 0.0),), {"/x": output}, None)

    def items(_plan):
        for i, at in enumerate(times_s):
            yield Item(output, int(at * 1e9), at, bytes([i]), 0)
    return plan, items


def run_replay(times_s, options, events=(), clock=None):
    fake = FakeTime()
    plan, items = toy_plan(times_s)
    published: list[tuple[float, int]] = []
    replay = Replay(plan, options, lambda item: published.append((fake.t, item.data[0])), fake.wait, now=fake.now,
                    clock=clock, items=items)
    start = fake.t
    fake.events = sorted(((start + t, (lambda f=f: f(replay))) for t, f in events), key=lambda e: e[0])
    summary = replay.run()
    return [(t - start, i) for t, i in published], summary


def test_messages_go_out_at_their_recorded_times_divided_by_the_rate():
    times = [0.0, 0.1, 0.25, 0.25, 1.0]
    for rate in (1.0, 4.0):
        published, summary = run_replay(times, PlayOptions(rate=rate))
        assert [i for _, i in published] == [0, 1, 2, 3, 4]
        assert [t for t, _ in published] == pytest.approx([t / rate for t in times], abs=1e-9)
        assert summary.counts == {"/x": 5} and summary.passes == 1 and not summary.interrupted


def test_pause_holds_the_playhead_and_resume_continues_from_it():
    times = [0.0, 0.5, 1.0, 1.5]
    events = [(0.6, lambda r: r.set_paused(True)), (3.0, lambda r: r.set_paused(False))]
    published, _ = run_replay(times, PlayOptions(), events)
    # Paused at 0.6 for 2.4 s: the messages after it come 2.4 s late, none while paused.
    assert [t for t, _ in published] == pytest.approx([0.0, 0.5, 3.4, 3.9], abs=0.06)
    assert not any(0.6 < t < 3.0 for t, _ in published)


def test_start_paused_then_step_publishes_one_message_at_a_time():
    times = [0.0, 1.0, 2.0, 3.0]
    answers = []
    events = [(5.0, lambda r: answers.append(r.step())), (6.0, lambda r: answers.append(r.step())),
              (10.0, lambda r: r.set_paused(False))]
    published, _ = run_replay(times, PlayOptions(start_paused=True), events)
    assert [round(t, 1) for t, _ in published[:2]] == [5.0, 6.0]
    assert answers[0][0] and "recorded at 0.000000 s" in answers[0][1]
    # Stepping moved the playhead to the second message (1.0): the rest follow from there.
    assert [t for t, _ in published[2:]] == pytest.approx([11.0, 12.0], abs=0.06)
    plan, items = toy_plan(times)
    running = Replay(plan, PlayOptions(), lambda item: None, lambda s: None, items=items)
    assert running.step()[0] is False


def test_loop_repeats_passes_until_interrupted_and_counts_them():
    times = [0.0, 0.5, 1.0]

    def stop(_replay):
        raise KeyboardInterrupt

    published, summary = run_replay(times, PlayOptions(loop=True), events=[(2.75, stop)])
    # A pass lasts 1 s (its last message): the next pass starts there.
    assert [i for _, i in published] == [0, 1, 2, 0, 1, 2, 0, 1]
    assert [t for t, _ in published] == pytest.approx([0.0, 0.5, 1.0, 1.0, 1.5, 2.0, 2.0, 2.5], abs=1e-9)
    assert summary.interrupted and summary.passes == 2 and summary.counts == {"/x": 8}
    assert summary.lines()[0].startswith("interrupted: 8 messages")


def test_clock_follows_the_recorded_time_and_holds_while_paused():
    stamps: list[int] = []
    times = [0.0, 1.0, 2.0]
    events = [(1.2, lambda r: r.set_paused(True)), (2.2, lambda r: r.set_paused(False))]
    run_replay(times, PlayOptions(clock_hz=10.0), events, clock=stamps.append)
    seconds = np.array(stamps) * 1e-9
    assert np.all(np.diff(seconds) >= 0) and seconds[0] == 0.0 and seconds[-1] <= 2.0
    assert 25 <= len(stamps) <= 35          # 10 Hz over the 3 s the replay took (1 s of it paused)
    assert np.sum(np.isclose(seconds, 1.2, atol=0.06)) >= 8   # held while paused (1 s at 10 Hz)


def test_waiting_for_subscribers_reports_and_gives_up():
    fake = FakeTime()
    reports: list[str] = []
    counts = {"/demonstrations": 0}
    fake.events = [(fake.t + 1.0, lambda: counts.__setitem__("/demonstrations", 1))]
    wait_for_subscribers({"/demonstrations": 1}, counts.get, fake.wait, 10.0, reports.append, now=fake.now)
    assert fake.t == pytest.approx(101.0, abs=0.06) and "0 of 1 on /demonstrations" in reports[0]
    with pytest.raises(PlayError, match=r"only 1 of 2 on /demonstrations matched within 3 s"):
        wait_for_subscribers({"/demonstrations": 2}, counts.get, fake.wait, 3.0, reports.append, now=fake.now)


def test_progress_is_one_line_per_bag_off_a_terminal():
    from dac_ros.bag_play import Progress

    out = io.StringIO()
    printer = ProgressPrinter(out)
    for position in (0.0, 0.3):
        printer(Progress(0, 0, 2, Path("a"), position, 2.0, 1, False))
    printer(Progress(0, 1, 2, Path("b"), 1.0, 2.0, 5, False))
    printer.line("done")
    assert out.getvalue().splitlines() == ["[1/2] a  at 0.0 of 2.0 s", "[2/2] b  at 1.0 of 2.0 s", "done"]


# --------------------------------------------------------------------------- the command's errors


@pytest.mark.parametrize("extra, message", [
    (["--rate", "0"], "--rate '0': give a number above 0"),
    (["--rate", "fast"], "--rate 'fast'"),
    (["--remap", "/transition=/demonstrations"], "--remap '/transition=/demonstrations': write OLD:=NEW"),
    (["--topics", "/nope"], "--topics: no topic /nope in the bags"),
    (["--wait-for-subscribers", "/demonstrations"], "write TOPIC=N"),
    (["--wait-for-subscribers", "/demonstrations=1"], "/demonstrations is not published"),
    (["--remap", "/transition:=/demonstrations", "--wait-for-subscribers", "/transition=1"],
     "name the published topic, after --remap"),
    (["--clock", "0"], "--clock '0'"),
    (["--wait-for-subscribers", "/clock=1"], "/clock is not published"),
    (["--task", "KukaPushNext-v0"], "matches the filters"),
])
def test_bad_options_are_one_line_errors_with_exit_1(tmp_path, episodes, capsys, extra, message):
    write_session(tmp_path / "s", episodes[:1])
    assert bag_cli.main(["play", str(tmp_path / "s"), *extra]) == 1
    err = capsys.readouterr().err
    assert err.startswith("dac_bag: ") and message in err and err.count("\n") == 1


def test_a_missing_bag_is_a_one_line_error(tmp_path, capsys):
    assert bag_cli.main(["play", str(tmp_path / "nothing")]) == 1
    err = capsys.readouterr().err
    assert "no rosbag2 bag there" in err and err.count("\n") == 1
