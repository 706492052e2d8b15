"""Demonstrations without a VR rig: a scripted person records Kuka-Reach episodes at the keyboard and
with the browser page's mouse, through the real nodes; then DAC and BC learn from each set.

    source tools/env.sh && nice -n 5 python benchmarks/bench_teleop_demos.py [--demos 20] [--seeds 3] [--steps 10000]

1. Recording. Per input: ``kuka_sim`` (realtime, 10 Hz, ``max_episode_steps`` 300: a person is slower
   than the 50-step limit training uses), ``demo_recorder`` (``auto_start``, ``num_episodes``
   ``--demos``, ``exit_when_done``) and the adapter. The person reads what a person sees on the
   screen from the topics: the goal (``episode_goal``), the blocks (``block_poses``) and the tool
   (``ee_pose``), once per reaction time (``--reaction`` s, seeded jitter of +-30 %), and aims
   2 cm above the target block's centre.
   - ``keyboard``: ``keyboard_teleop`` in a real terminal (tmux, ``keys.mode:=toggle``,
     ``keys.speed`` ``--key-speed``): one axis at a time, the key of the axis farthest off, ``k``
     once every axis is within ``--key-stop`` (a person lets go early, knowing the arm coasts
     for a reaction time).
   - ``mouse``: ``web_teleop`` in headless Chromium: the mouse button held on the page's pad
     (it is the clutch) and the pointer moved off the press point like a joystick, in
     proportion to the distance left (full speed from 5 cm), horizontally first; then with
     Shift held, down.
   - ``synthetic``: the project's 6-DOF operator (``synthetic_teleop``), for reference.
   Reported per input: episodes successful, episode length (control steps), wall time per
   episode (goal published to summary).
2. Learning. DAC and BC (in-process, the paper's settings as in ``bench_dac_kuka.py``) on the
   successful episodes of each set, ``--seeds`` seeds, ``--steps`` env steps, evaluated every
   ``--eval-every`` steps on ``--eval-episodes`` noise-free episodes of the standard 50-step
   task (fixed, varied reset seeds); env steps to 90 % and final success (BC: gradient steps
   on its x axis). Runs go two at a time (one torch thread each).

Writes the section ``teleop_demos`` of REPORT.md, ``results/teleop_demos.json`` and a plot.
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import random
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tools"))
import node_processes  # noqa: E402
from bench_dac_kuka import _first_reaching  # noqa: E402
from bench_web_latency import open_page  # noqa: E402
from report import markdown_table, write_section  # noqa: E402

TASK = "KukaReach-v0"
AIM_ABOVE = 0.02
AXIS_KEYS = (("i", ","), ("j", "l"), ("t", "b"))      # +x/-x, +y/-y, +z/-z (keyboard_teleop's keys)
PLOT = HERE / "plots" / "teleop_demos.png"


# ------------------------------------------------------------------------------------------ the scene

class Scene:
    """What the person sees, from the simulator's and recorder's topics."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, QoSReliabilityPolicy

        from dac_kuka_sim.kuka_sim_node import GOAL_QOS
        from dac_msgs.msg import EpisodeGoal, EpisodeSummary
        from geometry_msgs.msg import PoseArray, PoseStamped

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f"person_{uuid.uuid4().hex[:6]}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=50, reliability=QoSReliabilityPolicy.RELIABLE)
        self.goals, self.summaries, self.ee, self.blocks = [], [], None, None
        self.node.create_subscription(EpisodeGoal, "/episode_goal", self.goals.append, GOAL_QOS)
        self.node.create_subscription(EpisodeSummary, "/episode_summary", self._summary, reliable)
        self.node.create_subscription(PoseStamped, "/ee_pose", lambda m: setattr(self, "ee", m), reliable)
        self.node.create_subscription(PoseArray, "/block_poses", lambda m: setattr(self, "blocks", m), reliable)
        self.summary_times: dict[int, float] = {}

    def _summary(self, msg) -> None:
        self.summaries.append(msg)
        self.summary_times.setdefault(int(msg.episode_id), time.monotonic())

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.02, max(deadline - time.monotonic(), 0.0)))

    def error(self, target: int) -> np.ndarray:
        """Target (2 cm above the block's centre) minus tool, metres."""
        block, ee = self.blocks.poses[target].position, self.ee.pose.position
        return np.array([block.x - ee.x, block.y - ee.y, block.z + AIM_ABOVE - ee.z])

    def ended(self, episode_id: int) -> bool:
        return any(int(s.episode_id) == episode_id for s in self.summaries)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


# ------------------------------------------------------------------------------------------ the people

class Terminal:
    """keyboard_teleop in a tmux pane on a private server (a real pseudo-terminal)."""

    def __init__(self, args: list[str], log: Path):
        self.socket = f"bench_{uuid.uuid4().hex[:8]}"
        command = " ".join(shlex.quote(a) for a in (str(node_processes.ROS2RUN), "dac_ros", "keyboard_teleop", *args))
        self._tmux("new-session", "-d", "-x", "200", "-y", "30",
                   f"bash --norc --noprofile -c {shlex.quote(command + ' 2>' + shlex.quote(str(log)))}")

    def _tmux(self, *args: str) -> str:
        return subprocess.run(["tmux", "-L", self.socket, "-f", "/dev/null", *args], check=True,
                              capture_output=True, text=True, timeout=30).stdout

    def press(self, key: str) -> None:
        self._tmux("send-keys", "-l", key)

    def screen(self) -> str:
        return self._tmux("capture-pane", "-p", "-J")

    def close(self) -> None:
        try:
            self._tmux("send-keys", "q")
            time.sleep(1.0)
        except subprocess.SubprocessError:
            pass
        subprocess.run(["tmux", "-L", self.socket, "kill-server"], capture_output=True, timeout=30)


class KeyboardPerson:
    """Toggle mode, one axis at a time: the key of the axis farthest off; k once all are close."""

    def __init__(self, terminal: Terminal, stop_within: float):
        self.terminal, self.stop_within = terminal, stop_within
        self.moving: str | None = None

    def begin(self) -> None:
        self.terminal.press(" ")          # the clutch on, for the whole session

    def act(self, error: np.ndarray) -> None:
        far = np.abs(error) > self.stop_within
        key = None
        if far.any():
            axis = int(np.argmax(np.where(far, np.abs(error), -1.0)))
            key = AXIS_KEYS[axis][0 if error[axis] > 0 else 1]
        if key != self.moving:
            self.terminal.press(key or "k")
            self.moving = key

    def rest(self) -> None:
        if self.moving is not None:
            self.terminal.press("k")
            self.moving = None


class MousePerson:
    """The page's pad as a joystick: the button held (the clutch), the pointer off the press point.

    The mouse is driven through Chrome's input events (DevTools ``Input.dispatchMouseEvent``, what
    a real mouse produces), one press per episode and a move per look: WebDriver's action chains
    start every chain with the button up, which ends a drag."""

    SHIFT = 8   # the DevTools modifier bit

    def __init__(self, driver, radius: float, full_speed_at: float = 0.05, settle: float = 0.01):
        self.driver, self.radius, self.full, self.settle = driver, radius, full_speed_at, settle
        rect = driver.execute_script("const r = document.getElementById('pad').getBoundingClientRect();"
                                     "return [r.left + r.width / 2, r.top + r.height / 2];")
        self.centre = np.array(rect, dtype=float)
        self.offset = np.zeros(2)      # where the pointer is, relative to the press point (pixels)
        self.pressed = False
        self.shift = False

    def _mouse(self, kind: str, offset: np.ndarray, buttons: int) -> None:
        x, y = self.centre + offset
        self.driver.execute_cdp_cmd("Input.dispatchMouseEvent", {
            "type": kind, "x": float(x), "y": float(y), "button": "left", "buttons": buttons,
            "clickCount": 1 if kind != "mouseMoved" else 0, "modifiers": self.SHIFT if self.shift else 0})

    def begin(self) -> None:
        pass

    def act(self, error: np.ndarray) -> None:
        # Horizontally first; down once above the block, back to horizontal only if 2.5 x as far off.
        off = np.hypot(error[0], error[1])
        horizontal = off > (2.5 * self.settle if self.shift else self.settle)
        if horizontal:   # up = +x, left = +y
            self.shift, velocity = False, np.array([-error[1], -error[0]])
        else:            # with Shift: left = +y, up = +z
            self.shift, velocity = True, np.array([-error[1], -error[2]])
        size = np.linalg.norm(velocity)
        target = np.zeros(2) if size < self.settle / 2 else \
            velocity / size * self.radius * min(size / self.full, 1.0)
        if not self.pressed:
            self._mouse("mousePressed", np.zeros(2), 1)
            self.pressed, self.offset = True, np.zeros(2)
        self.offset = np.round(target)
        self._mouse("mouseMoved", self.offset, 1)

    def rest(self) -> None:
        if self.pressed:
            self.shift = False
            self._mouse("mouseReleased", self.offset, 0)
        self.pressed, self.offset = False, np.zeros(2)


# ------------------------------------------------------------------------------------------ recording

def record(kind: str, args, work: Path, seed: int) -> dict[str, Any]:
    """``args.demos`` episodes by one person (``kind``); their bags' session, lengths and times."""
    from dac_ros.tasks import demo_seed

    out = work / kind
    out.mkdir(parents=True)
    procs: list[subprocess.Popen] = []

    def start(package: str, executable: str, *ros_args: str) -> subprocess.Popen:
        procs.append(node_processes.ros2run(package, executable, "--ros-args", *ros_args,
                                            log=out / f"{executable}.log"))
        return procs[-1]

    # No camera images: the person reads the topics, and rendering would slow the realtime simulator.
    start("dac_kuka_sim", "kuka_sim", "-p", "mode:=realtime", "-p", "max_episode_steps:=300", "-p", f"seed:={seed}")
    recorder = start("dac_ros", "demo_recorder", "-p", f"output_dir:={out}", "-p", f"session:={kind}",
                     "-p", f"operator:={kind}", "-p", f"num_episodes:={args.demos}", "-p", "exit_when_done:=true",
                     "-p", f"reset_seed:={demo_seed(seed)}")
    scene, person, terminal, driver = Scene(), None, None, None
    rng = random.Random(seed)
    lengths, times, successes = [], [], []
    try:
        if kind == "synthetic":
            start("dac_ros", "synthetic_teleop", "-p", f"seed:={seed}")
        elif kind == "keyboard":
            terminal = Terminal(["--ros-args", "-p", "keys.mode:=toggle", "-p", f"keys.speed:={args.key_speed}"],
                                out / "keyboard_teleop.log")
            person = KeyboardPerson(terminal, args.key_stop)
        else:
            start("dac_ros", "web_teleop", "-p", "web.port:=0")
            urls: list[str] = []
            deadline = time.monotonic() + 120
            while not urls and time.monotonic() < deadline:
                scene.spin(0.2)
                urls = re.findall(r"open (http://\S+) in a browser", (out / "web_teleop.log").read_text())
            if not urls:
                raise RuntimeError(f"web_teleop printed no URL:\n{(out / 'web_teleop.log').read_text()[-2000:]}")
            driver = open_page(urls[0])
            person = MousePerson(driver, radius=100.0)
        if person is not None:
            scene.spin(3.0)
            person.begin()
        seen, first_goal = -1, None
        deadline = time.monotonic() + args.demos * 60 + 120
        while recorder.poll() is None and time.monotonic() < deadline:
            scene.spin(0.05)
            if not scene.goals or scene.ee is None or scene.blocks is None:
                continue
            goal = scene.goals[-1]
            if int(goal.episode_id) == seen or scene.ended(int(goal.episode_id)):
                continue
            seen = int(goal.episode_id)
            began = time.monotonic()
            first_goal = began if first_goal is None else first_goal
            while not scene.ended(seen) and recorder.poll() is None and time.monotonic() < deadline:
                if person is not None:
                    person.act(scene.error(int(goal.target)))
                    scene.spin(args.reaction * rng.uniform(0.7, 1.3))
                else:
                    scene.spin(0.05)
            if person is not None:
                person.rest()
            if scene.ended(seen):
                summary = next(s for s in scene.summaries if int(s.episode_id) == seen)
                lengths.append(int(summary.length))
                successes.append(bool(summary.success))
                times.append(scene.summary_times[seen] - began)
                print(f"  {kind}: episode {len(lengths)}: {'success' if summary.success else 'failure'} in "
                      f"{summary.length} steps, {times[-1]:.1f} s", flush=True)
        if recorder.poll() is None:
            raise RuntimeError(f"{kind}: the recorder did not finish in time:\n"
                               f"{(out / 'demo_recorder.log').read_text()[-3000:]}")
        finished = time.monotonic()
    finally:
        if driver is not None:
            driver.quit()
        if terminal is not None:
            terminal.close()
        scene.close()
        for proc in procs:
            node_processes.stop(proc)
    from dac_ros.bags import find_bags, read_bag

    episodes = [e for bag in find_bags([out / kind]) for e in read_bag(bag).episodes]
    return {"session": str(out / kind), "lengths": [int(e.length) for e in episodes],
            "successes": [bool(e.success) for e in episodes],
            "wall_s_per_episode": (finished - first_goal) / max(len(episodes), 1),
            "person_view": {"lengths": lengths, "successes": successes, "wall_s": times}}


# ------------------------------------------------------------------------------------------ learning

def learn(job: tuple[str, str, str, int, dict]) -> dict[str, Any]:
    kind, algo, session, seed, cfg = job
    import torch

    torch.set_num_threads(1)
    from bench_dac_kuka import run

    from dac_ros.core import AgentConfig
    from dac_ros.core.training import LoopConfig
    from dac_ros.tasks import load_demonstrations, train_seed

    demos = load_demonstrations(TASK, session)
    loop = LoopConfig(total_steps=cfg["steps"], eval_every=cfg["eval_every"], dense_eval_every=0,
                      dense_eval_until=0, eval_episodes=cfg["eval_episodes"], train_seed=train_seed(seed))
    if algo == "bc":
        loop = LoopConfig(total_steps=cfg["bc_steps"], eval_every=cfg["bc_eval_every"], dense_eval_every=0,
                          dense_eval_until=0, eval_episodes=cfg["eval_episodes"], train_seed=loop.train_seed)
    started = time.monotonic()
    out = run(algo, TASK, seed, demos, loop,
              AgentConfig(subsampling=1, expert_absorbing_weight=cfg["absorbing_weight"]))
    print(f"  {kind} {algo} seed {seed}: final success {out['evals'][-1]['success_rate']:.2f} "
          f"({time.monotonic() - started:.0f} s)", flush=True)
    return {"kind": kind, "algo": algo, "seed": seed, "demos": len(demos), "evals": out["evals"],
            "x_key": out["x_key"], "wall_s": time.monotonic() - started}


# ------------------------------------------------------------------------------------------ the report

def report(rec: dict[str, dict], runs: list[dict], args, minutes: float) -> None:
    from dac_ros.plotting import plot_seed_curves

    rec_rows = []
    for kind, r in rec.items():
        ok = sum(r["successes"])
        rec_rows.append([kind, f"{ok} of {len(r['successes'])}", f"{np.median(r['lengths']):.0f}",
                         f"{min(r['lengths'])}-{max(r['lengths'])}", f"{r['wall_s_per_episode']:.1f}"])
    learn_rows, curves = [], {}
    for kind in (k for k in rec if k != "synthetic"):
        for algo in ("dac", "bc"):
            rs = sorted((r for r in runs if r["kind"] == kind and r["algo"] == algo), key=lambda r: r["seed"])
            if not rs:
                continue
            reach = [_first_reaching(r) for r in rs]
            learn_rows.append([kind, algo, rs[0]["demos"], ", ".join(str(r["seed"]) for r in rs),
                               ", ".join("never" if x is None else str(x) for x in reach),
                               ", ".join(f"{r['evals'][-1]['success_rate']:.2f}" for r in rs),
                               ", ".join(f"{max(e['success_rate'] for e in r['evals']):.2f}" for r in rs),
                               f"{np.median([r['wall_s'] for r in rs]):.0f}"])
            if algo == "dac":
                curves[f"DAC from {kind} demonstrations"] = [
                    ([e["env_steps"] for e in r["evals"]], [e["success_rate"] for e in r["evals"]]) for r in rs]
    PLOT.parent.mkdir(exist_ok=True)
    plot_seed_curves(curves, PLOT, f"DAC on {TASK} from teleoperated demonstrations", "evaluation success rate",
                     hline=0.9)
    dac_reach = {row[0]: row[4] for row in learn_rows if row[1] == "dac"}
    body = (
        f"Command: `nice -n 5 python benchmarks/bench_teleop_demos.py --demos {args.demos} --seeds {args.seeds} "
        f"--steps {args.steps} --absorbing-weight {args.absorbing_weight:g}` ({minutes:.0f} min). A scripted person records {args.demos} {TASK} episodes per "
        f"input through the real nodes (`kuka_sim` realtime at 10 Hz with a 300-step limit, `demo_recorder`, the "
        f"adapter), reading the goal, the blocks and the tool from the topics once per reaction time "
        f"({args.reaction:g} s +-30 %) and aiming 2 cm above the target block. *keyboard*: `keyboard_teleop` in a "
        f"tmux terminal, toggle mode at {args.key_speed:g} m/s, one axis at a time, `k` once every axis is within "
        f"{100 * args.key_stop:g} cm. *mouse*: `web_teleop` in headless Chromium, the button held on the page's "
        f"pad and the pointer moved off the press point like a joystick (full speed, 0.2 m/s, from 5 cm away), "
        f"horizontally first, then down with Shift. *synthetic*: the 6-DOF operator (`synthetic_teleop`), for "
        f"reference. Episodes and lengths are the saved bags'; wall time per episode is the recording's (the "
        f"first goal to the last bag) over its episodes, resets included.\n\n"
        + markdown_table(["input", "successful", "length median (steps)", "length range", "wall s per episode"],
                         rec_rows)
        + f"\n\nThen DAC and BC (paper settings, as in `bench_dac_kuka.py`; DAC with the demonstrations' absorbing "
        f"transitions weighted {args.absorbing_weight:g}, `expert_absorbing_weight`, see the late-decay section) "
        f"on the successful episodes of each set, "
        f"evaluated on {args.eval_episodes} noise-free episodes of the standard 50-step task every "
        f"{args.eval_every} env steps (BC: every {args.bc_eval_every} of {args.bc_steps} gradient steps).\n\n"
        + markdown_table(["demonstrations", "algorithm", "episodes", "seeds", "steps to 90 % (DAC: env steps; BC: "
                          "gradient steps)", "final success", "peak success", "wall s per run"], learn_rows)
        + f"\n\n![DAC success curves from keyboard and mouse demonstrations](plots/{PLOT.name})")
    headline = (f"DAC from keyboard demonstrations reaches 90 % at {dac_reach.get('keyboard', '-')} env steps, "
                f"from mouse demonstrations at {dac_reach.get('mouse', '-')}")
    write_section("teleop_demos", "Demonstrations from the keyboard and the browser, and what DAC learns from them",
                  body, {"recording": rec, "runs": runs,
                         "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}},
                  headline=headline)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--eval-every", type=int, default=500)
    parser.add_argument("--eval-episodes", type=int, default=30)
    parser.add_argument("--bc-steps", type=int, default=10_000)
    parser.add_argument("--bc-eval-every", type=int, default=1000)
    parser.add_argument("--reaction", type=float, default=0.25, help="seconds between the person's looks")
    parser.add_argument("--key-speed", type=float, default=0.12, help="keyboard_teleop speed, m/s")
    parser.add_argument("--key-stop", type=float, default=0.015, help="the keyboard person stops an axis this close")
    parser.add_argument("--inputs", nargs="+", default=["keyboard", "mouse", "synthetic"])
    parser.add_argument("--absorbing-weight", type=float, default=4.0,
                        help="DAC's expert_absorbing_weight (the paper: 1; for teleoperated demonstrations: 4)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep", type=Path, help="keep the recordings here")
    args = parser.parse_args()

    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["OMP_NUM_THREADS"] = "1"
    started = time.monotonic()
    work = Path(tempfile.mkdtemp(prefix="bench_teleop_demos_")) if args.keep is None else args.keep
    print(f"ROS domain {os.environ['ROS_DOMAIN_ID']}, working in {work}", flush=True)
    rec = {}
    for kind in args.inputs:
        print(f"recording: {kind}", flush=True)
        rec[kind] = record(kind, args, work, args.seed)
    cfg = {"steps": args.steps, "eval_every": args.eval_every, "eval_episodes": args.eval_episodes,
           "bc_steps": args.bc_steps, "bc_eval_every": args.bc_eval_every, "absorbing_weight": args.absorbing_weight}
    jobs = [(kind, algo, rec[kind]["session"], seed, cfg) for kind in args.inputs if kind != "synthetic"
            for algo in ("dac", "bc") for seed in range(args.seeds)]
    print(f"learning: {len(jobs)} runs, {args.jobs} at a time", flush=True)
    with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
        runs = pool.map(learn, jobs, chunksize=1)
    report(rec, runs, args, (time.monotonic() - started) / 60)
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
