"""Browser teleop latency: a key event in web_teleop's page -> the controller pose -> the recorder's command.

    source tools/env.sh && python benchmarks/bench_web_latency.py [--presses 120] [--rates 10 50]

For each control rate, the real nodes run as processes: kuka_sim (realtime, at that
control_hz), demo_recorder (control_rate the same, no episode recorded) and web_teleop,
with its page open in a headless Chromium (Debian's chromium and chromium-driver, driven
by selenium). The clutch is switched on, then each press of ``i`` (+x) is timed from the
page's key event (its ``timeStamp``, which the page logs with every input change) to

- the first ``controller_pose`` that moved (its header stamp): the page's and web_teleop's
  share (the page's handling, the websocket, the node's 100 Hz pose stream);
- the first non-zero ``delta_twist_cmds`` (its header stamp): the whole path, including the
  recorder's low-pass filter and deadband (its ``onset_command`` default sends a motion
  from rest at once; the terminal benchmark measures the fixed tick beside it);

and the page's own share (the event to its websocket send). Then the key is released,
the recorder's filter settles, and a seeded random pause spreads the next press over the
tick phase. Every time is this machine's system clock (the page's timeOrigin + timeStamp,
the nodes' ROS clocks). Median and 99th percentile are reported.
"""
from __future__ import annotations

import argparse
import os
import random
import re
import shutil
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

SETTLE_S = 0.15  # 7.5 time constants of the recorder's default low-pass filter
KEY = "i"        # +x


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def open_page(url: str):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                     "--window-size=1100,800"):
        options.add_argument(argument)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    driver.get(url)
    return driver


def measure(rate: float, presses: int, seed: int, tmp: Path) -> dict:
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
    from selenium.webdriver.common.action_chains import ActionChains

    from ros_harness import RosClient

    rng = random.Random(seed)
    tag = f"{rate:g}Hz"
    logs = {name: tmp / f"{name}_{tag}.log" for name in ("sim", "rec", "web")}
    procs = [
        ros2run("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=realtime", "-p", f"control_hz:={rate}",
                "-p", f"substeps:={max(1, round(240 / rate))}", "-p", "max_episode_steps:=1000000",
                log=logs["sim"]),
        ros2run("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp}", "-p", f"session:=web_{tag}",
                "-p", f"control_rate:={rate}", "-p", "auto_start:=false", log=logs["rec"]),
        ros2run("dac_ros", "web_teleop", "--ros-args", "-p", "web.port:=0", log=logs["web"]),
    ]
    client = RosClient("bench_web_latency")
    commands: list[tuple[float, np.ndarray]] = []   # (header stamp, linear velocity)
    poses: list[tuple[float, np.ndarray]] = []
    stamp = lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # noqa: E731
    client.node.create_subscription(TwistStamped, "/delta_twist_cmds", lambda m: commands.append(
        (stamp(m), np.array([m.twist.linear.x, m.twist.linear.y, m.twist.linear.z]))),
        QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE))
    client.node.create_subscription(PoseStamped, "/controller_pose", lambda m: poses.append(
        (stamp(m), np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]))), qos_profile_sensor_data)

    def wait(predicate, what: str, timeout: float = 60.0) -> None:
        if not client.spin_until(predicate, timeout=timeout, step=0.002):
            text = "\n".join(f"--- {name}\n" + path.read_text(errors="replace")[-2000:] for name, path in logs.items())
            raise RuntimeError(f"timed out waiting for {what}\n{text}")

    driver = None
    to_pose, to_command, page_share = [], [], []
    try:
        urls: list[str] = []
        wait(lambda: bool(urls.extend(re.findall(r"open (http://\S+) in a browser", logs["web"].read_text()))
                          or urls), "web_teleop's URL", timeout=120)
        driver = open_page(urls[0])
        page = lambda expression: driver.execute_script(f"return {expression};")  # noqa: E731
        wait(lambda: page("window.webTeleop.config !== null") and poses and len(commands) > 5,
             "the page, the pose stream and the recorder's commands", timeout=120)
        ActionChains(driver).send_keys(" ").perform()
        wait(lambda: page("window.webTeleop.status && window.webTeleop.status.clutch"), "the clutch")
        for _ in range(presses):
            # At rest: the pose has stopped and the recorder sends zero.
            wait(lambda: len(poses) >= 2 and np.array_equal(poses[-1][1], poses[-2][1]), "the pose to stop")
            settled = time.time() + SETTLE_S
            wait(lambda: len(commands) >= 3 and commands[-3][0] > settled
                 and not any(c.any() for _, c in commands[-3:]), "three zero commands")
            client.spin_for(rng.uniform(0.0, 2.0 / rate))
            rest, logged = poses[-1][1], page("window.webTeleop.events.length")
            ActionChains(driver).key_down(KEY).perform()
            wait(lambda: page(f"window.webTeleop.events.length > {logged}"), "the page's event")
            event = page(f"window.webTeleop.events[{logged}]")
            pressed = event["t"] / 1000.0
            wait(lambda: any(t > pressed and not np.array_equal(p, rest) for t, p in poses[-20:]), "a moved pose")
            wait(lambda: any(t > pressed and c.any() for t, c in commands[-5:]), "a non-zero command")
            ActionChains(driver).key_up(KEY).perform()
            to_pose.append(next(t for t, p in poses if t > pressed and not np.array_equal(p, rest)) - pressed)
            to_command.append(next(t for t, c in commands if t > pressed and c.any()) - pressed)
            page_share.append(event["sent"] / 1000.0 - pressed)
    finally:
        if driver is not None:
            driver.quit()
        client.close()
        for proc in reversed(procs):
            stop(proc)
    ms = lambda values: [1000.0 * v for v in values]  # noqa: E731
    return {"control_rate": rate, "presses": presses, "event_to_pose_ms": ms(to_pose),
            "event_to_command_ms": ms(to_command), "event_to_send_ms": ms(page_share)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presses", type=int, default=120)
    parser.add_argument("--rates", type=float, nargs="+", default=[10.0, 50.0],
                        help="control rates (Hz) of the simulator and the recorder to measure at")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        sys.exit("bench_web_latency: error: needs chromium and chromium-driver (apt-get install chromium "
                 "chromium-driver)")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    load_before = os.getloadavg()[0]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for rate in args.rates:
            results.append(measure(rate, args.presses, args.seed, Path(tmp)))
            r = results[-1]
            print(f"{rate:g} Hz: event->pose median {statistics.median(r['event_to_pose_ms']):.1f} ms, "
                  f"event->command median {statistics.median(r['event_to_command_ms']):.1f} ms", flush=True)
    load_after = os.getloadavg()[0]
    rows = [[f"{r['control_rate']:g} Hz", r["presses"],
             f"{statistics.median(r['event_to_send_ms']):.1f}", f"{percentile(r['event_to_send_ms'], 99):.1f}",
             f"{statistics.median(r['event_to_pose_ms']):.1f}", f"{percentile(r['event_to_pose_ms'], 99):.1f}",
             f"{statistics.median(r['event_to_command_ms']):.1f}", f"{percentile(r['event_to_command_ms'], 99):.1f}",
             f"{500.0 / r['control_rate']:.0f}"] for r in results]
    first = results[0]
    headline = (f"event->command median {statistics.median(first['event_to_command_ms']):.1f} ms at "
                f"{first['control_rate']:g} Hz; event->pose median {statistics.median(first['event_to_pose_ms']):.1f} ms")
    body = (
        "A key press (`i`, +x) in `web_teleop`'s page, open in a headless Chromium driven by selenium, timed "
        "from the page's key event (its `timeStamp`) to its websocket send, to the first moved "
        "`controller_pose` (the page's and `web_teleop`'s share: the websocket and the node's 100 Hz pose "
        "stream), and to the first non-zero `delta_twist_cmds` of `demo_recorder`, with `kuka_sim` in realtime "
        "mode at the same control rate (`python benchmarks/bench_web_latency.py`; keyboard speed 0.1 m/s, the "
        "recorder's default filter (`smoothing_tau` 0.02 s) and deadband (0.5 mm); seeded random pauses "
        "between presses spread them over the control tick's phase; no episode recorded). "
        f"Load average (1 min) at start / end: {load_before:.1f} / {load_after:.1f} on a shared machine.\n\n"
        + markdown_table(["control rate", "presses", "event->send median (ms)", "event->send p99 (ms)",
                          "event->pose median (ms)", "event->pose p99 (ms)", "event->command median (ms)",
                          "event->command p99 (ms)", "half a tick (ms)"], rows)
        + "\n\nThe recorder sends a motion from rest at once (`onset_command`, its default) and counts its "
        "ticks from then, so the whole path is the page's and the node's share plus the filter and deadband "
        "(about 15-20 ms at 0.1 m/s). Compare the terminal's `keyboard_teleop` in the teleop latency section, "
        "which also measures the fixed tick, where every command waits half a period more on average.")
    path = write_section("web_latency", "Browser teleop latency: page event to command", body,
                         raw={"runs": results, "load_average_at_start": load_before,
                              "load_average_at_end": load_after, "seed": args.seed}, headline=headline)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
