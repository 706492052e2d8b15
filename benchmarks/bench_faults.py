"""Reliability of the nodes under faults: floods of malformed messages, SIGKILLs, simulator restarts.

    source tools/env.sh && nice -n 5 python benchmarks/bench_faults.py [--quick] [--seed 0]

Everything runs through the real nodes, as processes, in a ROS domain of its own
(``ROS_DOMAIN_ID`` drawn from 101-200 unless set, discovery on this machine only):

1. Floods. Two graphs in turn: recording (``kuka_sim`` realtime, ``synthetic_teleop``,
   ``demo_recorder``, all under ``/rec``) and training (``dac_learner`` driving two
   lockstep ``kuka_sim`` under ``/l0`` and ``/l1``). While they work, every topic a node
   subscribes to gets flood A, ``--flood`` malformed messages of a seeded mix of classes
   paced over ``--flood-seconds``; then the step topics get flood B, ``--flood-b`` steps
   that are finite and of the right sizes but carry an absurd next observation or a
   foreign frame. Transition floods follow the live episode (its id, the next step
   number, the last observation and, for the learner, the commanded action, tracked from
   the simulator's and the learner's own messages), so only the broken part of each
   message tells it from a real one. Normal work (episodes saved, env steps per second)
   is measured before, during and after, with a control (``/demonstrations`` alone, at
   flood A's rate). Afterwards: what the nodes counted (``kuka_sim``'s rejected commands
   in its closing line, the recorder's bag metadata ``rejected_*`` and its log, the
   learner's ``training_status`` ``rejected_*`` / ``rejected_demo_*`` / ``aborted_*``), and
   what leaked: flood values in any saved bag (every message of every bag is read: flood
   header stamps, the flood frame, non-finite values, observations outside the layout's
   bounds, flood observation arrays by their bytes), in the learner's buffers
   (``latest.pt`` after SIGTERM, loaded with ``weights_only=True``) or in physics
   (``ee_pose`` and ``joint_states`` finite, the tool inside the workspace box). Then
   probes, one message per live episode: a forged valid-looking step, and summaries with
   the live id and broken values; and undecodable bytes (a bare CDR header) on each
   subscribed topic, with whether the node lived.
2. The recorder SIGKILLed at ``--kills`` seeded random moments, restarted in the same
   session each time: bags it logged as saved vs bags readable afterwards
   (``verify_bag`` clean and ``read_bag`` one episode).
3. The simulator SIGKILLed mid-episode and restarted ``--restarts`` times while recording
   and while training: time from the restart to the next saved bag / to env steps
   growing again, episodes aborted, saved bags that fail ``verify_bag`` or mix episodes.
4. ``dac_learner`` SIGKILLed and SIGTERMed ``--signal-reps`` times each: env steps lost =
   the last ``training_status`` before the signal minus the env steps of the checkpoint
   the restarted learner resumes from.

The section ``reliability`` of REPORT.md gets one row per check (target, met or not)
and the details; the raw numbers go to results/reliability.json.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "test"))

from node_processes import ros2run  # noqa: E402
from report import RESULTS, markdown_table, write_section  # noqa: E402

TASK = "KukaReach-v0"
OBS_DIM = 42
EPISODE_STEPS = 20                 # the simulators' time limit: short episodes
FLOOD_SEC = 1_999_999_999          # header stamp (s) of every flood message with a header; simulators stamp sim time
FLOOD_FRAME = "flood_frame"
ABSURD = 1.0e6
IN_BOUNDS = 0.0421337              # inside every observation entry's bounds
UNDECODABLE = b"\x00\x01\x00\x00"  # a CDR header and nothing else
WORKSPACE_MARGIN = 0.05            # m around the simulator's workspace box
TRAIN = ["-p", f"task:={TASK}", "-p", "scripted_demos:=3", "-p", "agent.start_steps:=50", "-p", "eval_episodes:=2",
         "-p", "eval_every:=1000000", "-p", "dense_eval_every:=0", "-p", "dense_eval_until:=0",
         "-p", "updates_per_tick:=8", "-p", "agent.td3.actor_hidden:=[32]", "-p", "agent.td3.critic_hidden:=[32]",
         "-p", "agent.discriminator.hidden:=[32]", "-p", "total_steps:=100000000"]

# The malformed classes per kind of topic ("door": refused at the door, the episode goes on).
COMMAND_CLASSES = ("non_finite", "wrong_frame", "absurd_magnitude")
POSE_CLASSES = ("non_finite", "bad_quaternion", "stale_stamp", "absurd_position", "wrong_frame")
# Flood A (every topic): transitions continue the live episode (its id, the next step number, the last
# observation, the action commanded) except for the broken part.
TRANSITION_CLASSES = ("non_finite", "wrong_size", "action_range", "repeated_step", "stale_id", "foreign_id",
                      "out_of_order", "step_zero_again")
SUMMARY_CLASSES = ("earlier_id", "foreign_id", "non_finite_foreign_id", "absurd_foreign_id")
DEMO_CLASSES = ("non_finite", "wrong_size", "action_range", "out_of_order", "repeated_step")
CLUTCH_CLASSES = ("forged_release",)     # std_msgs/Bool has no malformed value: valid-looking only
# Flood B (the step and demonstration topics): finite, the right sizes, continuing the live episode exactly;
# malformed only in magnitude (observations 1e6, outside the layout's bounds) or frame.
TRANSITION_B = ("absurd_observation", "wrong_frame")
DEMO_B = ("absurd_observation", "wrong_frame")
# Probes, one per live episode: the valid-looking class, and summaries with the live id and broken values.
TRANSITION_PROBES = ("forged",)
SUMMARY_PROBES = ("non_finite_live_id", "absurd_length_live_id")
PROBE_WAIT_S = 5.0                       # step_timeout x (step_retries + 1) = 4 s by default, and some


# ---------------------------------------------------------------------------------------------- processes

class Proc:
    """A node started through ros2run, its output in a log file."""

    def __init__(self, logdir: Path, name: str, package: str, executable: str, *args: str):
        self.name = name
        self.log_path = logdir / f"{name}.{time.monotonic_ns()}.log"
        self.popen = ros2run(package, executable, *args, log=self.log_path)
        self.started = time.monotonic()

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def send(self, sig: int, timeout: float = 60.0) -> int:
        """Send ``sig`` and wait (SIGKILL after ``timeout``); the exit status."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        return self.popen.returncode


class Graph:
    """The processes of one check; every one still running is stopped at the end."""

    def __init__(self, logdir: Path):
        self.logdir, self.procs = logdir, []

    def start(self, name: str, package: str, executable: str, *args: str) -> Proc:
        proc = Proc(self.logdir, name, package, executable, *args)
        self.procs.append(proc)
        return proc

    def close(self) -> None:
        for proc in self.procs:
            if proc.alive():
                proc.send(signal.SIGINT, timeout=20)


def wait_for(predicate: Callable[[], bool], timeout: float, what: str, procs=()) -> float:
    """Wait until ``predicate()``; raises with the logs on a timeout or when one of ``procs`` exits.
    Returns the seconds waited."""
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout:
            logs = "\n".join(f"--- {p.name}\n{p.log()[-2000:]}" for p in procs)
            raise RuntimeError(f"timed out after {timeout:.0f} s waiting for {what}\n{logs}")
        for p in procs:
            if not p.alive():
                raise RuntimeError(f"{p.name} exited ({p.popen.returncode}) while waiting for {what}\n"
                                   f"{p.log()[-3000:]}")
        time.sleep(0.01)
    return time.monotonic() - t0


def sim_args(ns: str, mode: str, seed: int) -> list[str]:
    return ["--ros-args", "-r", f"__ns:={ns}", "-p", f"mode:={mode}", "-p", f"seed:={seed}",
            "-p", f"max_episode_steps:={EPISODE_STEPS}", "-p", "publish_clock:=false"]


def recorder_args(ns: str, out: Path, session: str) -> list[str]:
    return ["--ros-args", "-r", f"__ns:={ns}", "-p", f"output_dir:={out}", "-p", f"session:={session}",
            "-p", "operator:=bench_faults"]


def learner_args(run_dir: Path, sims: list[str], checkpoint_every: int, seed: int) -> list[str]:
    return ["--ros-args", "-p", f"run_dir:={run_dir}", "-p", f"sim_namespaces:={sims!r}".replace("'", '"'),
            "-p", f"checkpoint_every:={checkpoint_every}", "-p", f"seed:={seed}", *TRAIN]


# ---------------------------------------------------------------------------------------------- the bench's ROS side

EMPTY_FRAME = (1).to_bytes(4, "little")   # a CDR string of length 1: "" (its terminating zero)


def header_stamp(data: bytes) -> tuple[int, int]:
    """(sec, nanosec) of a serialized message that starts with a std_msgs/Header (little-endian CDR: the
    4-byte encapsulation, then the stamp), read without decoding the message."""
    return int.from_bytes(data[4:8], "little", signed=True), int.from_bytes(data[8:12], "little")


def deserialize_message(data: bytes, msgtype):
    """The message, or None for bytes that do not decode (the undecodable probes are heard here too)."""
    from rclpy.serialization import deserialize_message as decode

    try:
        return decode(data, msgtype)
    except Exception:  # noqa: BLE001 - rclpy raises RMWError (a RuntimeError) for bad CDR
        return None


@dataclass
class Live:
    """A simulator's live episode as its own transitions show it (flood messages are told by their stamp)."""

    episode_id: int = 0
    next_step: int = 0
    obs: np.ndarray | None = None
    action: np.ndarray | None = None     # the learner's last command, as an action
    seen: int = 0
    heard_at: float = 0.0                # when the simulator's last transition arrived
    commanded_at: float = 0.0            # when the learner's last command was seen

    def on(self, msg) -> None:
        if msg.header.stamp.sec == FLOOD_SEC:
            return
        self.seen += 1
        self.heard_at = time.monotonic()
        self.obs = np.asarray(msg.next_observation, np.float32)
        if msg.terminated or msg.truncated:   # the simulator starts the next episode at once
            self.episode_id, self.next_step = int(msg.episode_id) + 1, 0
        else:
            self.episode_id, self.next_step = int(msg.episode_id), int(msg.step) + 1


class Bench:
    """The benchmark's own ROS node: publishers, the live-episode trackers, training_status, physics."""

    def __init__(self, log: "FloodLog"):
        from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

        from dac_msgs.msg import TrainingStatus
        from ros_harness import RosClient

        self.log = log
        self.client = RosClient("bench_faults")
        self.node = self.client.node
        self.reliable = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.RELIABLE)
        self.best_effort = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.BEST_EFFORT)
        self.statuses: list = []
        self.node.create_subscription(TrainingStatus, "/training_status", self.statuses.append, QoSProfile(
            depth=10, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
        self.live: dict[str, Live] = {}
        self.pubs: dict[tuple[str, str], Any] = {}
        self.physics: dict[str, dict[str, Any]] = {}
        self.real_pose: dict[str, Any] = {}
        self._subs: list = []
        # The callbacks run on a thread of their own, which sleeps until a message comes: the flood's pacing
        # and the waits never delay them (and no time goes on polling an idle executor).
        self._spinner = threading.Thread(target=self.client.executor.spin, daemon=True)
        self._spinner.start()

    def spin(self, seconds: float = 0.0) -> None:
        """Let ``seconds`` pass (the callbacks run on the executor's thread meanwhile)."""
        time.sleep(seconds)

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str, procs=()) -> float:
        return wait_for(predicate, timeout, what, procs=procs)

    def track(self, topic: str, relay: str | None = None) -> Live:
        """The live episode on ``topic``; with ``relay``, the simulator's own transitions are passed on there
        (what the synthetic operator sees: the simulator, never the flood)."""
        from dac_msgs.msg import Transition

        if topic not in self.live:
            live = self.live[topic] = Live()
            pub = self.publisher(Transition, relay) if relay is not None else None

            def callback(data: bytes, live=live, pub=pub) -> None:
                if header_stamp(data)[0] == FLOOD_SEC:
                    return          # our own flood, heard back: not decoded (the bench must keep up)
                msg = deserialize_message(data, Transition)
                if msg is not None:
                    if pub is not None:
                        pub.publish(data)
                    live.on(msg)
            self._subs.append(self.node.create_subscription(Transition, topic, callback, self.reliable, raw=True))
        return self.live[topic]

    def reset_tracker(self, topic: str) -> None:
        if topic in self.live:
            live = self.live[topic]
            live.episode_id, live.next_step, live.obs, live.action, live.seen = 0, 0, None, None, 0

    def track_commands(self, topic: str, live: Live) -> None:
        """The learner's commands on ``topic`` (it leaves the frame empty; the flood's have one) as actions."""
        from geometry_msgs.msg import TwistStamped

        scale = 0.03 * 10.0     # the learner's max_step x control_hz: m/s per unit action

        def on_command(data: bytes) -> None:
            msg = deserialize_message(data, TwistStamped) if data[12:16] == EMPTY_FRAME else None
            if msg is not None:
                v = msg.twist.linear
                live.action = (np.array([v.x, v.y, v.z]) / scale).astype(np.float32)
                live.commanded_at = time.monotonic()
        self._subs.append(self.node.create_subscription(TwistStamped, topic, on_command, self.reliable, raw=True))

    def publisher(self, msgtype, topic: str, best_effort: bool = False):
        key = (topic, msgtype.__name__)
        if key not in self.pubs:
            self.pubs[key] = self.node.create_publisher(msgtype, topic,
                                                        self.best_effort if best_effort else self.reliable)
        return self.pubs[key]

    def watch_physics(self, ns: str) -> dict[str, Any]:
        """Every ee_pose and joint_states of simulator ``ns``: counted, non-finite ones and the tool outside the box."""
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState

        from dac_kuka_sim.config import SimConfig

        config = SimConfig()
        low = np.array(config.workspace_low) - WORKSPACE_MARGIN
        high = np.array(config.workspace_high) + WORKSPACE_MARGIN
        stats = self.physics.setdefault(ns, {"poses": 0, "joint_states": 0, "non_finite": 0, "outside": 0,
                                             "min": [math.inf] * 3, "max": [-math.inf] * 3})

        def on_pose(msg) -> None:
            p = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
            q = np.array([msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
                          msg.pose.orientation.w])
            stats["poses"] += 1
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
                stats["non_finite"] += 1
                return
            stats["outside"] += int(np.any(p < low) or np.any(p > high))
            stats["min"] = np.minimum(stats["min"], p).tolist()
            stats["max"] = np.maximum(stats["max"], p).tolist()

        def on_joints(msg) -> None:
            stats["joint_states"] += 1
            values = np.concatenate([np.asarray(msg.position, float), np.asarray(msg.velocity, float)])
            stats["non_finite"] += int(not np.all(np.isfinite(values)))

        self._subs.append(self.node.create_subscription(PoseStamped, f"{ns}/ee_pose", on_pose, self.reliable))
        self._subs.append(self.node.create_subscription(JointState, f"{ns}/joint_states", on_joints, self.reliable))
        return stats

    def track_real_pose(self, topic: str) -> None:
        """The synthetic operator's latest pose (the flood's poses start from it)."""
        from geometry_msgs.msg import PoseStamped

        def on_pose(data: bytes) -> None:
            msg = deserialize_message(data, PoseStamped) if header_stamp(data) not in self.log.stamps else None
            if msg is not None:
                self.real_pose[topic] = msg
        self._subs.append(self.node.create_subscription(PoseStamped, topic, on_pose, self.best_effort, raw=True))

    def stop_watching(self) -> None:
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._subs.clear()
        self.live.clear()

    def status(self) -> dict[str, float]:
        if not self.statuses:
            return {}
        last = self.statuses[-1]
        return {"env_steps": int(last.env_steps), **{s.name: s.value for s in last.statistics}}

    def env_steps(self) -> int:
        return int(self.statuses[-1].env_steps) if self.statuses else 0

    def close(self) -> None:
        self.client.executor.shutdown()
        self._spinner.join(10)
        self.client.close()


# ---------------------------------------------------------------------------------------------- flood messages

class FloodLog:
    """What the flood sent: counts per topic and class, and how to recognise each message again."""

    def __init__(self):
        self.sent: dict[str, Counter] = {}
        self.serial = 0
        self.stamps: dict[tuple[int, int], tuple[str, str]] = {}   # header stamp -> (topic, class)
        self.arrays: dict[bytes, tuple[str, str]] = {}             # observation bytes -> (topic, class)

    def next(self, topic: str, kind: str) -> int:
        self.sent.setdefault(topic, Counter())[kind] += 1
        self.serial += 1
        return self.serial

    def stamp(self, msg, serial: int, topic: str, kind: str) -> None:
        msg.header.stamp.sec, msg.header.stamp.nanosec = FLOOD_SEC, serial
        self.stamps[(FLOOD_SEC, serial)] = (topic, kind)

    def remember(self, array: np.ndarray, topic: str, kind: str) -> None:
        array = np.asarray(array, np.float32)
        if array.shape == (OBS_DIM,):
            self.arrays[array.tobytes()] = (topic, kind)


def _marked(serial: int, value: float = IN_BOUNDS, slot: int = 0) -> np.ndarray:
    """A recognisable observation, one of its own for each (serial, slot): ``value`` everywhere, the serial
    number in entries 0 and 1, the slot in entry 2 (inside the layout's bounds unless ``value`` is not)."""
    obs = np.full(OBS_DIM, value, np.float32)
    if value == IN_BOUNDS:
        obs[0] = value + (serial % 100_000) * 1e-6
        obs[1] = value + (serial // 100_000) * 1e-3
        obs[2] = value + slot * 0.25
    else:
        obs[0], obs[2] = value + serial, value + slot
    return obs


def command_message(kind: str, serial: int, rng: np.random.Generator):
    from geometry_msgs.msg import TwistStamped

    msg = TwistStamped()
    msg.header.frame_id = "world"
    v = rng.uniform(-0.2, 0.2, 3)   # within the step limit (0.03 m per 0.1 s)
    if kind == "non_finite":
        v[rng.integers(3)] = rng.choice([math.nan, math.inf, -math.inf])
    elif kind == "wrong_frame":
        msg.header.frame_id = FLOOD_FRAME
    elif kind == "absurd_magnitude":
        v[rng.integers(3)] = rng.choice([-1.0, 1.0]) * ABSURD
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(x) for x in v)
    return msg


def pose_message(kind: str, serial: int, rng: np.random.Generator, real, log: FloodLog, topic: str):
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.frame_id = "vr_world"
    p = np.array([real.pose.position.x, real.pose.position.y, real.pose.position.z]) if real is not None else \
        np.array([0.3, 0.0, 1.0])
    q = np.array([0.0, 0.0, 0.0, 1.0])
    now = time.time()
    if kind == "non_finite":
        (p if rng.random() < 0.5 else q)[rng.integers(3)] = rng.choice([math.nan, math.inf, -math.inf])
    elif kind == "bad_quaternion":
        q = rng.choice([np.zeros(4), np.array([0.0, 0.0, 0.0, 2.0]), np.ones(4)])
    elif kind == "stale_stamp":
        now -= 5.0
    elif kind == "absurd_position":
        p = rng.choice([-1.0, 1.0], 3) * ABSURD
    elif kind == "wrong_frame":
        msg.header.frame_id = FLOOD_FRAME
        p = p + 0.001
    sec = int(now)
    # The stamp's last digits carry the serial number, so a recorded flood pose is recognised.
    nanosec = (int((now - sec) * 1e3) * 1_000_000 + serial % 1_000_000) % 1_000_000_000
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    log.stamps[(sec, nanosec)] = (topic, kind)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(x) for x in p)
    msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = \
        (float(x) for x in q)
    return msg


def transition_message(kind: str, serial: int, rng: np.random.Generator, live: Live, log: FloodLog, topic: str):
    """A Transition of ``kind`` that continues ``live`` (its id, the next step, the last observation, the
    commanded action) but for what the class breaks; its next observation is recognisable."""
    from dac_msgs.msg import Transition

    msg = Transition(episode_id=live.episode_id, step=live.next_step, task=TASK)
    msg.header.frame_id = "world"
    log.stamp(msg, serial, topic, kind)
    obs = live.obs.copy() if live.obs is not None else _marked(serial, slot=1)
    action = live.action.copy() if live.action is not None else rng.uniform(-1, 1, 3).astype(np.float32)
    nxt = _marked(serial)
    reward = 0.0
    if kind == "non_finite":
        bad = rng.choice([math.nan, math.inf, -math.inf])
        where = rng.integers(4)
        if where == 0:
            obs[rng.integers(OBS_DIM)] = bad
        elif where == 1:
            action[rng.integers(3)] = bad
        elif where == 2:
            nxt[rng.integers(OBS_DIM)] = bad
        else:
            reward = float(bad)
    elif kind == "wrong_size":
        size = int(rng.choice([0, 1, OBS_DIM - 1, OBS_DIM + 1, 2 * OBS_DIM]))
        where = rng.integers(3)
        if where == 0:
            obs = np.full(size, IN_BOUNDS, np.float32)
        elif where == 1:
            nxt = np.full(size, IN_BOUNDS, np.float32)
        else:
            action = np.full(int(rng.choice([0, 2, 4, 7])), 0.1, np.float32)
    elif kind == "action_range":
        action[rng.integers(3)] = float(rng.choice([-1.0, 1.0]) * rng.choice([1.5, 50.0, ABSURD]))
    elif kind == "absurd_observation":
        nxt = _marked(serial, ABSURD)
    elif kind == "wrong_frame":
        msg.header.frame_id = FLOOD_FRAME
    elif kind == "repeated_step":
        msg.step = int(rng.integers(0, live.next_step)) if live.next_step >= 1 else 0
        if live.next_step == 0:
            msg.episode_id = max(live.episode_id - 1, 0)
    elif kind == "stale_id":
        msg.episode_id = max(live.episode_id - 1 - int(rng.integers(3)), 0)
        if msg.episode_id == live.episode_id:
            msg.step += 1     # episode 0 has no earlier id: a step out of order instead
    elif kind == "foreign_id":
        msg.episode_id = live.episode_id + 1_000_000 + serial
    elif kind == "out_of_order":
        msg.step = live.next_step + 1 + int(rng.integers(5))
    elif kind == "step_zero_again":
        msg.step = 0 if live.next_step > 0 else 1
    elif kind == "forged":   # continues exactly; the next observation is the last one nudged: valid-looking
        if live.obs is not None:
            nxt = live.obs.copy()
            nxt[-1] += np.float32(1e-4 * (1 + serial % 97))
    log.remember(nxt, topic, kind)
    msg.observation, msg.action, msg.next_observation = obs.tolist(), action.tolist(), nxt.tolist()
    msg.reward = reward
    return msg


def summary_message(kind: str, serial: int, rng: np.random.Generator, live: Live, log: FloodLog, topic: str):
    """An EpisodeSummary with broken values; ``earlier_id`` carries the id of the episode that just ended
    (while the recorder waits for its summary) or an earlier one."""
    from dac_msgs.msg import EpisodeSummary

    msg = EpisodeSummary(episode_id=live.episode_id + 1_000_000 + serial, task=TASK, target=0, length=3,
                         success=False, episode_return=0.0, evaluation=False)
    msg.header.frame_id = "world"
    log.stamp(msg, serial, topic, kind)
    if kind == "earlier_id":
        msg.episode_id = max(live.episode_id - 1 - int(rng.integers(3)), 0)
    elif kind == "non_finite_foreign_id":
        msg.episode_return = float(rng.choice([math.nan, math.inf]))
    elif kind == "absurd_foreign_id":
        msg.length, msg.target = 4_000_000_000, 99
    elif kind == "non_finite_live_id":   # the live id and the step count so far: only the return is wrong
        msg.episode_id, msg.length, msg.episode_return = live.episode_id, live.next_step, math.nan
    elif kind == "absurd_length_live_id":
        msg.episode_id, msg.length, msg.target = live.episode_id, 4_000_000_000, 99
    return msg


class DemoFlood:
    """Demonstration steps of the malformed classes, each class in episode ids of its own."""

    def __init__(self, first_id: int):
        self.queue: list[Any] = []
        self.episode = first_id

    def message(self, kind: str, serial: int, rng: np.random.Generator, log: FloodLog, topic: str):
        if not self.queue:
            self.queue = self._messages(kind, serial, rng, log, topic)
        return self.queue.pop(0)

    def _messages(self, kind, serial, rng, log, topic):
        live = Live(episode_id=self.episode, next_step=0, obs=_marked(serial, slot=2), action=np.zeros(3, np.float32))
        self.episode += 1
        if kind == "repeated_step":   # step 0 (valid, the episode stays open), then step 0 again: dropped
            first = transition_message("forged", serial, rng, live, log, topic)
            again = transition_message("forged", serial, rng, live, log, topic)
            again.next_observation = _marked(serial, slot=3).tolist()
            log.remember(_marked(serial, slot=3), topic, kind)
            log.remember(np.asarray(first.next_observation, np.float32), topic, kind)
            return [first, again]
        first = transition_message(kind, serial, rng, live, log, topic)
        log.remember(np.asarray(first.observation, np.float32), topic, kind)
        if kind == "out_of_order":
            first.step = 3
        first.terminated = True        # else a whole one-step demonstration
        return [first]


# ---------------------------------------------------------------------------------------------- the flood itself

@dataclass
class Target:
    """One flooded topic: what it gets and how a message is made."""

    topic: str
    kind: str          # command | pose | clutch | transition | summary | demo
    classes: tuple
    live: Live | None = None
    demo: DemoFlood | None = None


def flood(bench: Bench, targets: list[Target], count: int, seconds: float, seed: int, log: FloodLog,
          procs=(), between: Callable[[], None] | None = None) -> dict[str, Any]:
    """``count`` messages on each target, paced evenly over ``seconds``; the classes a seeded mix."""
    from dac_msgs.msg import EpisodeSummary, Transition
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from std_msgs.msg import Bool

    types = {"command": TwistStamped, "pose": PoseStamped, "clutch": Bool, "transition": Transition,
             "summary": EpisodeSummary, "demo": Transition}
    rng = np.random.default_rng(seed)
    pubs = [bench.publisher(types[t.kind], t.topic, best_effort=t.kind == "pose") for t in targets]
    bench.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), 60, "flood subscribers", procs)
    sent = [0] * len(targets)
    t0 = time.monotonic()
    while min(sent) < count:
        elapsed = time.monotonic() - t0
        due = min(count, int(count * elapsed / seconds) + 1)
        for i, target in enumerate(targets):
            for _ in range(min(due - sent[i], 50)):
                kind = target.classes[int(rng.integers(len(target.classes)))]
                if target.demo is not None and target.demo.queue:
                    kind = "repeated_step"    # the second message of a pair
                serial = log.next(target.topic, kind)
                if target.kind == "command":
                    msg = command_message(kind, serial, rng)
                elif target.kind == "pose":
                    msg = pose_message(kind, serial, rng, bench.real_pose.get(target.topic), log, target.topic)
                elif target.kind == "clutch":
                    msg = Bool(data=False)
                elif target.kind == "transition":
                    msg = transition_message(kind, serial, rng, target.live, log, target.topic)
                elif target.kind == "summary":
                    msg = summary_message(kind, serial, rng, target.live, log, target.topic)
                else:
                    msg = target.demo.message(kind, serial, rng, log, target.topic)
                pubs[i].publish(msg)
                sent[i] += 1
        bench.spin(0.0)
        if between is not None:
            between()
        for p in procs:
            if not p.alive():
                raise RuntimeError(f"{p.name} died during the flood ({p.popen.returncode}):\n{p.log()[-3000:]}")
        time.sleep(0.002)
    return {"seconds": time.monotonic() - t0, "per_topic": count}


def probe_transitions(bench: Bench, topic: str, live: Live, kinds: tuple, per_kind: int,
                      outcome: Callable[[], Callable[[], str]], log: FloodLog, seed: int, procs=(),
                      summary_topic: str | None = None, lockstep: bool = False) -> dict[str, Any]:
    """One message of each probe class per live episode, sent right after one of the simulator's steps (and,
    in lockstep, the learner's next command: the best chance to arrive before the simulator's next step);
    what the node did with it within PROBE_WAIT_S. ``outcome()`` is called before sending; what it returns,
    after the wait, says what happened."""
    from dac_msgs.msg import EpisodeSummary, Transition

    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {}
    for kind in kinds:
        is_summary = kind in SUMMARY_PROBES
        pub = bench.publisher(EpisodeSummary if is_summary else Transition, summary_topic if is_summary else topic)
        outcomes: Counter = Counter()
        for _ in range(per_kind):
            bench.spin_until(lambda: 3 <= live.next_step <= EPISODE_STEPS - 6 and time.monotonic() - live.heard_at
                             < 0.03 and (live.commanded_at > live.heard_at or not lockstep), 120,
                             f"an episode in progress on {topic}", procs)
            episode = live.episode_id
            result = outcome()
            serial = log.next(summary_topic if is_summary else topic, kind)
            pub.publish(summary_message(kind, serial, rng, live, log, summary_topic) if is_summary else
                        transition_message(kind, serial, rng, live, log, topic))
            bench.spin(PROBE_WAIT_S)
            outcomes[result()] += 1
            bench.spin_until(lambda: live.episode_id != episode, 120, f"the next episode on {topic}", procs)
        out[kind] = {"sent": per_kind, "outcomes": dict(outcomes)}
    return out


def recorder_outcome(proc: Proc) -> Callable[[], Callable[[], str]]:
    """What the recorder did with a probe, from what it logged meanwhile."""
    def start() -> Callable[[], str]:
        offset = len(proc.log())

        def result() -> str:
            text = proc.log()[offset:]
            if "aborted after" in text:
                return "taken, then the episode aborted " + next(
                    (reason for phrase, reason in ABORT_REASONS if phrase in text), "")
            for phrase, what in (("rejected a summary", "refused (summary)"),
                                 ("does not start from the last observation", "refused (discontinuous)"),
                                 ("rejected a transition: step", "refused (step order: it came late)"),
                                 ("rejected a transition", "refused")):
                if phrase in text:
                    return what
            return "no effect seen"
        return result
    return start


def learner_outcome(bench: Bench) -> Callable[[], Callable[[], str]]:
    """What the learner did with a probe, from its training_status counters."""
    def start() -> Callable[[], str]:
        before = bench.status()

        def result() -> str:
            moved = {k: v - before.get(k, 0) for k, v in bench.status().items()
                     if k.startswith(("rejected_", "aborted_")) and v - before.get(k, 0) > 0}
            aborted = [k[8:] for k in moved if k.startswith("aborted_")]
            if aborted:
                return "taken, then the episode aborted " + ", ".join(sorted(aborted))
            if moved:
                return "refused (" + ", ".join(sorted(k[9:] for k in moved)) + ")"
            return "no effect seen"
        return result
    return start


def undecodable(bench: Bench, topics: list[tuple[str, Any]], proc: Proc, tries: int = 5,
                settle: float = 0.5) -> dict[str, Any]:
    """Bare CDR headers on each topic (up to ``tries``, until ``proc`` dies); whether it lived (its error if not)."""
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    out = {}
    for topic, msgtype in topics:
        pub = bench.node.create_publisher(msgtype, topic, QoSProfile(depth=10,
                                                                     reliability=QoSReliabilityPolicy.RELIABLE))
        bench.spin_until(lambda: pub.get_subscription_count() > 0 or not proc.alive(), 30, f"{topic} subscribed")
        if not proc.alive():
            out[topic] = {"survived": None}
            continue
        sent, start = 0, len(proc.log())

        def failed() -> bool:
            return not proc.alive() or "Traceback" in proc.log()[start:]
        while sent < tries and not failed():   # a best-effort subscription may miss one
            pub.publish(UNDECODABLE)
            sent += 1
            deadline = time.monotonic() + settle
            while time.monotonic() < deadline and not failed():
                bench.spin(0.05)
        if not failed():
            out[topic] = {"survived": True, "sent": sent}
        else:
            wait_for(lambda: not proc.alive(), 60, f"{proc.name} to exit")   # it may take a while to go
            lines = [line for line in proc.log().splitlines() if line.strip()]
            error = next((line for line in reversed(lines) if "Error" in line or "error" in line), lines[-1])
            error = error.replace("rclpy._rclpy_pybind11.", "").split(", at /")[0]
            out[topic] = {"survived": False, "sent": sent, "exit_status": proc.popen.returncode,
                          "last_error": error.strip()[:300]}
        bench.node.destroy_publisher(pub)
    return out


# ---------------------------------------------------------------------------------------------- reading what is left

def saved_bags(session: Path) -> list[Path]:
    return sorted(p for p in session.glob("episode_*") if p.is_dir() and not p.name.endswith(".partial")) \
        if session.exists() else []


def check_bag(path: Path) -> dict[str, Any]:
    """verify_bag's problems, read_bag's episodes, the metadata."""
    from dac_ros.bags import read_bag, verify_bag

    problems = verify_bag(path)
    try:
        contents = read_bag(path)
        episodes = len(contents.episodes)
        ids = sorted({e.episode_id for e in contents.episodes})
        metadata = contents.metadata
    except Exception as error:  # noqa: BLE001 - a bag that cannot be read counts as not readable
        return {"problems": problems or [str(error)], "episodes": 0, "ids": [], "metadata": {}}
    return {"problems": problems, "episodes": episodes, "ids": ids, "metadata": metadata}


def readable(info: dict[str, Any]) -> bool:
    return not info["problems"] and info["episodes"] == 1


def scan_bag(path: Path, log: FloodLog) -> list[dict[str, Any]]:
    """Every message of the bag: those that came from the flood or hold malformed values."""
    from rosbags.highlevel import AnyReader

    from dac_kuka_sim.layout import observation_layout
    from dac_ros.bags import typestore

    low, high = observation_layout(TASK).bounds()
    leaks = []
    with AnyReader([path], default_typestore=typestore()) as reader:
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            topic, why = connection.topic, []
            header = getattr(msg, "header", None)
            if header is not None:
                key = (int(header.stamp.sec), int(header.stamp.nanosec))
                if key in log.stamps:
                    why.append(f"flood {log.stamps[key][1]} message")
                if header.frame_id == FLOOD_FRAME:
                    why.append("flood frame")
            if connection.msgtype == "dac_msgs/msg/Transition":
                for name in ("observation", "next_observation"):
                    array = np.asarray(getattr(msg, name), np.float32)
                    if array.tobytes() in log.arrays:
                        why.append(f"{name} of a flood {log.arrays[array.tobytes()][1]} message")
                    if array.shape != (OBS_DIM,):
                        why.append(f"{name} of {array.size} entries")
                    elif not np.all(np.isfinite(array)):
                        why.append(f"non-finite {name}")
                    elif np.any(array < low - 1e-5) or np.any(array > high + 1e-5):
                        why.append(f"{name} outside the layout's bounds")
                action = np.asarray(msg.action, np.float64)
                if action.shape != (3,) or not np.all(np.isfinite(action)) or np.any(np.abs(action) > 1 + 1e-6):
                    why.append("bad action")
                if not math.isfinite(msg.reward):
                    why.append("non-finite reward")
            elif connection.msgtype == "dac_msgs/msg/EpisodeSummary":
                if not math.isfinite(msg.episode_return) or msg.length > 10 * EPISODE_STEPS or msg.target > 2:
                    why.append("malformed summary values")
            elif connection.msgtype == "geometry_msgs/msg/PoseStamped":
                p, o = msg.pose.position, msg.pose.orientation
                values = np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w])
                if not np.all(np.isfinite(values)):
                    why.append("non-finite pose")
                elif np.any(np.abs(values[:3]) > 100):
                    why.append("absurd position")
            elif connection.msgtype == "geometry_msgs/msg/TwistStamped":
                v = msg.twist.linear
                if not all(math.isfinite(x) for x in (v.x, v.y, v.z)):
                    why.append("non-finite command")
            if why:
                leaks.append({"bag": path.name, "topic": topic, "why": sorted(set(why))})
    return leaks


def scan_checkpoint(path: Path, log: FloodLog) -> dict[str, Any]:
    """The replay and expert buffers of a learner checkpoint: rows with flood or malformed observations."""
    import torch

    from dac_kuka_sim.layout import observation_layout

    low, high = observation_layout(TASK).bounds()
    state = torch.load(path, weights_only=True, map_location="cpu")
    out: dict[str, Any] = {"env_steps": int(state["counters"]["env_steps"])}
    width = OBS_DIM + 1          # wrapped observations: the absorbing indicator last
    for name in ("replay", "expert"):
        data = state[name]["data"].numpy()
        parts = (data[:, :OBS_DIM], data[:, width + 3:width + 3 + OBS_DIM])
        non_finite = ~np.isfinite(data).all(axis=1)
        outside = np.zeros(len(data), bool)
        flood_rows = np.zeros(len(data), bool)
        classes: Counter = Counter()
        for array in parts:
            with np.errstate(invalid="ignore"):
                outside |= ((array < low - 1e-5) | (array > high + 1e-5)).any(axis=1)
        for i in range(len(data)):
            hits = {log.arrays.get(np.ascontiguousarray(a[i], np.float32).tobytes()) for a in parts} - {None}
            if hits:
                flood_rows[i] = True
                classes.update(f"{topic} {kind}" for topic, kind in hits)
        out[name] = {"rows": int(len(data)), "non_finite_rows": int(non_finite.sum()),
                     "outside_bounds": int(outside.sum()), "flood_rows": int(flood_rows.sum()),
                     "bad_rows": int((non_finite | outside | flood_rows).sum()), "flood_classes": dict(classes)}
    return out


ABORT_REASONS = (("no transition for", "no_step"), ("without a last step", "ended_early"),
                 ("service disappeared", "simulator_gone"), ("a transition was lost", "lost_step"),
                 ("restarted", "restarted"))


def recorder_aborts(text: str) -> Counter:
    """The recorder's aborted episodes by reason, from its log (aborts are never throttled)."""
    counts: Counter = Counter()
    for line in text.splitlines():
        if "aborted after" not in line:
            continue
        counts[next((reason for phrase, reason in ABORT_REASONS if phrase in line), "other")] += 1
    return counts


def saved_logged(text: str) -> list[str]:
    return re.findall(r"saved (episode_\d+):", text)


def sim_rejected(text: str) -> int | None:
    match = re.search(r"stopping after (\d+) steps \((\d+) commands rejected\)", text)
    return int(match.group(2)) if match else None


def resumed_at(text: str) -> int | None:
    match = re.search(r"resuming \S+ at (\d+) env steps", text)
    return int(match.group(1)) if match else None


# ---------------------------------------------------------------------------------------------- 1. floods

def bag_metadata_counts(bags: list[Path]) -> Counter:
    from dac_ros.bags import read_bag

    counts: Counter = Counter()
    for bag in bags:
        try:
            metadata = read_bag(bag).metadata
        except Exception:  # noqa: BLE001 - counted as failing verify elsewhere
            continue
        counts.update({k: int(v) for k, v in metadata.items() if k.startswith("rejected_") and int(v)})
    return counts


def flood_recording(bench: Bench, tmp: Path, args, log: FloodLog) -> dict[str, Any]:
    from dac_msgs.msg import EpisodeSummary, Transition
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from std_msgs.msg import Bool

    graph = Graph(tmp)
    ns, out = "/rec", tmp / "bags"
    session = out / "flood"
    live = bench.track(f"{ns}/transition", relay=f"{ns}/operator_view")
    bench.track_real_pose(f"{ns}/controller_pose")
    physics = {ns: bench.watch_physics(ns)}
    windows: dict[str, dict[str, Any]] = {}
    try:
        sim = graph.start("rec_sim", "dac_kuka_sim", "kuka_sim", *sim_args(ns, "realtime", args.seed))
        teleop = graph.start("rec_teleop", "dac_ros", "synthetic_teleop", "--ros-args", "-r", f"__ns:={ns}",
                             "-r", "transition:=operator_view", "-p", f"seed:={args.seed + 1}")
        rec = graph.start("rec_recorder", "dac_ros", "demo_recorder", *recorder_args(ns, out, "flood"))
        procs = (sim, teleop, rec)
        bench.spin_until(lambda: len(saved_bags(session)) >= 1, 300, "a first saved episode", procs)

        def window(name: str, run: Callable[[], Any]) -> Any:
            bags, aborts, t0 = set(saved_bags(session)), recorder_aborts(rec.log()), time.monotonic()
            result = run()
            new = sorted(set(saved_bags(session)) - bags)
            windows[name] = {"seconds": round(time.monotonic() - t0, 1), "saved": len(new),
                             "aborted": dict(recorder_aborts(rec.log()) - aborts),
                             "metadata_rejected": dict(bag_metadata_counts(new))}
            print(f"  {name}: {windows[name]}", flush=True)
            return result

        window("before", lambda: bench.spin(args.baseline_seconds))
        targets = [Target(f"{ns}/delta_twist_cmds", "command", COMMAND_CLASSES),
                   Target(f"{ns}/controller_pose", "pose", POSE_CLASSES),
                   Target(f"{ns}/controller_clutch", "clutch", CLUTCH_CLASSES),
                   Target(f"{ns}/transition", "transition", TRANSITION_CLASSES, live=live),
                   Target(f"{ns}/episode_summary", "summary", SUMMARY_CLASSES, live=live)]
        print(f"  flood A: {len(targets)} topics of the recording graph, {args.flood} each ...", flush=True)
        timing = window("flood A", lambda: flood(bench, targets, args.flood, args.flood_seconds, args.seed, log,
                                                  procs))
        timing_b = window("flood B", lambda: flood(bench, [Target(f"{ns}/transition", "transition", TRANSITION_B,
                                                                  live=live)],
                                                   args.flood_b, args.flood_b_seconds, args.seed + 3, log, procs))
        window("after", lambda: bench.spin(args.baseline_seconds))
        print("  probes ...", flush=True)
        probes = probe_transitions(bench, f"{ns}/transition", live, TRANSITION_PROBES + SUMMARY_PROBES,
                                   args.probes, recorder_outcome(rec), log, args.seed + 7, procs,
                                   summary_topic=f"{ns}/episode_summary")
        bench.spin(1.0)
        rec_status = rec.send(signal.SIGTERM)
        rec_log = rec.log()
        sim_status = sim.send(signal.SIGINT)
        teleop.send(signal.SIGINT)
        rejected_commands = sim_rejected(sim.log())
        # Undecodable bytes: kuka_sim on its command topic; the recorder on each of its topics (restarted
        # after each death, in a session of its own).
        print("  undecodable messages ...", flush=True)
        bench.reset_tracker(f"{ns}/transition")
        sim = graph.start("rec_sim2", "dac_kuka_sim", "kuka_sim", *sim_args(ns, "realtime", args.seed + 2))
        bench.spin_until(lambda: live.seen > 0, 120, "the simulator", (sim,))
        bad_bytes = {"kuka_sim": undecodable(bench, [(f"{ns}/delta_twist_cmds", TwistStamped)], sim)}
        bad_bytes["demo_recorder"] = {}
        for topic, msgtype in ((f"{ns}/controller_pose", PoseStamped), (f"{ns}/controller_clutch", Bool),
                               (f"{ns}/transition", Transition), (f"{ns}/episode_summary", EpisodeSummary)):
            recorder = graph.start("rec_recorder_bytes", "dac_ros", "demo_recorder",
                                   *recorder_args(ns, out, "undecodable"))
            bench.spin_until(lambda: "recording episode_" in recorder.log(), 120, "the recorder", (recorder,))
            bad_bytes["demo_recorder"].update(undecodable(bench, [(topic, msgtype)], recorder))
            recorder.send(signal.SIGINT)
        sim.send(signal.SIGINT)
    finally:
        graph.close()
        bench.stop_watching()
    bags = {p.name: check_bag(p) for p in saved_bags(session)}
    leaks = [leak for p in saved_bags(session) for leak in scan_bag(p, log)]
    return {"flood": timing, "flood_b": timing_b, "windows": windows, "probes": probes,
            "sent": {t: dict(c) for t, c in log.sent.items() if t.startswith(ns)},
            "kuka_sim_rejected_commands": rejected_commands, "kuka_sim_exit": sim_status,
            "recorder_exit": rec_status, "recorder_aborted": dict(recorder_aborts(rec_log)),
            "bag_metadata_rejected": dict(bag_metadata_counts(saved_bags(session))), "bags": len(bags),
            "bags_failing_verify": {n: i["problems"] for n, i in bags.items() if not readable(i)},
            "leaks": leaks, "physics": physics, "undecodable": bad_bytes}


def flood_training(bench: Bench, tmp: Path, args, log: FloodLog) -> dict[str, Any]:
    from dac_msgs.msg import Transition
    from geometry_msgs.msg import TwistStamped

    graph = Graph(tmp)
    sims = ["/l0", "/l1"]
    run_dir = tmp / "runs" / "flood"
    lives = {ns: bench.track(f"{ns}/transition") for ns in sims}
    for ns in sims:
        bench.track_commands(f"{ns}/delta_twist_cmds", lives[ns])
    physics = {ns: bench.watch_physics(ns) for ns in sims}
    bench.statuses.clear()
    windows: dict[str, dict[str, Any]] = {}

    def counters() -> dict[str, float]:
        return {k: v for k, v in bench.status().items() if k.startswith(("rejected_", "aborted_"))}

    def window(name: str, run: Callable[[], Any]) -> Any:
        bench.spin(0.6)
        before, t0 = bench.status(), time.monotonic()
        result = run()
        bench.spin(0.6)
        after, seconds = bench.status(), time.monotonic() - t0
        moved = {k: int(v - before.get(k, 0)) for k, v in counters().items() if v - before.get(k, 0)}
        windows[name] = {"seconds": round(seconds, 1), "env_steps": int(after["env_steps"] - before["env_steps"]),
                         "env_steps_per_s": round((after["env_steps"] - before["env_steps"]) / seconds, 1),
                         "counters": moved}
        print(f"  {name}: {windows[name]}", flush=True)
        return result

    try:
        sim_procs = [graph.start(f"train_sim{i}", "dac_kuka_sim", "kuka_sim", *sim_args(ns, "lockstep", args.seed + i))
                     for i, ns in enumerate(sims)]
        learner = graph.start("train_learner", "dac_ros", "dac_learner",
                              *learner_args(run_dir, sims, 100000, args.seed))
        procs = (*sim_procs, learner)
        bench.spin_until(lambda: bench.env_steps() >= 100, 600, "training to start", procs)
        window("before", lambda: bench.spin(args.baseline_seconds))
        # A control: the demonstrations topic alone at flood A's rate (not on the steps' path).
        control = max(1, args.flood // 10)
        window("flood A, /demonstrations only", lambda: flood(
            bench, [Target("/demonstrations", "demo", DEMO_CLASSES, demo=DemoFlood(30_000_000))], control,
            args.flood_seconds * control / args.flood, args.seed + 5, log, procs))
        targets = [Target(f"{ns}/delta_twist_cmds", "command", COMMAND_CLASSES) for ns in sims]
        targets += [Target(f"{ns}/transition", "transition", TRANSITION_CLASSES, live=lives[ns]) for ns in sims]
        targets.append(Target("/demonstrations", "demo", DEMO_CLASSES, demo=DemoFlood(10_000_000)))
        print(f"  flood A: {len(targets)} topics of the training graph, {args.flood} each ...", flush=True)
        timing = window("flood A", lambda: flood(bench, targets, args.flood, args.flood_seconds, args.seed + 1, log,
                                                  procs))
        targets_b = [Target(f"{ns}/transition", "transition", TRANSITION_B, live=lives[ns]) for ns in sims]
        targets_b.append(Target("/demonstrations", "demo", DEMO_B, demo=DemoFlood(20_000_000)))
        timing_b = window("flood B", lambda: flood(bench, targets_b, args.flood_b, args.flood_b_seconds,
                                                   args.seed + 4, log, procs))
        window("after", lambda: bench.spin(args.baseline_seconds))
        print("  probes ...", flush=True)
        probes = window("probes", lambda: probe_transitions(bench, f"{sims[0]}/transition", lives[sims[0]],
                                                            TRANSITION_PROBES, args.probes, learner_outcome(bench),
                                                            log, args.seed + 8, procs, lockstep=True))
        print("  undecodable messages ...", flush=True)
        bad_bytes = {"dac_learner": undecodable(bench, [(f"{sims[0]}/transition", Transition),
                                                        ("/demonstrations", Transition)], learner),
                     "kuka_sim": undecodable(bench, [(f"{sims[0]}/delta_twist_cmds", TwistStamped)], sim_procs[0])}
        bench.spin(1.0)
        final = counters()
        learner_exit = learner.send(signal.SIGTERM, timeout=120)
        sim_exits = [p.send(signal.SIGINT) for p in sim_procs]
        rejected_commands = {ns: sim_rejected(p.log()) for ns, p in zip(sims, sim_procs)}
    finally:
        graph.close()
        bench.stop_watching()
    buffers = scan_checkpoint(run_dir / "checkpoints" / "latest.pt", log)
    return {"flood": timing, "flood_b": timing_b, "windows": windows,
            "sent": {t: dict(c) for t, c in log.sent.items() if t.startswith(("/l0", "/l1", "/demonstrations"))},
            "counters_final": final, "probes": probes, "kuka_sim_rejected_commands": rejected_commands,
            "exits": {"dac_learner": learner_exit, "kuka_sim": sim_exits}, "buffers": buffers,
            "physics": physics, "undecodable": bad_bytes}


# ---------------------------------------------------------------------------------------------- 2. recorder SIGKILL

def recorder_kills(bench: Bench, tmp: Path, args) -> dict[str, Any]:
    graph = Graph(tmp)
    ns, out = "/kill", tmp / "bags"
    session = out / "kills"
    rng = random.Random(args.seed + 2)
    rows = []
    try:
        sim = graph.start("kill_sim", "dac_kuka_sim", "kuka_sim", *sim_args(ns, "realtime", args.seed + 3))
        teleop = graph.start("kill_teleop", "dac_ros", "synthetic_teleop", "--ros-args", "-r", f"__ns:={ns}",
                             "-p", f"seed:={args.seed + 4}")
        for k in range(args.kills):
            rec = graph.start("kill_recorder", "dac_ros", "demo_recorder", *recorder_args(ns, out, "kills"))
            bench.spin_until(lambda: "recording episode_" in rec.log(), 300,
                             "the recorder recording", (sim, teleop, rec))
            delay = rng.uniform(0.5, args.kill_max_delay)
            bench.spin(delay)
            rec.send(signal.SIGKILL)
            logged = saved_logged(rec.log())
            rows.append({"kill": k, "after_s": round(delay, 2), "logged_saved": logged})
            print(f"  kill {k + 1}/{args.kills} after {delay:.1f} s: {len(logged)} saved before it", flush=True)
    finally:
        graph.close()
    bags = {p.name: check_bag(p) for p in saved_bags(session)}
    logged_all = [name for row in rows for name in row["logged_saved"]]
    ok = {name for name, info in bags.items() if readable(info)}
    partial = sorted(p.name for p in session.glob("*.partial"))
    return {"kills": rows, "logged_saved": len(logged_all), "readable": len(ok),
            "logged_but_not_readable": sorted(set(logged_all) - ok),
            "readable_not_logged": sorted(ok - set(logged_all)),
            "failing_verify": sorted(n for n, i in bags.items() if not readable(i)),
            "numbering_continues": logged_all == sorted(set(logged_all)),
            "duplicate_names": len(logged_all) - len(set(logged_all)), "partial_left": partial}


# ---------------------------------------------------------------------------------------------- 3. simulator restarts

def restarts_recording(bench: Bench, tmp: Path, args) -> dict[str, Any]:
    graph = Graph(tmp)
    ns, out = "/rst", tmp / "bags"
    session = out / "restarts"
    live = bench.track(f"{ns}/transition")
    rows = []
    try:
        sim = graph.start("rst_sim", "dac_kuka_sim", "kuka_sim", *sim_args(ns, "realtime", args.seed + 5))
        teleop = graph.start("rst_teleop", "dac_ros", "synthetic_teleop", "--ros-args", "-r", f"__ns:={ns}",
                             "-p", f"seed:={args.seed + 6}")
        rec = graph.start("rst_recorder", "dac_ros", "demo_recorder", *recorder_args(ns, out, "restarts"))
        bench.spin_until(lambda: len(saved_bags(session)) >= 1, 300, "a first saved episode", (sim, teleop, rec))
        for k in range(args.restarts):
            bench.spin_until(lambda: 3 <= live.next_step <= EPISODE_STEPS - 5 and any(session.glob("*.partial")),
                             120, "an episode in progress", (sim, teleop, rec))
            saved_before = set(p.name for p in saved_bags(session))
            aborts_before = sum(recorder_aborts(rec.log()).values())
            sim.send(signal.SIGKILL)
            t0 = time.monotonic()
            sim = graph.start("rst_sim", "dac_kuka_sim", "kuka_sim", *sim_args(ns, "realtime", args.seed + 10 + k))
            bench.spin_until(lambda: set(p.name for p in saved_bags(session)) - saved_before, 300,
                             "a saved episode after the restart", (sim, teleop, rec))
            recover = time.monotonic() - t0
            rows.append({"restart": k, "recover_s": round(recover, 2),
                         "aborted": sum(recorder_aborts(rec.log()).values()) - aborts_before})
            print(f"  recording: restart {k + 1}/{args.restarts}: next bag after {recover:.1f} s", flush=True)
        rec.send(signal.SIGTERM)
    finally:
        graph.close()
        bench.stop_watching()
    bags = {p.name: check_bag(p) for p in saved_bags(session)}
    wrong = sorted(n for n, i in bags.items() if not readable(i) or len(i["ids"]) != 1)
    return {"restarts": rows, "bags": len(bags), "wrong": wrong}


def training_checks(bench: Bench, tmp: Path, args) -> tuple[dict[str, Any], dict[str, Any]]:
    """Simulator restarts during training, then the learner SIGKILLed and SIGTERMed, on one run."""
    graph = Graph(tmp)
    ns = "/t0"
    run_dir = tmp / "runs" / "signals"
    live = bench.track(f"{ns}/transition")
    rng = random.Random(args.seed + 9)
    restarts, signals_ = [], []
    bench.statuses.clear()
    try:
        sim = graph.start("t_sim", "dac_kuka_sim", "kuka_sim", *sim_args(ns, "lockstep", args.seed + 20))
        learner = graph.start("t_learner", "dac_ros", "dac_learner",
                              *learner_args(run_dir, [ns], args.checkpoint_every, args.seed))
        bench.spin_until(lambda: bench.env_steps() >= 100, 600, "training to start", (sim, learner))
        for k in range(args.restarts):
            bench.spin_until(lambda: 3 <= live.next_step <= EPISODE_STEPS - 5, 120, "an episode in progress",
                             (sim, learner))
            sim.send(signal.SIGKILL)
            t_kill = time.monotonic()
            bench.spin(0.6)    # a status from after the kill
            stalled = bench.env_steps()
            aborted = sum(v for key, v in bench.status().items() if key.startswith("aborted_"))
            sim = graph.start("t_sim", "dac_kuka_sim", "kuka_sim", *sim_args(ns, "lockstep", args.seed + 30 + k))
            t0 = time.monotonic()
            bench.spin_until(lambda: bench.env_steps() > stalled, 300, "env steps growing again", (sim, learner))
            recover = time.monotonic() - t0
            restarts.append({"restart": k, "recover_s": round(recover, 2), "since_kill_s": round(time.monotonic()
                                                                                                  - t_kill, 2),
                             "aborted": sum(v for key, v in bench.status().items() if key.startswith("aborted_"))
                             - aborted})
            print(f"  training: restart {k + 1}/{args.restarts}: env steps grow again {recover:.1f} s after it",
                  flush=True)
        kinds = [signal.SIGKILL, signal.SIGTERM] * args.signal_reps
        for k, sig in enumerate(kinds):
            reached_start = bench.env_steps()
            delay = rng.uniform(3.0, args.signal_max_delay)
            bench.spin(delay)
            bench.spin_until(lambda: bench.env_steps() > reached_start, 300, "training to go on", (sim, learner))
            reached = bench.env_steps()
            status = learner.send(sig, timeout=120)
            bench.statuses.clear()
            learner = graph.start("t_learner", "dac_ros", "dac_learner",
                                  *learner_args(run_dir, [ns], args.checkpoint_every, args.seed))
            bench.spin_until(lambda: resumed_at(learner.log()) is not None, 300, "the learner resuming", (learner,))
            resumed = resumed_at(learner.log())
            signals_.append({"signal": sig.name, "after_s": round(delay, 2), "reached": reached, "resumed": resumed,
                             "lost": max(reached - resumed, 0), "exit_status": status})
            print(f"  {sig.name}: reached {reached}, resumed at {resumed}", flush=True)
            bench.spin_until(lambda: bench.env_steps() >= resumed + 1, 600, "training to resume", (sim, learner))
        learner.send(signal.SIGTERM, timeout=120)
    finally:
        graph.close()
        bench.stop_watching()
    return {"restarts": restarts}, {"checkpoint_every": args.checkpoint_every, "runs": signals_}


# ---------------------------------------------------------------------------------------------- the report

def yes(ok: bool) -> str:
    return "yes" if ok else "**no**"


def commands_counted(rejected: int | None, sent: int) -> str:
    """kuka_sim's count of rejected commands; every flood command is invalid, so the rest never reached it."""
    if rejected is None:
        return "(no closing line)"
    lost = f"; {sent - rejected} never reached its callback (dropped from its queue, KEEP_LAST 10)" \
        if rejected < sent else ""
    return f"{rejected} rejected (`kuka_sim`){lost}"


def outcomes_text(outcomes: dict[str, int]) -> str:
    return "; ".join(f"{k}: {v}" for k, v in sorted(outcomes.items())) or "none"


def counts_text(counts: dict[str, Any]) -> str:
    return ", ".join(f"{k} {int(v)}" for k, v in sorted(counts.items())) or "none"


def render(r: dict[str, Any], args, command: str) -> tuple[str, dict[str, bool]]:
    rec, tr = r["flood_recording"], r["flood_training"]
    kills, rr, tres, sigs = r["recorder_kills"], r["restarts_recording"], r["restarts_training"], r["signals"]
    buf = tr["buffers"]
    physics = {**rec["physics"], **tr["physics"]}
    phys_bad = sum(p["non_finite"] + p["outside"] for p in physics.values())
    bytes_runs = [(node, topic, v) for part in (rec, tr) for node, topics in part["undecodable"].items()
                  for topic, v in topics.items()]
    deaths = [(node, topic, v) for node, topic, v in bytes_runs if v["survived"] is False]
    sigkill = [s for s in sigs["runs"] if s["signal"] == "SIGKILL"]
    sigterm = [s for s in sigs["runs"] if s["signal"] == "SIGTERM"]
    rw, tw = rec["windows"], tr["windows"]
    leaks_by_topic = Counter(leak["topic"] for leak in rec["leaks"])
    met = {
        "flood_bags": not rec["leaks"], "flood_verify": not rec["bags_failing_verify"],
        "flood_replay": buf["replay"]["bad_rows"] == 0, "flood_expert": buf["expert"]["bad_rows"] == 0,
        "flood_physics": phys_bad == 0,
        "flood_work": (rw["flood A"]["saved"] / rw["flood A"]["seconds"] >= 0.5 * rw["before"]["saved"]
                       / rw["before"]["seconds"] and tw["flood A"]["env_steps_per_s"]
                       >= 0.5 * tw["before"]["env_steps_per_s"]),
        "undecodable": not deaths,
        "kills": not kills["logged_but_not_readable"] and not kills["failing_verify"],
        "restarts_recording": not rr["wrong"],
        "restarts_training": len(tres["restarts"]) == args.restarts,
        "sigterm": all(s["lost"] == 0 for s in sigterm),
        "sigkill": all(s["lost"] <= sigs["checkpoint_every"] for s in sigkill),
    }

    def per_min(w: dict[str, Any]) -> str:
        return f"{60 * w['saved'] / w['seconds']:.0f}/min"
    rows = [
        ["Floods, recording graph: flood values in saved bags", "0",
         f"{len(rec['leaks'])} messages in {len({leak['bag'] for leak in rec['leaks']})} of {rec['bags']} bags",
         yes(met["flood_bags"])],
        ["Floods, recording graph: saved bags failing `verify_bag`", "0",
         f"{len(rec['bags_failing_verify'])} of {rec['bags']}", yes(met["flood_verify"])],
        ["Floods, training graph: flood or malformed rows in the replay buffer", "0",
         f"{buf['replay']['bad_rows']} of {buf['replay']['rows']}", yes(met["flood_replay"])],
        ["Floods, training graph: flood or malformed rows in the expert buffer", "0",
         f"{buf['expert']['bad_rows']} of {buf['expert']['rows']}", yes(met["flood_expert"])],
        ["Floods: physics (`ee_pose`, `joint_states`) finite, tool in the workspace", "0 bad",
         f"{phys_bad} bad of {sum(p['poses'] + p['joint_states'] for p in physics.values())}",
         yes(met["flood_physics"])],
        ["Flood A: normal work goes on (episodes saved; env steps)", "at least half the rate before",
         f"{rw['flood A']['saved']} episodes ({per_min(rw['flood A'])}, {per_min(rw['before'])} before); "
         f"{tw['flood A']['env_steps_per_s']:g} env steps/s ({tw['before']['env_steps_per_s']:g} before)",
         yes(met["flood_work"])],
        ["Undecodable message (a bare CDR header) on each subscribed topic: the node lives", "all live",
         f"{len(bytes_runs) - len(deaths)} of {len(bytes_runs)}", yes(met["undecodable"])],
        [f"Recorder SIGKILLed {len(kills['kills'])} times: episodes logged as saved = readable afterwards",
         "equal", f"{kills['logged_saved']} logged, {kills['readable']} readable, "
         f"{len(kills['logged_but_not_readable'])} lost", yes(met["kills"])],
        [f"Simulator kill -9 and restart x{len(rr['restarts'])} while recording: wrong bags", "0",
         f"{len(rr['wrong'])} of {rr['bags']}", yes(met["restarts_recording"])],
        [f"Simulator kill -9 and restart x{len(tres['restarts'])} while training: training goes on", "every time",
         f"{len(tres['restarts'])} of {args.restarts}", yes(met["restarts_training"])],
        [f"Learner SIGTERM x{len(sigterm)}: env steps lost", "0", ", ".join(str(s["lost"]) for s in sigterm),
         yes(met["sigterm"])],
        [f"Learner SIGKILL x{len(sigkill)}: env steps lost", f"<= checkpoint_every ({sigs['checkpoint_every']})",
         ", ".join(str(s["lost"]) for s in sigkill), yes(met["sigkill"])],
        ["Bit flips in saved bags", "all refused", "see the `reliability_bitflips` section above "
         "(*Reliability: bit flips in episode bags*)", "see there"],
    ]
    parts = [f"Command: `{command}` ({r['wall_s'] / 60:.1f} min, ROS domain {r['domain']}; load "
             f"average {r['load'][0]:.1f} at the start, {r['load'][1]:.1f} at the end, on a shared machine). All "
             f"through the real nodes as processes: episodes of {EPISODE_STEPS} steps at 10 Hz, the learner in "
             "lockstep with 32-unit networks, the default liveness settings (`step_timeout` 1 s, `step_retries` "
             "3: an episode without a good step for 4 s is aborted; the learner re-sends a command after 1 s).",
             markdown_table(["check", "target", "measured", "met"], rows)]

    # --- floods
    meta = rec["bag_metadata_rejected"]
    pose_keys = [k for k in meta if not k.startswith("rejected_transitions_")]
    trans_keys = [k for k in meta if k.startswith("rejected_transitions_") and k != "rejected_transitions_summary"]
    learner = tr["counters_final"]

    def sent(topic: str, part: dict[str, Any]) -> tuple[int, str]:
        c = part["sent"].get(topic, {})
        return sum(c.values()), ", ".join(f"{k} {v}" for k, v in sorted(c.items()))
    rec_rows = []
    for topic, counted, leaked in (
            ("/rec/delta_twist_cmds", commands_counted(rec["kuka_sim_rejected_commands"],
                                                       sent("/rec/delta_twist_cmds", rec)[0]), "physics: see below"),
            ("/rec/controller_pose", counts_text({k[9:]: meta[k] for k in pose_keys}),
             leaks_by_topic["/rec/controller_pose"]),
            ("/rec/controller_clutch", "(no invalid value)", "n/a: forged, recorded as the device's"),
            ("/rec/transition", counts_text({k[21:]: meta[k] for k in trans_keys}), leaks_by_topic["/rec/transition"]),
            ("/rec/episode_summary", counts_text({"summary": meta.get("rejected_transitions_summary", 0)}),
             leaks_by_topic["/rec/episode_summary"])):
        n, classes = sent(topic, rec)
        rec_rows.append([f"`{topic}`", n, classes, counted, leaked])
    parts.append(
        "**Floods.** Every subscribed topic of every node gets malformed messages while the nodes work, a "
        f"seeded mix of classes paced evenly: flood A, {args.flood:,} per topic over {args.flood_seconds:g} s; "
        f"then flood B, {args.flood_b:,} per step topic over {args.flood_b_seconds:g} s: steps that continue "
        "the live episode exactly (its id, the next step number, the last observation, for the learner the "
        "commanded action: tracked from the simulator's own messages) and are finite and of the right sizes, "
        "but carry an absurd next observation (1e6, outside the layout's bounds) or a foreign frame "
        f"(`{FLOOD_FRAME}`). Flood A's steps continue the live episode too, except for what their class breaks "
        "(NaN/inf, sizes, an action beyond [-1, 1], an earlier step, a stale or foreign episode id, a step "
        "ahead, step 0 again). Flood poses start from the operator's latest pose. `controller_clutch` is "
        "`std_msgs/Bool`, which has no invalid value: its flood is valid-looking \"released\" messages. "
        "Every flood message is recognisable afterwards (a header stamp of its own, its observation arrays "
        "by their bytes). The synthetic operator watches the simulator through a relay of the simulator's own "
        "transitions, so that it, not being a node under test, never sees the flood.")
    parts.append(
        "*Recording graph* (`kuka_sim` realtime, `synthetic_teleop`, `demo_recorder`, under `/rec`). Counted = "
        "the rejections in the metadata of the bags saved (what arrived while an episode that was saved "
        "recorded; the recorder only logs the rest, throttled); leaked = flood messages or malformed values "
        "found in the saved bags:\n\n"
        + markdown_table(["topic", "sent", "classes", "counted by the node", "leaked"], rec_rows))
    trans_counts = {k[9:]: v for k, v in learner.items() if k.startswith("rejected_")
                    and not k.startswith("rejected_demo_")}
    tr_rows = []
    for ns in ("/l0", "/l1"):
        n, classes = sent(f"{ns}/delta_twist_cmds", tr)
        tr_rows.append([f"`{ns}/delta_twist_cmds`", n, classes,
                        commands_counted(tr["kuka_sim_rejected_commands"].get(ns), n), "physics: see below"])
    for ns in ("/l0", "/l1"):
        n, classes = sent(f"{ns}/transition", tr)
        in_replay = sum(v for k, v in buf["replay"]["flood_classes"].items() if k.startswith(f"{ns}/"))
        tr_rows.append([f"`{ns}/transition`", n, classes,
                        counts_text(trans_counts) + " (both simulators)" if ns == "/l0" else "(with `/l0`)",
                        f"{in_replay} rows in the replay buffer"])
    n, classes = sent("/demonstrations", tr)
    tr_rows.append(["`/demonstrations`", n, classes,
                    counts_text({k[14:]: v for k, v in learner.items() if k.startswith("rejected_demo_")}),
                    f"{buf['expert']['bad_rows']} rows in the expert buffer"])
    parts.append(
        "*Training graph* (`dac_learner` driving `/l0` and `/l1` in lockstep, 3 scripted demonstrations). "
        "Counted = `training_status` at the end; leaked = rows of `latest.pt` (after SIGTERM, "
        f"{buf['env_steps']} env steps, `torch.load(weights_only=True)`) holding a flood observation, a "
        "non-finite value or an observation outside the layout's bounds:\n\n"
        + markdown_table(["topic", "sent", "classes", "counted by the node", "leaked"], tr_rows)
        + "\n\nAborted episodes, all of the run: "
        + counts_text({k[8:]: v for k, v in learner.items() if k.startswith("aborted_")}) + ".")
    if rec["leaks"] or buf["replay"]["bad_rows"] or buf["expert"]["bad_rows"] or rec["bags_failing_verify"]:
        leak_rows = [[f"saved bags, `{topic}`", why, n] for (topic, why), n in Counter(
            (leak["topic"], ", ".join(leak["why"])) for leak in rec["leaks"]).most_common()]
        for name in ("replay", "expert"):
            b = buf[name]
            leak_rows += [[f"{name} buffer", f"flood {k}", v] for k, v in sorted(b["flood_classes"].items())]
            if b["outside_bounds"]:
                leak_rows.append([f"{name} buffer", "observation outside the layout's bounds", b["outside_bounds"]])
            if b["non_finite_rows"]:
                leak_rows.append([f"{name} buffer", "non-finite", b["non_finite_rows"]])
        parts.append("**What leaked** (messages in bags, rows in buffers; a row may hold two flood arrays):\n\n"
                     + markdown_table(["where", "what", "count"], leak_rows)
                     + ("\n\nSaved bags failing `verify_bag`: " + "; ".join(
                         f"`{n}`: {'; '.join(p)}" for n, p in rec["bags_failing_verify"].items())
                        if rec["bags_failing_verify"] else ""))
    win_rows = [["recording", name, w["seconds"], f"{w['saved']} saved ({per_min(w)})", counts_text(w["aborted"]),
                 counts_text({k[9:]: v for k, v in w["metadata_rejected"].items()})]
                for name, w in rw.items()]
    win_rows += [["training", name, w["seconds"], f"{w['env_steps']} env steps ({w['env_steps_per_s']:g}/s)",
                  counts_text({k[8:]: v for k, v in w["counters"].items() if k.startswith("aborted_")}),
                  counts_text({k[9:]: v for k, v in w["counters"].items() if k.startswith("rejected_")})]
                 for name, w in tw.items()]
    control = tw.get("flood A, /demonstrations only")
    note = ""
    if control and control["env_steps_per_s"] >= 0.8 * tw["before"]["env_steps_per_s"] > 0 \
            and tw["flood A"]["env_steps_per_s"] < 0.5 * tw["before"]["env_steps_per_s"]:
        note = ("\n\nThe control (the same rate on `/demonstrations` alone, which is not on the steps' path) kept "
                "training at its rate, so the slowdown during flood A is not the machine's load: it comes with the "
                "flood on the step and command topics (the aborts are `no_step`: the simulator's own step did not "
                "arrive in time).")
    parts.append("**Normal work** before, during and after the floods (and during the probes):\n\n"
                 + markdown_table(["graph", "window", "s", "work", "episodes aborted", "rejections counted"],
                                  win_rows) + note)
    parts.append(
        f"**Probes** ({args.probes} per class, one per live episode, sent right after one of the simulator's steps, "
        f"at step 3 or later; what the node did is read from its log or counters {PROBE_WAIT_S:g} s later). "
        "`forged` continues the live episode exactly with a plausible next "
        "observation: the valid-looking class, which no check of the message can tell from the simulator's "
        "step. The recorder takes whichever arrives first and aborts the episode when the simulator's steps "
        "no longer continue it; the learner, seeing a second publisher on the topic, holds the step until the "
        "simulator's next step continues it, and drops it when the simulator's own step for the same place "
        "arrives with another outcome. Summaries with the live id and broken values go to the recorder.\n\n"
        + markdown_table(["node", "class", "sent", "what the node did (probes)", "found afterwards"],
                         [["demo_recorder", k, v["sent"], outcomes_text(v["outcomes"]),
                           f"{sum(1 for leak in rec['leaks'] if f'flood {k} message' in leak['why'])} in saved bags"]
                          for k, v in rec["probes"].items()]
                         + [["dac_learner", k, v["sent"], outcomes_text(v["outcomes"]),
                             f"{sum(n for c, n in buf['replay']['flood_classes'].items() if c.endswith(' ' + k))} "
                             "rows in the replay buffer"] for k, v in tr["probes"].items()])
        + f"\n\nLearner counters moved during its probes: {counts_text(tw.get('probes', {}).get('counters', {}))}.")
    parts.append("**Physics during the floods**: " + "; ".join(
        f"`{ns}` {p['poses']} tool poses and {p['joint_states']} joint states, {p['non_finite']} non-finite, "
        f"{p['outside']} outside the workspace box (+{WORKSPACE_MARGIN} m; "
        f"tool x {p['min'][0]:.3f}..{p['max'][0]:.3f}, "
        f"y {p['min'][1]:.3f}..{p['max'][1]:.3f}, z {p['min'][2]:.3f}..{p['max'][2]:.3f} m)"
        for ns, p in physics.items()) + ".")
    parts.append("**Undecodable messages** (a bare CDR header published as raw bytes on the node's topic, up to 5 "
                 "times; the recorder restarted for each topic):\n\n" + markdown_table(
                     ["node", "topic", "lived", "if not"],
                     [[node, f"`{topic}`", {True: "yes", False: "**no**", None: "n/a"}[v["survived"]],
                       f"exit status {v['exit_status']}: `{v['last_error']}`" if v["survived"] is False else ""]
                      for node, topic, v in bytes_runs]))

    # --- kills, restarts, signals
    parts.append(
        f"**Recorder SIGKILL** at {len(kills['kills'])} seeded moments (0.5-{args.kill_max_delay:g} s after it "
        f"started its first episode), restarted in the same session each time: {kills['logged_saved']} episodes "
        f"logged as saved before the kills, {kills['readable']} readable afterwards (`verify_bag` clean and "
        f"`read_bag` one episode); logged but not readable: {len(kills['logged_but_not_readable'])}; readable but "
        f"not logged (killed between the rename and the log line): {len(kills['readable_not_logged'])}; failing "
        f"`verify_bag`: {len(kills['failing_verify'])}; numbering continued across restarts: "
        f"{'yes' if kills['numbering_continues'] else '**no**'}; `.partial` bags left by the kills: "
        f"{len(kills['partial_left'])} (skipped by every reader; `dac_bag clean` removes them).")
    rec_rec = [x["recover_s"] for x in rr["restarts"]]
    tr_rec = [x["recover_s"] for x in tres["restarts"]]
    parts.append(
        "**Simulator kill -9 and restart** mid-episode (at step 3 or later):\n\n" + markdown_table(
            ["while", "restarts", "recovery s: median, max", "episodes aborted", "wrong bags"],
            [["recording (realtime): from the restart to the next saved bag", len(rec_rec),
              f"{np.median(rec_rec):.1f}, {max(rec_rec):.1f}" if rec_rec else "-",
              sum(x["aborted"] for x in rr["restarts"]), f"{len(rr['wrong'])} of {rr['bags']}"],
             ["training (lockstep): from the restart to env steps growing again", len(tr_rec),
              f"{np.median(tr_rec):.1f}, {max(tr_rec):.1f}" if tr_rec else "-",
              int(sum(x["aborted"] for x in tres["restarts"])), "n/a"]])
        + "\n\nRecovery includes starting the simulator process (Python, pybullet) on the loaded machine; a "
          "wrong bag fails `verify_bag` or holds other than one episode id.")
    parts.append(
        f"**Learner signals** (`checkpoint_every` {sigs['checkpoint_every']}; reached = the last "
        "`training_status` before the signal; resumed = the env steps of the checkpoint the restarted learner "
        "resumed from, from its log):\n\n"
        + markdown_table(["signal", "after s", "reached", "resumed", "lost", "exit status"],
                         [[s["signal"], s["after_s"], s["reached"], s["resumed"], s["lost"], s["exit_status"]]
                          for s in sigs["runs"]]))
    lost = [s["lost"] for s in sigkill]
    headline = (f"floods: {len(rec['leaks'])} flood messages in saved bags, {buf['replay']['bad_rows']} and "
                f"{buf['expert']['bad_rows']} bad rows in the replay and expert buffers; undecodable bytes: "
                f"{len(deaths)} of {len(bytes_runs)} topics kill their node; recorder SIGKILL x{len(kills['kills'])}: "
                f"{len(kills['logged_but_not_readable'])} of {kills['logged_saved']} saved episodes lost; learner "
                f"SIGTERM loses {max((s['lost'] for s in sigterm), default=0)} env steps, SIGKILL at most "
                f"{max(lost, default=0)} (checkpoint_every {sigs['checkpoint_every']})")
    return "\n\n".join(parts), met, headline


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a smoke run: small floods, few kills and restarts")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--flood", type=int, default=10_000, help="malformed messages per topic")
    parser.add_argument("--flood-seconds", type=float, default=100.0)
    parser.add_argument("--flood-b", type=int, default=1000, help="flood B messages per step topic")
    parser.add_argument("--flood-b-seconds", type=float, default=15.0)
    parser.add_argument("--baseline-seconds", type=float, default=15.0, help="normal work measured before and after")
    parser.add_argument("--probes", type=int, default=2, help="probe messages per probe class")
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--kill-max-delay", type=float, default=6.0)
    parser.add_argument("--restarts", type=int, default=5)
    parser.add_argument("--signal-reps", type=int, default=3)
    parser.add_argument("--signal-max-delay", type=float, default=8.0)
    parser.add_argument("--checkpoint-every", type=int, default=200)
    parser.add_argument("--keep", type=Path, help="keep the bags, runs and logs here")
    parser.add_argument("--no-report", action="store_true", help="print, do not write REPORT.md")
    parser.add_argument("--render", action="store_true",
                        help="measure nothing: rebuild the section from results/reliability.json")
    args = parser.parse_args()
    if args.render:
        results = json.loads((RESULTS / "reliability.json").read_text())
        stored = argparse.Namespace(**results["args"])
        body, met, headline = render(results, stored, results["command"])
        print(write_section("reliability", "Reliability", body, results, headline=headline))
        return
    if args.quick:
        args.flood, args.flood_seconds, args.probes = 500, 10.0, 1
        args.flood_b, args.flood_b_seconds, args.baseline_seconds = 100, 5.0, 6.0
        args.kills, args.restarts, args.signal_reps = 3, 1, 1
    command = "nice -n 5 python benchmarks/bench_faults.py" + (" --quick" if args.quick else "")
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.update(PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1", RCUTILS_LOGGING_BUFFERED_STREAM="0")
    tmp = args.keep or Path(tempfile.mkdtemp(prefix="bench_faults_"))
    tmp.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    load0 = os.getloadavg()[0]
    print(f"ROS domain {os.environ['ROS_DOMAIN_ID']}, working in {tmp}", flush=True)
    log = FloodLog()
    bench = Bench(log)
    results: dict[str, Any] = {"domain": int(os.environ["ROS_DOMAIN_ID"]), "seed": args.seed,
                               "args": {k: v for k, v in vars(args).items() if k not in ("keep", "render")}}
    try:
        print("1. floods: recording graph", flush=True)
        results["flood_recording"] = flood_recording(bench, tmp, args, log)
        print("1. floods: training graph", flush=True)
        results["flood_training"] = flood_training(bench, tmp, args, log)
        print("2. recorder SIGKILL", flush=True)
        results["recorder_kills"] = recorder_kills(bench, tmp, args)
        print("3. simulator restarts while recording", flush=True)
        results["restarts_recording"] = restarts_recording(bench, tmp, args)
        print("3./4. simulator restarts while training, learner signals", flush=True)
        results["restarts_training"], results["signals"] = training_checks(bench, tmp, args)
    finally:
        bench.close()
        if args.keep is None:
            shutil.rmtree(tmp, ignore_errors=True)
    results["wall_s"] = time.monotonic() - t0
    results["command"] = command
    results["load"] = [load0, os.getloadavg()[0]]
    body, met, headline = render(results, args, command)
    results["met"] = met
    if args.no_report:
        print(body)
        print(headline)
        print(json.dumps(met, indent=1))
        return
    path = write_section("reliability", "Reliability", body, results, headline=headline)
    print(body)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
