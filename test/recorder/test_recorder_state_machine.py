"""The recorder's episode state machine (dac_ros.recording) without ROS: what goes into which
bag, and when an episode is aborted instead of saved."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dac_ros.liveness import LivenessConfig, PeerGone
from dac_ros.recording import EpisodeRecording, Log, RecorderSettings, RequestReset, State

OBS = 5
TOPICS = {"transition": "/transition", "summary": "/episode_summary"}


class FakeWriter:
    def __init__(self, path: Path, store: dict):
        self.path, self.store = path, store
        self.messages: list[tuple[str, bytes]] = []
        self.qos: dict = {}
        store["open"].append(self)

    def write(self, topic, msgtype, stamp_ns, data, qos=None):
        self.messages.append((topic, bytes(data)))
        self.qos.setdefault(topic, qos)

    def close(self, metadata):
        self.store["saved"].append((self.path.name, self.messages, dict(metadata)))
        return self.path

    def discard(self):
        self.store["discarded"].append(self.path.name)


def make(tmp_path, **settings):
    store = {"open": [], "saved": [], "discarded": []}
    rec = EpisodeRecording(tmp_path, RecorderSettings(**settings), LivenessConfig(reply_timeout=1.0, step_timeout=1.0,
                                                                                   step_retries=2, peer_timeout=30.0),
                           open_writer=lambda path: FakeWriter(path, store), topics=TOPICS)
    return rec, store


def step(rec, now, episode_id, k, last=False, value=0.0, truncated=False, action=None):
    obs = np.full(OBS, float(k) + value, np.float32)
    return rec.on_transition(now, f"{episode_id}:{k}".encode(), episode_id, k, obs,
                             np.zeros(3) if action is None else action, obs + 1, last and not truncated,
                             last and truncated, 0.0)


def begin(rec, now=0.0, episode_id=7, target=1):
    """Start (auto_start on the first tick) and answer the reset."""
    outputs = rec.tick(now, sim_available=True)
    assert any(isinstance(o, RequestReset) for o in outputs)
    rec.on_reset_answer(now, True, episode_id, target, np.zeros(OBS))
    assert rec.state is State.RECORDING


def aborted(outputs):
    return [o.text for o in outputs if isinstance(o, Log) and o.key.startswith("abort")]


def test_a_whole_episode_is_saved_with_metadata_from_its_content(tmp_path):
    rec, store = make(tmp_path, operator="alice")
    begin(rec)
    for k in range(3):
        step(rec, 0.1 * k, 7, k, last=k == 2)
    assert rec.state is State.ENDING
    rec.on_summary(0.4, b"summary", 7, True, 1, 3)
    [(name, messages, meta)] = store["saved"]
    assert name == "episode_000000" and [m for _, m in messages] == [b"7:0", b"7:1", b"7:2", b"summary"]
    assert meta["length"] == 3 and meta["success"] is True and meta["target"] == 1 and meta["operator"] == "alice"
    assert meta["ended_by"] == "terminated" and rec.completed == 1 and rec.state is State.IDLE


@pytest.mark.parametrize("successful_only, done_after", [(False, 1), (True, 2)])
def test_num_episodes_counts_completed_or_only_successful_episodes(tmp_path, successful_only, done_after):
    rec, store = make(tmp_path, num_episodes=1, successful_only=successful_only)
    episodes = [(7, False), (8, True)]                  # a time-out first, then a success
    for n, (episode_id, success) in enumerate(episodes, start=1):
        begin(rec, now=10.0 * n, episode_id=episode_id)
        for k in range(2):
            step(rec, 10.0 * n + 0.1 * k, episode_id, k, last=k == 1, truncated=not success)
        rec.on_summary(10.0 * n + 0.3, b"summary", episode_id, success, 1, 2)
        assert rec.done() is (n >= done_after), n
        if rec.done():
            assert not any(isinstance(o, RequestReset) for o in rec.tick(10.0 * n + 1, sim_available=True))
            break
    saved = [meta["success"] for _, _, meta in store["saved"]]
    assert saved == [False, True][:done_after]                      # an unsuccessful episode is kept, marked


@pytest.mark.parametrize("wrong", [{"length": 22}, {"target": 0}, {"episode_return": float("nan")}])
def test_a_summary_that_does_not_describe_the_recorded_episode_is_refused_and_never_written(tmp_path, wrong):
    rec, store = make(tmp_path)
    begin(rec)                                           # episode 7, target 1
    for k in range(3):
        step(rec, 0.1 * k, 7, k, last=k == 2, truncated=True)
    summary = {"success": True, "target": 1, "length": 3, "episode_return": -1.0}
    outputs = rec.on_summary(0.3, b"wrong summary", 7, **{**summary, **wrong})
    assert rejected(outputs) == ["reject-summary"] and rec.state is State.ENDING and store["saved"] == []
    rec.on_summary(0.4, b"summary", 7, **summary)        # the simulator's own: it closes the bag
    [(_, messages, meta)] = store["saved"]
    assert [m for _, m in messages][-1] == b"summary" and b"wrong summary" not in [m for _, m in messages]
    assert meta["length"] == 3 and meta["target"] == 1 and meta["success"] is True
    assert meta["rejected_transitions_summary"] == 1


def test_without_a_summary_that_agrees_the_bag_closes_after_the_wait_with_metadata_from_its_steps(tmp_path):
    rec, store = make(tmp_path)
    begin(rec)
    for k in range(3):
        step(rec, 0.1 * k, 7, k, last=k == 2, truncated=True)
    rec.on_summary(0.3, b"summary", 7, True, 1, 22)     # refused
    outputs = rec.tick(0.3 + 1.5, sim_available=True)    # SUMMARY_WAIT_S passed
    assert any(isinstance(o, Log) and o.key == "no-summary" for o in outputs)
    [(_, messages, meta)] = store["saved"]
    assert b"summary" not in [m for _, m in messages]
    assert meta["length"] == 3 and meta["success"] is False and meta["target"] == 1


def rejected(outputs):
    return [o.key for o in outputs if isinstance(o, Log) and o.key.startswith("reject")]


def test_a_simulator_restarted_mid_episode_never_mixes_two_episodes_and_the_episode_is_aborted(tmp_path):
    rec, store = make(tmp_path)
    begin(rec, episode_id=14)
    for k in range(4):
        step(rec, 0.1 * k, 14, k)
    for k in range(3):                                  # the new simulator's first episode: refused
        assert rejected(step(rec, 0.4 + 0.1 * k, 0, k)) == ["reject-episode_id"]
    assert rec.state is State.RECORDING and store["saved"] == []
    outputs = rec.tick(0.3 + 3.1, sim_available=True)   # no good step for step_timeout x (retries + 1)
    assert aborted(outputs) and rec.aborted == {"no_step": 1}
    assert store["discarded"] == ["episode_000000"] and store["saved"] == []
    # A restart that reuses the episode id: its steps do not continue the episode, so none is taken.
    begin(rec, now=5.0, episode_id=0)
    step(rec, 5.1, 0, 0)
    step(rec, 5.2, 0, 1)
    assert rejected(step(rec, 5.3, 0, 0)) == ["reject-step_order"]
    assert rejected(step(rec, 5.4, 0, 2, value=0.5)) == ["reject-discontinuous"]
    assert rec.rejected == {"episode_id": 3, "step_order": 1, "discontinuous": 1}


def test_a_lost_transition_ends_in_an_abort_never_in_a_bag_with_a_gap(tmp_path):
    rec, store = make(tmp_path)
    begin(rec)
    step(rec, 0.0, 7, 0)
    assert rejected(step(rec, 0.1, 7, 2)) == ["reject-step_order"]
    assert rejected(step(rec, 0.2, 7, 3, last=True)) == ["reject-step_order"]
    assert aborted(rec.tick(3.1, True)) and store["saved"] == [] and rec.aborted == {"no_step": 1}


@pytest.mark.parametrize("case, reason", [("nan", "non_finite"), ("short", "shape"), ("action", "action_range"),
                                          ("duplicate", "step_order")])
def test_invalid_transitions_never_reach_the_bag_and_are_counted(tmp_path, case, reason):
    rec, store = make(tmp_path)
    begin(rec)
    step(rec, 0.0, 7, 0)
    step(rec, 0.1, 7, 1)
    if case == "nan":
        rec.on_transition(0.2, b"bad", 7, 2, np.full(OBS, np.nan), np.zeros(3), np.zeros(OBS), False, False, 0.0)
    elif case == "short":
        rec.on_transition(0.2, b"bad", 7, 2, np.zeros(OBS - 1), np.zeros(3), np.zeros(OBS), False, False, 0.0)
    elif case == "action":
        step(rec, 0.2, 7, 2, action=np.array([0.0, 7.0, 0.0]))
    else:
        step(rec, 0.2, 7, 1)
    step(rec, 0.3, 7, 2, last=True)
    rec.on_summary(0.4, b"s", 7, True, 1, 3)
    [(_, messages, meta)] = store["saved"]
    assert b"bad" not in [m for _, m in messages] and [m for _, m in messages].count(b"7:1") == 1
    assert meta["length"] == 3 and meta[f"rejected_transitions_{reason}"] == 1 and rec.rejected == {reason: 1}


def test_steps_that_overtake_the_reset_answer_are_kept_and_stale_ones_dropped(tmp_path):
    rec, store = make(tmp_path)
    rec.tick(0.0, sim_available=True)
    step(rec, 0.0, 6, 9)                                # the previous episode, still in flight
    step(rec, 0.01, 7, 0)                               # the new episode overtakes the answer
    rec.on_reset_answer(0.02, True, 7, 1, np.zeros(OBS))
    step(rec, 0.1, 7, 1, last=True)
    rec.on_summary(0.2, b"s", 7, True, 1, 2)
    [(_, messages, meta)] = store["saved"]
    assert [m for _, m in messages] == [b"7:0", b"7:1", b"s"] and meta["length"] == 2


def test_an_unanswered_reset_is_asked_again_and_a_silent_simulator_aborts_the_episode(tmp_path):
    rec, store = make(tmp_path)
    assert isinstance(rec.tick(0.0, True)[0], RequestReset)
    assert rec.tick(0.5, True) == []
    outputs = rec.tick(1.2, True)                       # reply_timeout passed: warn, then ask again
    assert [type(o).__name__ for o in outputs] == ["Log", "RequestReset"]
    rec.on_reset_answer(1.3, True, 7, 1, np.zeros(OBS))
    step(rec, 1.4, 7, 0)
    assert any(o.key == "step-timeout" for o in rec.tick(2.6, True))
    outputs = rec.tick(4.5, True)                       # step_timeout x (retries + 1) = 3 s without a step
    assert aborted(outputs) and rec.aborted == {"no_step": 1} and store["saved"] == []


def test_a_vanished_simulator_aborts_the_episode_then_ends_the_node_after_peer_timeout(tmp_path):
    rec, store = make(tmp_path)
    begin(rec)
    step(rec, 0.0, 7, 0)
    assert not aborted(rec.tick(0.5, sim_available=False))
    assert aborted(rec.tick(1.5, sim_available=False)) and rec.aborted == {"simulator_gone": 1}
    with pytest.raises(PeerGone, match="gone for 31 s"):
        rec.tick(31.0, sim_available=False)


def test_a_simulator_that_ends_the_episode_without_its_last_step_aborts_it(tmp_path):
    rec, store = make(tmp_path)
    begin(rec)
    step(rec, 0.0, 7, 0)
    assert rejected(rec.on_summary(0.1, b"s", 7, True, 1, 5)) == ["reject-summary"]   # not what was recorded
    assert aborted(rec.on_summary(0.1, b"s", 7, True, 1, 1))
    assert store["saved"] == []


def test_stop_keeps_a_cut_episode_and_discard_deletes_it(tmp_path):
    rec, store = make(tmp_path, auto_start=False)
    assert rec.tick(0.0, True) == []                    # no auto start
    ok, _, outputs = rec.start(0.0, True)
    assert ok and isinstance(outputs[0], RequestReset)
    assert rec.start(0.0, True)[0] is False             # one reset at a time
    rec.on_reset_answer(0.1, True, 3, 2, np.zeros(OBS))
    step(rec, 0.2, 3, 0)
    ok, message, _ = rec.stop(0.3, lambda episode_id, target, length: f"cut {episode_id} {length}".encode())
    assert ok and "cut episode" in message
    [(name, messages, meta)] = store["saved"]
    assert messages[-1][1] == b"cut 3 1" and meta["ended_by"] == "operator" and meta["success"] is False
    rec.start(1.0, True)
    rec.on_reset_answer(1.1, True, 4, 0, np.zeros(OBS))
    assert rec.discard()[0] and store["discarded"] == ["episode_000001"]
    assert rec.stop(2.0, lambda *a: b"")[0] is False and rec.discard()[0] is False


def test_num_episodes_ends_the_session(tmp_path):
    rec, store = make(tmp_path, num_episodes=1)
    begin(rec)
    step(rec, 0.0, 7, 0, last=True)
    rec.on_summary(0.1, b"s", 7, True, 1, 1)
    assert rec.done() and rec.tick(0.2, True) == []
