"""Recorder benchmark: bag write rate, pose-stream ingest without drops, 20 synthetic Reach episodes.

    source tools/env.sh && python benchmarks/bench_recorder.py [--episodes 20]

1. Bag write rate: EpisodeBagWriter writing serialized Kuka-Reach Transition
   messages, mcap and sqlite3, median of 3 runs.
2. Pose ingest: the real demo_recorder node (with kuka_sim in realtime mode)
   fed a PoseStamped stream at rising rates for 3 s each; the recorded bag is
   counted against what was sent. The highest rate with no drop is reported.
3. Recording N synthetic Kuka-Reach episodes through the real nodes
   (kuka_sim realtime + synthetic_teleop + demo_recorder): success rate,
   episode lengths, wall time.
"""
from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "test"))

from node_processes import ros2run, stop  # noqa: E402
from report import markdown_table, write_section  # noqa: E402


def bag_write_rate(storage: str, count: int = 20000, repeats: int = 3) -> dict:
    from dac_kuka_sim.layout import observation_layout

    from dac_ros.bags import EpisodeBagWriter, typestore

    ts = typestore()
    T = ts.types
    dim = observation_layout("KukaReach-v0").dim
    msg = T["dac_msgs/msg/Transition"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="world"),
        episode_id=1, step=3, task="KukaReach-v0", observation=np.random.rand(dim).astype(np.float32),
        action=np.zeros(3, np.float32), next_observation=np.random.rand(dim).astype(np.float32), reward=0.0,
        terminated=False, truncated=False)
    cdr = bytes(ts.serialize_cdr(msg, "dac_msgs/msg/Transition"))
    rates = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            writer = EpisodeBagWriter(Path(tmp) / f"bag{r}", storage=storage)
            t0 = time.perf_counter()
            for i in range(count):
                writer.write("/transition", "dac_msgs/msg/Transition", i, cdr)
            writer.close()
            rates.append(count / (time.perf_counter() - t0))
    return {"storage": storage, "messages": count, "bytes_per_message": len(cdr),
            "rates": rates, "median_rate": statistics.median(rates)}


def pose_ingest(tmp: Path, rates: list[int], seconds: float = 3.0) -> list[dict]:
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy
    from std_srvs.srv import Trigger

    from dac_ros.bags import read_bag
    from ros_harness import RosClient

    sim = ros2run("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=realtime", "-p",
                  "max_episode_steps:=100000", log=tmp / "sim.log")
    rec = ros2run("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp}", "-p", "session:=ingest",
                  log=tmp / "rec.log")
    client = RosClient("bench_ingest")
    results = []
    try:
        pub = client.node.create_publisher(PoseStamped, "/controller_pose",
                                           QoSProfile(depth=100, reliability=QoSReliabilityPolicy.BEST_EFFORT))
        stop_srv = client.node.create_client(Trigger, "/demo_recorder/stop_episode")
        assert client.wait_for_service(stop_srv, 60), (tmp / "rec.log").read_text()
        assert client.spin_until(lambda: pub.get_subscription_count() > 0, 60)
        session = tmp / "ingest"
        for rate in rates:
            assert client.spin_until(lambda: any(session.glob("*.partial")), 30), "no episode started"
            client.spin_for(0.3)
            msg = PoseStamped()
            msg.pose.orientation.w = 1.0
            sent, period = 0, 1.0 / rate
            t0 = time.perf_counter()
            next_t = t0
            while time.perf_counter() - t0 < seconds:
                now = time.time()
                msg.header.stamp.sec, msg.header.stamp.nanosec = int(now), int((now % 1) * 1e9)
                msg.pose.position.x = 1e-4 * sent
                pub.publish(msg)
                sent += 1
                next_t += period
                while time.perf_counter() < next_t:
                    pass
            achieved = sent / (time.perf_counter() - t0)
            client.spin_for(0.5)
            before = {p.name for p in session.glob("episode_*") if not p.name.endswith(".partial")}
            client.call(stop_srv, Trigger.Request())
            [new] = [p for p in session.glob("episode_*") if not p.name.endswith(".partial") and p.name not in before]
            recorded = read_bag(new).topics.get("/controller_pose", ("", 0))[1]
            results.append({"rate_hz": rate, "achieved_hz": achieved, "sent": sent, "recorded": recorded,
                            "dropped": sent - recorded})
            print(f"  pose stream {rate} Hz (achieved {achieved:.0f}): sent {sent}, recorded {recorded}")
    finally:
        client.close()
        stop(rec)
        stop(sim)
    return results


def synthetic_episodes(tmp: Path, episodes: int, seed: int) -> dict:
    from dac_ros.bags import find_bags, read_bag

    t0 = time.monotonic()
    sim = ros2run("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=realtime", "-p", f"seed:={seed}",
                  log=tmp / "sim2.log")
    teleop = ros2run("dac_ros", "synthetic_teleop", "--ros-args", "-p", f"seed:={seed}", log=tmp / "teleop.log")
    rec = ros2run("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp}", "-p", "session:=synthetic",
                  "-p", f"num_episodes:={episodes}", "-p", "exit_when_done:=true", "-p", f"reset_seed:={seed}",
                  log=tmp / "rec2.log")
    try:
        rec.wait(60 + 15 * episodes)
    finally:
        stop(teleop)
        stop(sim)
        stop(rec)
    wall = time.monotonic() - t0
    eps = [e for bag in find_bags([tmp / "synthetic"]) for e in read_bag(bag).episodes]
    lengths = [e.length for e in eps]
    return {"episodes": len(eps), "successes": sum(e.success for e in eps), "wall_s": wall,
            "median_length": statistics.median(lengths), "min_length": min(lengths), "max_length": max(lengths),
            "wall_per_episode_s": wall / max(len(eps), 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(101, 200) % 100 + 1))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

    print("bag write rate ...")
    writes = [bag_write_rate(s) for s in ("mcap", "sqlite3")]
    with tempfile.TemporaryDirectory() as tmp:
        print("pose ingest ...")
        ingest = pose_ingest(Path(tmp), [90, 250, 500, 1000, 2000])
        print(f"{args.episodes} synthetic Kuka-Reach episodes ...")
        synth = synthetic_episodes(Path(tmp), args.episodes, args.seed)
    no_drop = [r["rate_hz"] for r in ingest if r["dropped"] == 0]
    body = "\n\n".join([
        "Command: `python benchmarks/bench_recorder.py`.",
        "**Bag write rate** (EpisodeBagWriter, serialized Kuka-Reach `Transition`, median of 3 runs of 20,000):\n\n"
        + markdown_table(["storage", "bytes/message", "messages/s (median)"],
                         [[w["storage"], w["bytes_per_message"], f"{w['median_rate']:,.0f}"] for w in writes]),
        "**Pose-stream ingest** (`demo_recorder` with `kuka_sim` realtime; 3 s per rate; recorded = poses in the "
        "episode's bag):\n\n"
        + markdown_table(["requested Hz", "achieved Hz", "sent", "recorded", "dropped"],
                         [[r["rate_hz"], f"{r['achieved_hz']:.0f}", r["sent"], r["recorded"], r["dropped"]]
                          for r in ingest])
        + f"\n\nHighest rate with no drop: **{max(no_drop) if no_drop else 'none'} Hz** "
          "(devices publish 30-120 Hz).",
        f"**{synth['episodes']} synthetic Kuka-Reach episodes** through the real nodes (seed {args.seed}): "
        f"success {synth['successes']}/{synth['episodes']}, length median {synth['median_length']:g} "
        f"(min {synth['min_length']}, max {synth['max_length']}) control steps, wall time {synth['wall_s']:.1f} s "
        f"({synth['wall_per_episode_s']:.2f} s per episode, including start-up).",
    ])
    path = write_section("recorder", "Demonstration recorder", body,
                         {"bag_write": writes, "pose_ingest": ingest, "synthetic_episodes": synth})
    print(body)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
