"""Teleop latency: a key press in keyboard_teleop's terminal -> the recorder's command.

    source tools/env.sh && python benchmarks/bench_teleop_latency.py [--presses 120] [--rates 10 50]
        [--fixed-tick-rate 10] [--unfiltered-rate 50]

For each control rate, the real nodes run as processes: kuka_sim (realtime, at
that control_hz), demo_recorder (control_rate the same) and keyboard_teleop
(toggle mode) with a pseudo-terminal as its stdin, which this script types
into. Each press of a motion key is timed from the write to the terminal to

- the first ``controller_pose`` that moved (its header stamp): the keyboard's share;
- the first non-zero ``delta_twist_cmds`` (its header stamp): the whole path,
  including the recorder's low-pass filter and deadband, and, with
  ``onset_command`` false (the fixed-tick row), the wait for its next control
  tick (on average half a period);

then ``k`` stops the motion, the recorder's filter settles, and a seeded
random pause spreads the next press over the tick phase. The episode is kept
open for the whole run (``max_episode_steps`` large), so closing a bag at an
episode end is not part of what is timed. Both ends are stamped with the
system clock of this machine. Median and 99th percentile are reported.
"""
from __future__ import annotations

import argparse
import os
import pty
import random
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "test"))

from node_processes import ros2run, stop  # noqa: E402
from report import markdown_table, write_section  # noqa: E402

SPEED = 0.1  # m/s, keyboard_teleop's default
SETTLE_S = 0.15  # 7.5 time constants of the recorder's default low-pass filter


def drain(fd: int) -> None:
    try:
        while os.read(fd, 4096):
            pass
    except OSError:
        pass


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def measure(rate: float, filtered: bool, onset: bool, presses: int, seed: int, tmp: Path) -> dict:
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
    from std_msgs.msg import Bool

    from ros_harness import RosClient

    rng = random.Random(seed)
    tag = f"{rate:g}Hz" + ("" if filtered else "_unfiltered") + ("" if onset else "_fixed_tick")
    master, slave = pty.openpty()
    procs = [
        ros2run("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=realtime", "-p", f"control_hz:={rate}",
              "-p", f"substeps:={max(1, round(240 / rate))}", "-p", "max_episode_steps:=1000000",
              log=tmp / f"sim_{tag}.log"),
        ros2run("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp}", "-p", f"session:=latency_{tag}",
              "-p", f"control_rate:={rate}", "-p", f"onset_command:={str(onset).lower()}",
              *([] if filtered else ["-p", "smoothing_tau:=0.0", "-p", "deadband:=0.0"]),
              log=tmp / f"rec_{tag}.log"),
        ros2run("dac_ros", "keyboard_teleop", "--ros-args", "-p", "keys.mode:=toggle", log=tmp / f"kb_{tag}.log",
                terminal=slave),
    ]
    os.close(slave)
    # The node draws its status line on the terminal: read it away so that its writes never block.
    threading.Thread(target=drain, args=(master,), daemon=True).start()
    client = RosClient("bench_teleop_latency")
    commands: list[tuple[float, np.ndarray]] = []   # (header stamp, linear velocity)
    poses: list[tuple[float, np.ndarray]] = []
    clutch: list[bool] = []
    stamp = lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # noqa: E731
    node = client.node
    node.create_subscription(TwistStamped, "/delta_twist_cmds", lambda m: commands.append(
        (stamp(m), np.array([m.twist.linear.x, m.twist.linear.y, m.twist.linear.z]))),
        QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE))
    node.create_subscription(PoseStamped, "/controller_pose", lambda m: poses.append(
        (stamp(m), np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]))), qos_profile_sensor_data)
    node.create_subscription(Bool, "/controller_clutch", lambda m: clutch.append(m.data),
                             QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE))

    def wait(predicate, what: str, timeout: float = 60.0) -> None:
        if not client.spin_until(predicate, timeout=timeout, step=0.002):
            logs = "\n".join(f"--- {p.args[2]}\n" + Path(tmp / n).read_text(errors="replace")[-2000:]
                             for p, n in zip(procs, (f"sim_{tag}.log", f"rec_{tag}.log", f"kb_{tag}.log")))
            raise RuntimeError(f"timed out waiting for {what}\n{logs}")

    to_pose, to_command = [], []
    try:
        wait(lambda: poses and len(commands) > 5, "the pose stream and the recorder's commands", timeout=120)
        os.write(master, b" ")
        wait(lambda: clutch and clutch[-1], "the clutch")
        for i in range(presses):
            # At rest: the pose has stopped and the recorder sends zero.
            os.write(master, b"k")
            wait(lambda: len(poses) >= 2 and np.array_equal(poses[-1][1], poses[-2][1]), "the pose to stop")
            # The recorder's low-pass filter still converges on the rest position for a few time
            # constants, and the deadband can hold part of that back for a tick or two: wait it out.
            settled = time.time() + SETTLE_S
            wait(lambda: len(commands) >= 3 and commands[-3][0] > settled
                 and not any(c.any() for _, c in commands[-3:]), "three zero commands")
            client.spin_for(rng.uniform(0.0, 2.0 / rate))
            rest = poses[-1][1]
            pressed = time.time()
            os.write(master, b"i" if i % 2 == 0 else b",")
            wait(lambda: any(t > pressed and not np.array_equal(p, rest) for t, p in poses[-20:]), "a moved pose")
            wait(lambda: any(t > pressed and c.any() for t, c in commands[-5:]), "a non-zero command")
            to_pose.append(next(t for t, p in poses if t > pressed and not np.array_equal(p, rest)) - pressed)
            to_command.append(next(t for t, c in commands if t > pressed and c.any()) - pressed)
    finally:
        os.write(master, b"q")
        client.close()
        for proc in reversed(procs):
            stop(proc)
        os.close(master)
    ms = lambda values: [1000.0 * v for v in values]  # noqa: E731
    return {"control_rate": rate, "recorder_filter": filtered, "onset_command": onset, "presses": presses,
            "key_to_pose_ms": ms(to_pose),
            "key_to_command_ms": ms(to_command)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presses", type=int, default=120)
    parser.add_argument("--rates", type=float, nargs="+", default=[10.0, 50.0],
                        help="control rates (Hz) of the simulator and the recorder to measure at")
    parser.add_argument("--fixed-tick-rate", type=float, default=10.0,
                        help="also measure at this rate with onset_command false: every command waits for the "
                             "tick (0: don't)")
    parser.add_argument("--unfiltered-rate", type=float, default=50.0,
                        help="also measure at this rate with the recorder's filter and deadband off (0: don't)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        runs = [(rate, True, True) for rate in args.rates] \
            + ([(args.fixed_tick_rate, True, False)] if args.fixed_tick_rate else []) \
            + ([(args.unfiltered_rate, False, True)] if args.unfiltered_rate else [])
        for rate, filtered, onset in runs:
            results.append(measure(rate, filtered, onset, args.presses, args.seed, Path(tmp)))
            r = results[-1]
            print(f"{rate:g} Hz, filter {'on' if filtered else 'off'}, {'onset' if onset else 'fixed tick'}: "
                  f"key->pose median {statistics.median(r['key_to_pose_ms']):.1f} ms, "
                  f"key->command median {statistics.median(r['key_to_command_ms']):.1f} ms", flush=True)
    load_after = os.getloadavg()[0]
    rows = [[f"{r['control_rate']:g} Hz", "at once" if r["onset_command"] else "next tick",
             "default" if r["recorder_filter"] else "off", r["presses"],
             f"{statistics.median(r['key_to_pose_ms']):.1f}", f"{percentile(r['key_to_pose_ms'], 99):.1f}",
             f"{statistics.median(r['key_to_command_ms']):.1f}", f"{percentile(r['key_to_command_ms'], 99):.1f}",
             f"{500.0 / r['control_rate']:.0f}"] for r in results]
    body = (
        "A key press typed into `keyboard_teleop`'s terminal (a pseudo-terminal), timed to the first "
        "moved `controller_pose` and to the first non-zero `delta_twist_cmds` of `demo_recorder`, with "
        "`kuka_sim` running in realtime mode at the same control rate (`python benchmarks/"
        f"bench_teleop_latency.py`; toggle mode, {SPEED} m/s, the recorder's default filter "
        "(`smoothing_tau` 0.02 s) and deadband (0.5 mm); seeded random pauses between presses spread them "
        "over the control tick's phase; one long episode, so no bag is closed while timing). "
        f"Load average (1 min) at start / end: {load_before:.1f} / {load_after:.1f} on a shared machine.\n\n"
        + markdown_table(["control rate", "first command of a motion", "recorder filter + deadband", "presses", "key->pose median (ms)", "key->pose p99 (ms)",
                          "key->command median (ms)", "key->command p99 (ms)", "half a tick (ms)"], rows)
        + "\n\nWith `onset_command` (the default, \"at once\"), a motion from rest is sent as soon as the "
        "filtered pose passes the deadband, and the recorder's ticks count from then: the path is the "
        "keyboard's share plus the filter and deadband (the filtered position must move 0.5 mm: about "
        "15-20 ms at 0.1 m/s; the row with both off shows what they cost). With it off (\"next tick\"), the "
        "command waits for the recorder's next control tick as well, half a period on average.")
    def median_of(key: str, **match) -> str:
        found = [r for r in results if all(r[k] == v for k, v in match.items())]
        return f"{statistics.median(found[0][key]):.1f}" if found else "n/a"

    rate = args.rates[0]
    headline = (f"key->command median {median_of('key_to_command_ms', control_rate=rate, recorder_filter=True, onset_command=True)} ms "
                f"at {rate:g} Hz, {median_of('key_to_command_ms', control_rate=args.fixed_tick_rate, onset_command=False)} ms "
                f"waiting for the tick; key->pose median "
                f"{median_of('key_to_pose_ms', control_rate=rate, recorder_filter=True, onset_command=True)} ms")
    path = write_section("teleop_latency", "Teleop latency: key press to command", body, headline=headline,
                         raw={"runs": results, "load_average_at_start": load_before,
                              "load_average_at_end": load_after, "seed": args.seed})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
