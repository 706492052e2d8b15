#!/usr/bin/env python3
"""Simulator benchmarks: action fidelity, in-process speed against raw pybullet, the node over DDS.

    source tools/env.sh && python benchmarks/bench_sim.py [--only fidelity|throughput|node] [--quick]

Writes three sections of benchmarks/REPORT.md (sim_fidelity, sim_throughput, sim_node) and their raw
numbers to benchmarks/results/. Timings are medians over repeats that alternate the compared loops.
"""
from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

import numpy as np
import pybullet as p

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from node_processes import ros2run, stop  # noqa: E402
from report import markdown_table, write_section  # noqa: E402

from dac_kuka_sim.diagnostics import probe_action_fidelity  # noqa: E402
from dac_kuka_sim.env import KukaBlockEnv  # noqa: E402
from dac_kuka_sim.experts import make_expert  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TASKS = ("KukaReach-v0", "KukaPushNext-v0")


def load_note() -> str:
    one, five, _ = os.getloadavg()
    return f"load average at start {one:.2f} / {five:.2f} (1 / 5 min) on {os.cpu_count()} cores"


# -- action fidelity -------------------------------------------------------------------------------
def bench_fidelity(quick: bool) -> None:
    env = KukaBlockEnv()
    try:
        grid, probes = ((4, 4, 3), 8) if quick else ((7, 7, 5), 12)
        t0 = time.perf_counter()
        s = probe_action_fidelity(env, grid=grid, probes_per_point=probes, seed=0).summary()
        elapsed = time.perf_counter() - t0
    finally:
        env.close()
    step = env.config.max_step
    rows = [
        ["achieved / commanded step, mean", f"{100 * s['ratio_mean']:.2f}%"],
        ["achieved / commanded step, 5th percentile", f"{100 * s['ratio_p5']:.2f}%"],
        ["achieved / commanded step, worst probe", f"{100 * s['ratio_min']:.2f}%"],
        ["probes below 90%", f"{100 * s['below_0.9']:.1f}%"],
        ["off-axis error, mean",
         f"{1000 * s['off_axis_mean_m']:.4f} mm ({100 * s['off_axis_mean_m'] / step:.3f}% of a step)"],
        ["off-axis error, worst", f"{1000 * s['off_axis_max_m']:.4f} mm"],
        ["closest approach of any joint to its limit", f"{s['min_joint_margin_rad']:.3f} rad"],
        ["worst tool point - commanded target after a step", f"{1000 * s['max_tracking_error_m']:.3f} mm"],
    ]
    body = ("Command: `python benchmarks/bench_sim.py --only fidelity`. "
            f"One control step (10 Hz, 24 substeps at 240 Hz, max step {100 * step:g} cm) at each of "
            f"{s['points']} grid points spanning the workspace box {env.config.workspace_low} - "
            f"{env.config.workspace_high} m (faces and corners included), {s['probes']} probes "
            f"(axis-aligned full steps and random actions; probes clipped to under half a step at a face are "
            f"skipped), blocks moved out of the way, {s['steps']} control steps in {elapsed:.1f} s. "
            "Goal: at least 95% of the commanded step on average, off-axis error well under the step, "
            "no joint-limit stalls.\n\n" + markdown_table(["measure", "value"], rows))
    if not quick:
        write_section("sim_fidelity", "Simulator: action fidelity over the workspace box", body,
                      dict(s, grid=list(grid), probes_per_point=probes, seconds=elapsed))
    print(body)


# -- in-process throughput ---------------------------------------------------------------------------
def _record_episode_plan(env: KukaBlockEnv, steps: int, seed: int):
    """Run the noisy expert for ``steps`` control steps.

    Returns ``(plan, actions, joint_targets, final_obs)``: plan = (seed, steps) per episode; the expert's
    actions and the joint targets the controller commanded, per step; the last observation.
    """
    targets: list[list[float]] = []
    actions: list[np.ndarray] = []
    ik = env.scene._ik

    def recording_ik(tool_target):
        joints = ik(tool_target)
        targets.append(joints.tolist())
        return joints

    env.scene._ik = recording_ik
    expert = make_expert(env.task, noise=0.3, seed=seed)
    rng = np.random.default_rng(seed)
    plan, total = [], 0
    try:
        while total < steps:
            episode_seed = int(rng.integers(2**31))
            obs, _ = env.reset(seed=episode_seed)
            n = 0
            while total < steps:
                actions.append(expert.act(obs))
                obs, _, terminated, truncated, _ = env.step(actions[-1])
                n += 1
                total += 1
                if terminated or truncated:
                    break
            plan.append((episode_seed, n))
    finally:
        env.scene._ik = ik
    return plan, actions, targets, obs


def _time_env(env: KukaBlockEnv, plan, actions) -> tuple[float, np.ndarray]:
    """Seconds spent in env.step over the plan (resets excluded), and the final observation."""
    spent, k = 0.0, 0
    for episode_seed, n in plan:
        env.reset(seed=episode_seed)
        t0 = time.perf_counter()
        for _ in range(n):
            obs, *_ = env.step(actions[k])
            k += 1
        spent += time.perf_counter() - t0
    return spent, obs


def _time_raw(env: KukaBlockEnv, plan, targets, idle: bool) -> tuple[float, np.ndarray]:
    """Seconds of raw pybullet: per control step, set the recorded joint targets (unless ``idle``) and
    step the physics ``substeps`` times. Resets excluded. Returns the final observation too."""
    scene, c, substeps = env.scene, env.scene.client, env.substeps
    joints, n_joints = scene._joint_indices, scene.num_joints
    gains, forces, zeros = scene._gains, scene._forces, [0.0] * n_joints
    step_sim, motor, mode = p.stepSimulation, p.setJointMotorControlArray, p.POSITION_CONTROL
    spent, k = 0.0, 0
    for episode_seed, n in plan:
        env.reset(seed=episode_seed)
        t0 = time.perf_counter()
        for _ in range(n):
            if not idle:
                motor(scene.kuka, joints, mode, targetPositions=targets[k], targetVelocities=zeros,
                      positionGains=gains, forces=forces, physicsClientId=c)
            for _ in range(substeps):
                step_sim(physicsClientId=c)
            k += 1
        spent += time.perf_counter() - t0
    return spent, env._observe()


def bench_throughput(quick: bool) -> None:
    steps, repeats = (300, 3) if quick else (2000, 5)
    rows, raw = [], {}
    for task in TASKS:
        env = KukaBlockEnv(task=task)
        try:
            # Record once, then replay the same actions open loop (the physics is deterministic).
            plan, actions, targets, obs_ref = _record_episode_plan(env, steps, seed=0)
            t_env, t_raw, t_idle = [], [], []
            same = True
            for _ in range(repeats):
                e, obs_env = _time_env(env, plan, actions)
                r, obs_raw = _time_raw(env, plan, targets, idle=False)
                i, _ = _time_raw(env, plan, targets, idle=True)
                same &= obs_env.tobytes() == obs_raw.tobytes() == obs_ref.tobytes()
                t_env.append(e)
                t_raw.append(r)
                t_idle.append(i)
        finally:
            env.close()
        me, mr, mi = median(t_env), median(t_raw), median(t_idle)
        raw[task] = dict(steps=steps, repeats=repeats, env_s=t_env, raw_replay_s=t_raw, raw_idle_s=t_idle,
                         replay_identical=same, env_steps_per_s=steps / me, raw_replay_steps_per_s=steps / mr,
                         raw_idle_steps_per_s=steps / mi, overhead_vs_replay=me / mr - 1, overhead_vs_idle=me / mi - 1)
        rows.append([task, f"{steps / me:,.0f}", f"{steps / mr:,.0f}", f"{100 * (me / mr - 1):+.1f}%",
                     f"{steps / mi:,.0f}", f"{100 * (me / mi - 1):+.1f}%", "yes" if same else "NO"])
        print(rows[-1])
    body = ("Command: `python benchmarks/bench_sim.py --only throughput`. "
            "Control steps per second in one process (24 physics substeps each), the scripted expert with noise "
            f"0.3 driving {steps} steps per run, median of {repeats} alternating runs, resets excluded. "
            "*raw replay*: plain pybullet on the same scene setting the recorded joint targets and calling "
            "stepSimulation 24 times: the same motion and contacts, without IK, observation or Python "
            "wrapping. *raw idle*: 24 stepSimulation calls per step with nothing commanded (the arm holds "
            "still): cheaper physics, since a moving arm costs the solver more, so the overhead against it "
            "mostly measures the motion, not the wrapper. Goal: the environment adds at most 20% over pure "
            "physics (the replay is that baseline).\n\n"
            + markdown_table(["task", "env steps/s", "raw replay steps/s", "env overhead", "raw idle steps/s",
                              "overhead vs idle", "replay bit-identical"], rows)
            + f"\n\n{load_note()}.")
    if not quick:
        write_section("sim_throughput", "Simulator: in-process speed against raw pybullet", body, raw)
    print(body)


# -- the node over DDS --------------------------------------------------------------------------------
def bench_node(quick: bool) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from dac_kuka_sim import conversions
    from dac_msgs.msg import Transition
    from dac_msgs.srv import ResetEpisode
    from geometry_msgs.msg import TwistStamped

    steps, repeats = (300, 2) if quick else (2000, 3)
    env_vars = dict(os.environ, ROS_DOMAIN_ID=str(random.SystemRandom().randint(101, 200)),
                    ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    os.environ.update({k: env_vars[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    log = Path(tempfile.mkdtemp(prefix="bench_sim_node.")) / "kuka_sim.log"
    print(f"kuka_sim log: {log}")
    proc = ros2run("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "auto_reset:=false", log=log, env=env_vars)
    rclpy.init()
    node = rclpy.create_node("bench_sim_client")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    received: list[tuple[float, Transition]] = []
    sub = node.create_subscription(Transition, "transition", lambda m: received.append((time.perf_counter(), m)),
                                   QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    pub = node.create_publisher(TwistStamped, "delta_twist_cmds",
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    reset = node.create_client(ResetEpisode, "reset_episode")

    def spin_until(predicate, timeout=30.0):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError("the kuka_sim node did not answer")
            executor.spin_once(timeout_sec=0.05)

    def call_reset(seed: int) -> np.ndarray:
        future = reset.call_async(ResetEpisode.Request(task="", target=-1, seed=seed, evaluation=False))
        spin_until(future.done)
        return np.frombuffer(future.result().observation, np.float32).copy()

    def node_run() -> tuple[float, list[float]]:
        expert = make_expert("KukaReach-v0", noise=0.3, seed=1)
        rng = np.random.default_rng(1)
        latencies = []
        t0 = time.perf_counter()
        obs = call_reset(int(rng.integers(2**31)))
        for _ in range(steps):
            count = len(received)
            action = expert.act(obs)
            sent = time.perf_counter()
            pub.publish(conversions.action_to_twist(action, 0.1, 0.03))
            while len(received) == count:
                executor.spin_once(timeout_sec=5.0)
            arrived, msg = received[-1]
            latencies.append(arrived - sent)
            obs = np.frombuffer(msg.next_observation, np.float32)
            if msg.terminated or msg.truncated:
                obs = call_reset(int(rng.integers(2**31)))
        return time.perf_counter() - t0, latencies

    def inprocess_run(env: KukaBlockEnv) -> float:
        expert = make_expert("KukaReach-v0", noise=0.3, seed=1)
        rng = np.random.default_rng(1)
        t0 = time.perf_counter()
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        for _ in range(steps):
            obs, _, terminated, truncated, _ = env.step(expert.act(obs))
            if terminated or truncated:
                obs, _ = env.reset(seed=int(rng.integers(2**31)))
        return time.perf_counter() - t0

    env = KukaBlockEnv()
    try:
        spin_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0)
        if not reset.wait_for_service(timeout_sec=30.0):
            raise TimeoutError("reset_episode not available")
        node_run()  # warm-up
        t_node, t_local, lat = [], [], []
        for _ in range(repeats):
            t, latencies = node_run()
            t_node.append(t)
            lat.extend(latencies)
            t_local.append(inprocess_run(env))
    finally:
        env.close()
        code = stop(proc)
        node.destroy_node()
        rclpy.try_shutdown()
    lat_ms = np.array(lat) * 1000
    rate_node, rate_local = steps / median(t_node), steps / median(t_local)
    result = dict(steps=steps, repeats=repeats, node_s=t_node, inprocess_s=t_local, node_steps_per_s=rate_node,
                  inprocess_steps_per_s=rate_local, ratio=rate_node / rate_local,
                  latency_median_ms=float(np.median(lat_ms)), latency_p99_ms=float(np.percentile(lat_ms, 99)),
                  latency_max_ms=float(lat_ms.max()), node_exit_code=code)
    rows = [["in-process env (same client loop)", f"{rate_local:,.0f}", "-", "-"],
            ["kuka_sim node, lockstep over DDS", f"{rate_node:,.0f}", f"{result['latency_median_ms']:.2f}",
             f"{result['latency_p99_ms']:.2f}"]]
    body = ("Command: `python benchmarks/bench_sim.py --only node`. "
            f"Kuka-Reach driven by the noisy scripted expert for {steps} control steps per run (median of "
            f"{repeats} alternating runs), resets through `reset_episode` after each episode (auto_reset false), "
            "as a learner would. Node: `kuka_sim` in its own process (Fast DDS, localhost); client: rclpy "
            "in this process sending a TwistStamped and waiting for its Transition. Latency: command "
            "published -> Transition received, over all steps. Goal: at least 50% of the in-process rate.\n\n"
            + markdown_table(["loop", "steps/s", "latency median (ms)", "latency p99 (ms)"], rows)
            + f"\n\nNode rate / in-process rate: **{100 * result['ratio']:.0f}%**. {load_note()}; the node "
            "and the client each need a core: with another busy process on this 2-core machine they share "
            "one and the ratio drops.")
    if not quick:
        write_section("sim_node", "Simulator: the kuka_sim node in lockstep against in-process", body, result)
    print(body)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=["fidelity", "throughput", "node"], action="append")
    parser.add_argument("--quick", action="store_true",
                        help="fewer steps; prints only (a smoke run, not for the report)")
    args = parser.parse_args()
    chosen = args.only or ["fidelity", "throughput", "node"]
    (ROOT / "benchmarks" / "results").mkdir(exist_ok=True)
    for name in chosen:
        {"fidelity": bench_fidelity, "throughput": bench_throughput, "node": bench_node}[name](args.quick)


if __name__ == "__main__":
    main()
