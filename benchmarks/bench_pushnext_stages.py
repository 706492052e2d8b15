"""Kuka-PushNext taken apart: each of its two stages learned on its own, with and without
``approach_fine`` in the observation, by TD3 on a dense reward and by DAC.

    python benchmarks/bench_pushnext_stages.py                     # both stages, td3 and dac, 2 seeds, 16k steps
    python benchmarks/bench_pushnext_stages.py --stages approach --layouts 3 4 --seeds 1

Stages (a wrapper around the simulator's Kuka-PushNext; the blocks, the layouts and the physics
are the task's own):

* ``approach``: from the start pose to the spot the push starts from (``approach_pos``, 9 cm
  behind the block to push); succeeds, and ends, once the tool point is within
  :data:`APPROACH_TOLERANCE` of it. Time limit :data:`APPROACH_LIMIT` steps. Dense reward:
  ``-10 * distance`` (metres).
* ``push``: each episode starts with the tool at that spot (the noise-free scripted expert takes
  it there, steps not counted); succeeds like the task (the block next to its partner).
  Time limit :data:`PUSH_LIMIT` steps. Dense reward: ``-10 * max(gap - 6 cm, 0) - 3 *``
  (tool's distance to the spot).

Observation: layout 4 (the simulator's, with ``approach_fine``) or layout 3 (the same without
its last three entries). DAC learns from ``--demos`` noisy scripted demonstrations of the same
stage (the expert's own episodes, cut the same way) with the paper's settings; ``td3`` is TD3
alone on the dense reward. Evaluation: ``--eval-episodes`` noise-free episodes on fixed seeds,
success of the stage. This locates what the full task's learners cannot do; it is not a way of
training the task.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown_table, write_section  # noqa: E402

from dac_kuka_sim.env import KukaBlockEnv  # noqa: E402
from dac_kuka_sim.experts import make_expert  # noqa: E402
from dac_kuka_sim.layout import PUSH_NEXT, approach_point, observation_layout  # noqa: E402
from dac_ros.core import AgentConfig, DACAgent, TD3Config, variant  # noqa: E402
from dac_ros.core.episodes import Episode  # noqa: E402
from dac_ros.core.training import LoopConfig, TrainingLoop  # noqa: E402
from dac_ros.plotting import plot_seed_curves  # noqa: E402
from dac_ros.tasks import train_seed  # noqa: E402

#: approach stage: success once the tool point is this close to the push's start (metres).
APPROACH_TOLERANCE = 0.015
#: push stage: the expert brings the tool this close to the push's start before the episode begins.
PUSH_START_TOLERANCE = 0.012
APPROACH_LIMIT = 60
PUSH_LIMIT = 40
LAYOUT = observation_layout(PUSH_NEXT)
#: layout 3 = layout 4 without ``approach_fine``
LAYOUT3_DIM = LAYOUT.field("approach_fine").start


class StageEnv(gym.Env):
    """One stage of Kuka-PushNext as an episode of its own (see the module docstring)."""

    def __init__(self, stage: str, layout: int, dense_reward: bool):
        if stage not in ("approach", "push"):
            raise ValueError(f"stage must be 'approach' or 'push', got {stage!r}")
        if layout not in (3, 4):
            raise ValueError(f"layout must be 3 or 4, got {layout}")
        self.env = KukaBlockEnv(PUSH_NEXT, max_episode_steps=10_000)
        self.stage, self.dense_reward = stage, dense_reward
        self.dim = LAYOUT.dim if layout == 4 else LAYOUT3_DIM
        self.limit = APPROACH_LIMIT if stage == "approach" else PUSH_LIMIT
        self.action_space = self.env.action_space
        self.observation_space = gym.spaces.Box(self.env.observation_space.low[:self.dim],
                                                self.env.observation_space.high[:self.dim], dtype=np.float32)
        self.guide = make_expert(PUSH_NEXT, max_step=self.env.max_step)
        self.raw = np.zeros(LAYOUT.dim, np.float32)   # the full layout-4 observation (the expert reads it)
        self.steps = 0

    def _to_approach(self) -> float:
        return float(np.linalg.norm(LAYOUT.metres(self.raw, "approach_pos")))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.raw, info = self.env.reset(seed=seed, options=options)
        if self.stage == "push":
            for _ in range(APPROACH_LIMIT):
                if self._to_approach() < PUSH_START_TOLERANCE:
                    break
                self.raw, *_ = self.env.step(self.guide.act(self.raw))
        self.steps = 0
        return self.raw[:self.dim].copy(), {**info, "success": False}

    def step(self, action):
        self.raw, _, task_done, _, info = self.env.step(action)
        self.steps += 1
        if self.stage == "approach":
            distance = self._to_approach()
            success = distance < APPROACH_TOLERANCE
            dense = -10.0 * distance
        else:
            success = bool(task_done)
            blocks, goal = self.env.block_positions, self.env.goal
            gap = float(np.linalg.norm(blocks[goal.target, :2] - blocks[goal.next_to, :2]))
            spot = approach_point(blocks[goal.target], blocks[goal.next_to])
            dense = -10.0 * max(gap - 0.06, 0.0) - 3.0 * float(np.linalg.norm(self.env.tool_position - spot))
        reward = dense if self.dense_reward else float(success)
        truncated = not success and self.steps >= self.limit
        return self.raw[:self.dim].copy(), reward, success, truncated, {**info, "success": success}

    def close(self) -> None:
        self.env.close()


def stage_demonstrations(stage: str, layout: int, count: int, noise: float, seed: int) -> list[Episode]:
    """``count`` episodes of the noisy scripted expert on the stage (seeded; all kept)."""
    env = StageEnv(stage, layout, dense_reward=False)
    expert = make_expert(PUSH_NEXT, max_step=env.env.max_step, noise=noise, seed=seed)
    demos = []
    for i in range(count):
        obs, _ = env.reset(seed=seed * 10_007 + i)
        rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        done = truncated = False
        while not (done or truncated):
            action = expert.act(env.raw)
            nxt, _, done, truncated, info = env.step(action)
            rows.append((obs, info["applied_action"], nxt))
            obs = nxt
        o, a, n = (np.array(x, np.float32) for x in zip(*rows))
        demos.append(Episode(o, a, n, terminated=bool(done), truncated=bool(truncated)))
    env.close()
    return demos


def run(stage: str, layout: int, algo: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    env, eval_env = StageEnv(stage, layout, algo == "td3"), StageEnv(stage, layout, False)
    demos = None if algo == "td3" else stage_demonstrations(stage, layout, args.demos, args.demo_noise, seed)
    config = variant(algo, AgentConfig(subsampling=1, td3=TD3Config(gamma=args.gamma)))
    agent = DACAgent(env.dim, env.action_space.shape[0], config, demos, seed=seed)
    loop = LoopConfig(total_steps=args.steps, eval_every=args.eval_every, dense_eval_until=0,
                      eval_episodes=args.eval_episodes, train_seed=train_seed(seed))

    def progress(row: dict[str, Any]) -> None:
        print(f"  {stage} layout {layout} {algo} seed {seed}: {row['env_steps']} env steps, "
              f"success {row['success_rate']:.2f}, mean length {row['mean_length']:.1f}", flush=True)

    start = time.perf_counter()
    evals = TrainingLoop(agent, env, eval_env, loop, on_eval=progress).run()
    env.close()
    eval_env.close()
    return {"evals": evals, "seconds": time.perf_counter() - start, "seed": seed,
            "demo_length": None if demos is None else float(np.mean([len(d.actions) for d in demos]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--stages", nargs="+", default=["approach", "push"], choices=["approach", "push"])
    parser.add_argument("--layouts", nargs="+", type=int, default=[3, 4], choices=[3, 4])
    parser.add_argument("--algos", nargs="+", default=["td3", "dac"], choices=["td3", "dac"])
    parser.add_argument("--push-layouts", nargs="+", type=int, default=[4], choices=[3, 4],
                        help="layouts for the push stage (its start needs no precision from the learner)")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=16_000)
    parser.add_argument("--eval-every", type=int, default=2000)
    parser.add_argument("--eval-episodes", type=int, default=30)
    parser.add_argument("--demos", type=int, default=50)
    parser.add_argument("--demo-noise", type=float, default=0.1)
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument("--name", default="pushnext_stages")
    args = parser.parse_args()
    torch.set_num_threads(1)

    results: dict[str, list[dict[str, Any]]] = {}
    for stage in args.stages:
        for layout in (args.layouts if stage == "approach" else args.push_layouts):
            for algo in args.algos:
                label = f"{stage}, layout {layout}, {algo}"
                results[label] = [run(stage, layout, algo, seed, args) for seed in range(args.seeds)]

    rows = []
    for label, runs in results.items():
        finals = [r["evals"][-1]["success_rate"] for r in runs]
        peaks = [max(e["success_rate"] for e in r["evals"]) for r in runs]
        lengths = [r["evals"][-1]["mean_length"] for r in runs]
        first = [next((e["env_steps"] for e in r["evals"] if e["success_rate"] >= 0.8), None) for r in runs]
        rows.append([label, ", ".join(f"{f:.2f}" for f in finals), ", ".join(f"{p:.2f}" for p in peaks),
                     ", ".join("never" if s is None else str(s) for s in first),
                     ", ".join(f"{x:.1f}" for x in lengths)])
    plot = Path(__file__).resolve().parent / "plots" / f"{args.name}.png"
    plot_seed_curves({k: [([e["env_steps"] for e in r["evals"]], [e["success_rate"] for e in r["evals"]]) for r in v]
                      for k, v in results.items()}, plot, "Kuka-PushNext, one stage at a time", "stage success rate",
                     hline=0.8)
    command = " ".join(["python benchmarks/bench_pushnext_stages.py", *sys.argv[1:]])
    body = (f"`{command}`. Each stage of Kuka-PushNext as a task of its own (see the script's docstring): "
            f"`approach` = reach the push's start within {APPROACH_TOLERANCE * 100:.1f} cm "
            f"({APPROACH_LIMIT}-step limit), `push` = from there, the task's success ({PUSH_LIMIT}-step limit). "
            f"`td3`: TD3 alone on a dense reward; `dac`: DAC from {args.demos} noisy scripted demonstrations of "
            f"the stage, paper settings (gamma {args.gamma}). Layout 3 = without `approach_fine`. "
            f"{args.eval_episodes} noise-free evaluation episodes every {args.eval_every} steps, "
            f"{args.seeds} seeds.\n\n"
            + markdown_table(["stage, observation, learner", "final success", "peak success",
                              "env steps to 80 %", "final mean episode length"], rows)
            + f"\n\n![stage success curves](plots/{plot.name})")
    write_section(args.name, "Kuka-PushNext, one stage at a time", body, {"args": vars(args), "results": results})
    print(body)


if __name__ == "__main__":
    main()
