"""The demonstration recorder's episode state machine, free of ROS.

``demo_recorder`` feeds :class:`EpisodeRecording` what arrives (reset answers,
transitions, episode summaries, the teleop messages to record) and the time, and
carries out what it returns (:class:`RequestReset`, :class:`Log`). Everything that
decides what goes into a bag lives here, so it is tested without a ROS graph.

One episode, one bag::

    IDLE --start--> RESETTING --answer--> RECORDING --last step--> ENDING --summary--> saved
                       ^  (asked again after reply_timeout)  |           (or after 1 s without)
                       +---------------- aborted <-----------+

A step enters the bag only if it passes the transition check (``dac_ros.transitions.StepCheck``:
the simulator's frame, the right sizes, finite values, the action in [-1, 1], observations
within the layout's bounds) and continues the episode exactly: the reset's episode id,
the next step number, starting from the last step's observation. Nothing else is
written, rejected messages are counted, and no single message can end an episode (a
flood of bad messages cannot). The episode is *aborted* (its bag deleted, never saved as complete) when it
cannot be whole: no good step came for ``step_timeout x (step_retries + 1)`` seconds
(a step was lost, the simulator restarted or died), the simulator's reset service
vanished, or the simulator ended the episode without sending its last step. A
saved bag's metadata is derived from what was written: its length is the number of
transitions in it, its success the simulator's summary's (taken only when it describes the
episode as recorded: its id, target, length and a finite return), else the last step's.
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime, timezone
from enum import Enum
from pathlib import Path
from typing import Any, Callable

import numpy as np

from dac_ros.liveness import Awaited, LivenessConfig, PeerGone
from dac_ros.settings import documented, non_negative, one_of, positive
from dac_ros.transitions import Rejected, StepCheck, TransitionRules, check_continues

TRANSITION_TYPE = "dac_msgs/msg/Transition"
SUMMARY_TYPE = "dac_msgs/msg/EpisodeSummary"
SUMMARY_WAIT_S = 1.0
MAX_HELD = 1000


def _topic_name(value: str) -> str | None:
    return None if value and " " not in value else "must be a non-empty topic name"


def _session_name(value: str) -> str | None:
    if value == "":
        return None
    from dac_ros.bags import safe_name

    try:
        safe_name(value, "session name")
    except ValueError as error:
        return str(error)
    return None


@dataclass
class RecorderSettings:
    """The ``demo_recorder`` node's own settings (its teleop mapping is a TeleopConfig, its
    waits a LivenessConfig: the node's parameters are derived from all three)."""

    pose_topic: str = documented("controller_pose", "Controller pose topic (geometry_msgs/PoseStamped).", _topic_name)
    clutch_topic: str = documented("controller_clutch", "Clutch topic (std_msgs/Bool); motion counts only while "
                                                        "true.", _topic_name)
    control_rate: float = documented(10.0, "Command rate in Hz; set it to the simulator's control rate.", positive)
    onset_command: bool = documented(True, "When the arm is at rest and the pose moves past the deadband, send the "
                                           "command at once and count the control ticks from then (the first "
                                           "command of a motion does not wait for the tick); false: commands only "
                                           "on the fixed tick.")
    output_dir: str = documented("demos", "Directory holding recording sessions.", lambda v: None if v else
                                 "must not be empty")
    session: str = documented("", "Session name (a folder of episode bags); empty = demos_<UTC date-time>. "
                                  "An existing session is continued, never overwritten.", _session_name)
    storage: str = documented("mcap", "Bag storage: mcap or sqlite3.", one_of("mcap", "sqlite3"))
    operator: str = documented("anonymous", "Name of the person demonstrating, stored in each episode's metadata.")
    task: str = documented("", "Task for the simulator's ResetEpisode (empty = the simulator's current task).")
    num_episodes: int = documented(0, "Stop recording after this many completed episodes (0 = no limit).",
                                   non_negative)
    successful_only: bool = documented(False, "Count only successful episodes toward num_episodes (unsuccessful "
                                              "ones are still saved, marked success: false).")
    auto_start: bool = documented(True, "Start an episode as soon as the simulator is up, and the next after each "
                                        "end.")
    exit_when_done: bool = documented(False, "Shut the node down once num_episodes episodes are recorded.")
    reset_seed: int = documented(-1, "Seed of the first episode's ResetEpisode (-1 = the simulator's own stream); "
                                     "episode k uses reset_seed + k.")


class State(Enum):
    IDLE = "idle"
    RESETTING = "resetting"
    RECORDING = "recording"
    ENDING = "ending"          # the last step is in; waiting for the simulator's summary


@dataclass(frozen=True)
class RequestReset:
    """Call the simulator's reset_episode with these fields."""

    task: str
    seed: int


@dataclass(frozen=True)
class Log:
    level: str                 # info | warning | error
    key: str                   # what happened (warnings of one key are throttled)
    text: str
    throttle: bool = True      # False: always logged (an aborted episode)


Output = RequestReset | Log


@dataclass
class _Episode:
    index: int
    episode_id: int
    target: int
    check: StepCheck            # what each of its steps must satisfy
    last_obs: np.ndarray        # where the next step must start (the reset's observation, then each step's end)
    writer: Any
    started_wall: float
    started: float
    steps: int = 0
    last_step_at: float = 0.0
    ending: dict[str, Any] | None = None
    got_first_step: bool = False
    rejected: Counter = field(default_factory=Counter)
    undecodable: Counter = field(default_factory=Counter)
    topics_seen: set[str] = field(default_factory=set)
    poses_at_start: dict[str, int] = field(default_factory=dict)   # the teleop mapper's rejections by then

    def metadata(self, settings: RecorderSettings, layout_version: int, now: float, success: bool,
                 poses: dict[str, int]) -> dict[str, Any]:
        """The bag's metadata, derived from what was written (``poses``: the mapper's rejections now)."""
        assert self.ending is not None
        return {
            "task": settings.task, "operator": settings.operator, "episode_id": self.episode_id,
            "observation_layout": layout_version,
            "target": self.target, "success": bool(success), "length": self.steps,
            "ended_by": self.ending["ended_by"],
            "started_at_utc": datetime.fromtimestamp(self.started_wall, timezone.utc).isoformat(),
            "duration_s": f"{now - self.started:.3f}",
            **{f"rejected_{k}": poses.get(k, 0) - self.poses_at_start.get(k, 0) for k in poses},
            **{f"rejected_transitions_{k}": v for k, v in self.rejected.items()},
            **{f"undecodable_{k}": v for k, v in self.undecodable.items()},
        }


class EpisodeRecording:
    """Episodes of one recording session, each into its own bag (see the module docstring).

    Args:
        session_dir: the session folder (episode bags go inside).
        settings: what to record and how many.
        liveness: timeouts and retries.
        open_writer: ``path -> writer`` with ``write(topic, msgtype, stamp_ns, data)``,
            ``close(metadata) -> Path``, ``discard()`` (``dac_ros.bags.EpisodeBagWriter``).
        topics: ``{"transition": ..., "summary": ...}``: the resolved names steps are recorded under.
        pose_rejections: the teleop mapper's rejection counts so far (put into each bag's metadata).
        layout_version: the observation layout version recorded in the metadata.
        offered_qos: ``topic -> QoS`` its publisher offers (stored in the bag's metadata as rosbag2
            does), or ``None`` when unknown.
        rules: what transitions must satisfy beyond their sizes and values (their frame).
    """

    def __init__(self, session_dir: Path, settings: RecorderSettings, liveness: LivenessConfig,
                 open_writer: Callable[[Path], Any], topics: dict[str, str],
                 pose_rejections: Callable[[], dict[str, int]] = dict, layout_version: int = 0,
                 first_index: int = 0, offered_qos: Callable[[str], Any] = lambda topic: None,
                 rules: TransitionRules = TransitionRules()):
        self.session_dir, self.s, self.live, self.rules = Path(session_dir), settings, liveness, rules
        self.open_writer, self.topics = open_writer, topics
        self.pose_rejections, self.layout_version = pose_rejections, layout_version
        self.offered_qos = offered_qos
        self.state = State.IDLE
        self.index = first_index
        self.completed = 0
        self.successful = 0
        self.aborted: Counter = Counter()
        self.rejected: Counter = Counter()   # over the whole session
        self.undecodable: Counter = Counter()   # messages whose bytes did not decode, by topic key
        self.episode: _Episode | None = None
        self.held: list[tuple] = []
        self.reset_wait = Awaited()            # the reset_episode answer awaited
        self.last_id_seen: int | None = None  # the simulator's newest episode id seen in a transition
        self.sim_seen_at: float | None = None  # the simulator's service last seen available

    # ------------------------------------------------------------------ queries
    def done(self) -> bool:
        counted = self.successful if self.s.successful_only else self.completed
        return self.s.num_episodes > 0 and counted >= self.s.num_episodes

    def recording(self) -> bool:
        """Teleop messages go into the bag (an episode is open and its last step not yet in)."""
        return self.state is State.RECORDING

    # ------------------------------------------------------------------ episodes
    def start(self, now: float, sim_available: bool) -> tuple[bool, str, list[Output]]:
        """Ask for a new episode. Returns (accepted, message, outputs)."""
        if self.state is State.RESETTING:
            return False, "a reset is already under way", []
        if self.episode is not None:
            return False, "an episode is already being recorded", []
        if not sim_available:
            return False, "the simulator's reset_episode service is not available", []
        self.state, self.reset_wait, self.held = State.RESETTING, Awaited(now), []
        seed = -1 if self.s.reset_seed < 0 else self.s.reset_seed + self.index
        return True, "resetting the simulator", [RequestReset(self.s.task, seed)]

    def on_reset_answer(self, now: float, success: bool, episode_id: int, target: int, observation: Any,
                        message: str = "") -> list[Output]:
        if self.state is not State.RESETTING:
            return []
        held, self.held = self.held, []
        self.state = State.IDLE
        if not success:
            return [Log("error", "reset", f"reset_episode failed: {message or 'no answer'}")]
        obs = np.asarray(observation, dtype=np.float32).reshape(-1)
        if obs.size == 0 or not np.all(np.isfinite(obs)):
            return [Log("error", "reset", "reset_episode answered with an empty or non-finite observation")]
        from dac_kuka_sim.layout import ACTION_DIM

        check = StepCheck.for_task(self.s.task, obs.size, ACTION_DIM, self.rules.frame_id)
        try:
            check.check_observation(obs, "reset_episode's observation")
        except Rejected as error:
            return [Log("error", "reset", str(error))]
        name = f"episode_{self.index:06d}"
        writer = self.open_writer(self.session_dir / name)
        self.episode = _Episode(self.index, int(episode_id), int(target), check, obs, writer, time.time(), now,
                                last_step_at=now, poses_at_start=dict(self.pose_rejections()))
        self.state = State.RECORDING
        outputs: list[Output] = [Log("info", "start", f"recording {name}: simulator episode {episode_id}, "
                                                      f"target {target}")]
        for args in held:
            outputs += self.on_transition(*args)
        return outputs

    def on_transition(self, now: float, data: bytes, episode_id: int, step: int, observation: Any, action: Any,
                      next_observation: Any, terminated: bool, truncated: bool, reward: float,
                      frame: str | None = "world") -> list[Output]:
        if self.state is State.RESETTING:
            # The new episode's first steps can overtake the reset's answer: hold them.
            if len(self.held) < MAX_HELD:
                self.held.append((now, data, episode_id, step, observation, action, next_observation, terminated,
                                  truncated, reward, frame))
            return []
        ep = self.episode
        if self.state is not State.RECORDING or ep is None:
            self.last_id_seen = max(int(episode_id), self.last_id_seen or 0)
            return []
        try:
            obs, _, next_obs = ep.check(frame, observation, action, next_observation, reward)
        except Rejected as error:
            return self._reject(error.reason, f"rejected a transition: {error}")
        # Nothing that arrives aborts an episode by itself (a flood of bad messages must not end one): a
        # step that does not continue it exactly is refused; the liveness timeouts end an episode that
        # stopped receiving good steps (a lost step, a restarted simulator).
        if episode_id < ep.episode_id and not ep.got_first_step:
            return []  # an earlier episode's step still in flight
        try:
            check_continues(int(episode_id), int(step), obs, ep.episode_id, ep.steps, ep.last_obs)
        except Rejected as error:
            return self._reject(error.reason, f"rejected a transition: {error}")
        self._write(ep, self.topics["transition"], TRANSITION_TYPE, data)
        ep.steps += 1
        ep.got_first_step, ep.last_step_at, ep.last_obs = True, now, next_obs
        self.last_id_seen = int(episode_id)
        if terminated or truncated:
            self.state = State.ENDING
            ep.ending = {"deadline": now + SUMMARY_WAIT_S, "terminated": bool(terminated),
                         "ended_by": "terminated" if terminated else "truncated"}
        return []

    def on_summary(self, now: float, data: bytes, episode_id: int, success: bool, target: int,
                   length: int, episode_return: float = 0.0) -> list[Output]:
        """The simulator's EpisodeSummary. Only one that describes the episode as recorded is taken
        (its id, its target, as many steps as the bag holds, a finite return): in ENDING it closes
        the bag; while still RECORDING it means the simulator ended the episode without a last step
        (reset by someone else), which aborts it. Any other is refused and counted."""
        ep = self.episode
        if ep is None or episode_id != ep.episode_id or self.state not in (State.RECORDING, State.ENDING):
            return []
        wrong = [f"{what} {got}, the episode's {want}" for what, got, want in (
            ("length", length, ep.steps), ("target", target, ep.target)) if got != want]
        if not math.isfinite(episode_return):
            wrong.append(f"return {episode_return}")
        if wrong:
            return self._reject("summary", f"rejected a summary of episode {episode_id}: {', '.join(wrong)}")
        if self.state is State.RECORDING:
            return self._abort(now, "ended_early", f"the simulator ended episode {episode_id} after {length} steps "
                                                   f"without a last step (reset by someone else?)")
        self._write(ep, self.topics["summary"], SUMMARY_TYPE, data)
        assert ep.ending is not None
        ep.ending["summary"] = {"success": bool(success)}
        return self._finish(now)

    def record(self, topic: str, msgtype: str, data: bytes) -> None:
        """A teleop message (pose, clutch, command): into the bag while an episode is recording."""
        if self.state is State.RECORDING and self.episode is not None:
            self._write(self.episode, topic, msgtype, data)

    def stop(self, now: float, summary: Callable[[int, int, int], bytes]) -> tuple[bool, str, list[Output]]:
        """The operator ends the episode: keep it as a cut one. ``summary(episode_id, target, length)``
        gives the EpisodeSummary to store with it (success false), so readers know it ended."""
        ep = self.episode
        if ep is None or self.state is not State.RECORDING:
            return False, "no episode is being recorded", []
        if ep.steps == 0:
            return False, "the episode has no step yet: discard it instead", []
        self._write(ep, self.topics["summary"], SUMMARY_TYPE, summary(ep.episode_id, ep.target, ep.steps))
        ep.ending = {"terminated": False, "ended_by": "operator", "summary": {"success": False}}
        name = f"episode_{ep.index:06d}"
        return True, f"kept {name} as a cut episode", self._finish(now)

    def discard(self) -> tuple[bool, str]:
        ep = self.episode
        if ep is None:
            return False, "no episode is being recorded"
        ep.writer.discard()
        self.episode, self.state = None, State.IDLE
        return True, f"discarded episode_{ep.index:06d}"

    def close(self) -> str | None:
        """On shutdown the episode in progress is incomplete: it is discarded, never half-saved."""
        if self.episode is None:
            return None
        ok, message = self.discard()
        return message if ok else None

    # ------------------------------------------------------------------ time
    def tick(self, now: float, sim_available: bool) -> list[Output]:
        """Liveness and auto-start; raises PeerGone when the simulator has been gone for peer_timeout."""
        live = self.live
        outputs: list[Output] = []
        if sim_available:
            self.sim_seen_at = now
        elif self.sim_seen_at is not None and live.peer_timeout > 0 and now - self.sim_seen_at > live.peer_timeout:
            raise PeerGone(f"the simulator's reset_episode service has been gone for {now - self.sim_seen_at:.0f} s "
                           f"(peer_timeout {live.peer_timeout:g} s)")
        ep = self.episode
        if self.state is State.RESETTING and self.reset_wait.overdue(now, live.reply_timeout):
            self.state, self.held = State.IDLE, []
            outputs.append(Log("warning", "reset-timeout", f"no answer from reset_episode within "
                                                           f"{live.reply_timeout:g} s; asking again"))
        elif self.state is State.RECORDING and ep is not None:
            silent = now - ep.last_step_at
            if not sim_available and self.sim_seen_at is not None and now - self.sim_seen_at > live.step_timeout:
                return self._abort(now, "simulator_gone", "the simulator's reset_episode service disappeared")
            if silent > live.step_timeout * (live.step_retries + 1):
                return self._abort(now, "no_step", f"no transition for {silent:.1f} s")
            if silent > live.step_timeout:
                outputs.append(Log("warning", "step-timeout", f"no transition of episode {ep.episode_id} for "
                                                              f"{silent:.1f} s (step {ep.steps} awaited)"))
        elif self.state is State.ENDING and ep is not None and ep.ending and now > ep.ending["deadline"]:
            outputs.append(Log("warning", "no-summary", "no EpisodeSummary for the finished episode; closing it "
                                                        "without one"))
            outputs += self._finish(now)
        if self.state is State.IDLE and self.episode is None and self.s.auto_start and not self.done():
            if sim_available:
                outputs += self.start(now, sim_available)[2]
        return outputs

    def _write(self, ep: _Episode, topic: str, msgtype: str, data: bytes) -> None:
        if topic in ep.topics_seen:
            ep.writer.write(topic, msgtype, time.time_ns(), data)
        else:  # the topic's first message: its QoS goes into the metadata
            ep.topics_seen.add(topic)
            ep.writer.write(topic, msgtype, time.time_ns(), data, qos=self.offered_qos(topic))

    def on_undecodable(self, topic_key: str, error: str) -> list[Output]:
        """Bytes on ``topic_key``'s topic that are no message of its type: dropped, counted."""
        self.undecodable[topic_key] += 1
        if self.episode is not None:
            self.episode.undecodable[topic_key] += 1
        return [Log("warning", f"undecodable-{topic_key}", f"dropped a message on {self.topics.get(topic_key, topic_key)} "
                                                           f"that does not decode: {error}")]

    # ------------------------------------------------------------------ endings
    def _reject(self, reason: str, text: str) -> list[Output]:
        self.rejected[reason] += 1
        if self.episode is not None:
            self.episode.rejected[reason] += 1
        return [Log("warning", f"reject-{reason}", text)]

    def _abort(self, now: float, reason: str, text: str) -> list[Output]:
        ep = self.episode
        assert ep is not None
        ep.writer.discard()
        self.episode, self.state = None, State.IDLE
        self.aborted[reason] += 1
        return [Log("warning", f"abort-{reason}", f"{text}: episode_{ep.index:06d} aborted after {ep.steps} steps "
                                                  "and deleted; the next episode starts afresh", throttle=False)]

    def _finish(self, now: float) -> list[Output]:
        ep = self.episode
        assert ep is not None and ep.ending is not None
        summary = ep.ending.get("summary")   # taken only if it agrees with the bag (on_summary)
        success = summary["success"] if summary is not None else ep.ending["terminated"]
        metadata = ep.metadata(self.s, self.layout_version, now, success, self.pose_rejections())
        path = ep.writer.close(metadata)
        self.episode, self.state = None, State.IDLE
        self.index += 1
        self.completed += 1
        self.successful += metadata["success"]
        return [Log("info", "saved", f"saved {Path(path).name}: {ep.steps} steps, success={metadata['success']}")]
