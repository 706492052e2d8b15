"""TD3 alone (``--algo td3``: the environment's reward, no discriminator) against known figures
and against Stable-Baselines3's TD3 run side by side with the same settings.

    python benchmarks/bench_td3_validation.py                                  # Pendulum-v1, 3 seeds, 10k steps
    python benchmarks/bench_td3_validation.py --task Hopper-v5 --steps 50000 --seeds 1

Settings (both learners): 400-300 networks, Adam 1e-3, batch 100, gamma 0.99, tau 0.005,
target noise 0.2 clipped at 0.5, policy delay 2, exploration N(0, 0.1) in [-1, 1] action
units, 1000 random warm-up steps, updates after each episode (as many as its steps).
Evaluation: 10 episodes without noise every ``--eval-every`` steps, same reset seeds for both.
Needs requirements/bench.txt (stable-baselines3; mujoco for Hopper).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown_table, write_section  # noqa: E402

from dac_ros.core import AgentConfig, DACAgent, TD3Config, variant  # noqa: E402
from dac_ros.core.evaluation import evaluate  # noqa: E402
from dac_ros.core.training import LoopConfig, TrainingLoop  # noqa: E402
from dac_ros.plotting import plot_seed_curves  # noqa: E402
from dac_ros.tasks import make_env, train_seed  # noqa: E402

KNOWN = {
    "Pendulum-v1": "about -150 (SB3 rl-zoo TD3: -154 at 20k steps); an earlier TD3 here: -143 after 10k steps",
    "Hopper-v5": "TD3 paper (Fujimoto et al. 2018, Hopper-v1): 3564 max over 1M steps, roughly 1000-2500 by "
                 "100k on its curves; SB3 rl-zoo TD3 Hopper-v3: 3604 at 1M",
}
EVAL_SEED = 1_000_000


def run_ours(task: str, seed: int, steps: int, eval_every: int, episodes: int) -> list[tuple[int, float]]:
    env, eval_env = make_env(task, {}), make_env(task, {})
    # No actor warm-up (SB3 has none): the two learners get the same schedule.
    config = variant("td3", AgentConfig(td3=TD3Config(actor_warmup_updates=0)))
    agent = DACAgent(env.observation_space.shape[0], env.action_space.shape[0], config, seed=seed)
    loop = TrainingLoop(agent, env, eval_env, LoopConfig(total_steps=steps, eval_every=eval_every, dense_eval_until=0,
                                                         eval_episodes=episodes, eval_seed=EVAL_SEED,
                                                         train_seed=train_seed(seed)))
    return [(r["env_steps"], r["mean_return"]) for r in loop.run()]


def run_sb3(task: str, seed: int, steps: int, eval_every: int, episodes: int) -> list[tuple[int, float]]:
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    env, eval_env = make_env(task, {}), make_env(task, {})
    act_dim = env.action_space.shape[0]
    model = TD3("MlpPolicy", env, learning_rate=1e-3, buffer_size=1_000_000, learning_starts=1000, batch_size=100,
                tau=0.005, gamma=0.99, train_freq=(1, "episode"), gradient_steps=-1, policy_delay=2,
                target_policy_noise=0.2, target_noise_clip=0.5,
                action_noise=NormalActionNoise(np.zeros(act_dim), 0.1 * np.ones(act_dim)),
                policy_kwargs=dict(net_arch=[400, 300]), device="cpu", seed=seed)
    rows: list[tuple[int, float]] = []

    def policy(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    class Eval(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                rows.append((self.num_timesteps, evaluate(eval_env, policy, episodes, EVAL_SEED).mean_return))
            return True

    rows.append((0, evaluate(eval_env, policy, episodes, EVAL_SEED).mean_return))
    model.learn(steps, callback=Eval())
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="Pendulum-v1")
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--eval-every", type=int, default=1000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--no-sb3", action="store_true", help="our TD3 only")
    args = parser.parse_args()
    torch.set_num_threads(1)
    learners = {"ours": run_ours} if args.no_sb3 else {"ours": run_ours, "SB3": run_sb3}
    curves: dict[str, list[list[tuple[int, float]]]] = {k: [] for k in learners}
    seconds: dict[str, list[float]] = {k: [] for k in learners}
    for seed in range(args.seeds):
        for name, fn in learners.items():  # side by side, seed by seed
            start = time.perf_counter()
            curves[name].append(fn(args.task, seed, args.steps, args.eval_every, args.eval_episodes))
            seconds[name].append(time.perf_counter() - start)
            print(name, seed, curves[name][-1][-1], f"{seconds[name][-1]:.0f}s", flush=True)

    slug = args.task.lower().replace("-", "_")
    plot = Path(__file__).resolve().parent / "plots" / f"td3_{slug}.png"
    plot_seed_curves({k: [([x for x, _ in c], [y for _, y in c]) for c in v] for k, v in curves.items()}, plot,
                     f"TD3 on {args.task} ({args.seeds} seeds, mean and half a std)", "evaluation return")
    checkpoints = sorted({x for c in curves["ours"] for x, _ in c if x > 0})
    marks = [x for x in checkpoints if x in (args.steps // 2, args.steps)] or checkpoints[-1:]
    rows = []
    for name, cs in curves.items():
        for x in marks:
            values = [dict(c)[x] for c in cs if x in dict(c)]
            rows.append([name, x, f"{statistics.median(values):.1f}", ", ".join(f"{v:.0f}" for v in values),
                         f"{statistics.median(seconds[name]):.0f}"])
    body = (f"Command: `python benchmarks/bench_td3_validation.py --task {args.task} --steps {args.steps} "
            f"--seeds {args.seeds}`. Both learners: 400-300, batch 100, 1000 random steps, no actor warm-up, updates after each "
            f"episode, exploration N(0, 0.1); evaluation {args.eval_episodes} noise-free episodes on fixed seeds.\n\n"
            + markdown_table(["learner", "env steps", "median return", "per seed", "wall s per run (median)"],
                             rows)
            + f"\n\nKnown figures: {KNOWN.get(args.task, 'n/a')}.\n\n![curve](plots/{plot.name})")
    write_section(f"td3_{slug}", f"TD3 validation on {args.task}", body,
                  {"task": args.task, "steps": args.steps, "curves": curves, "seconds": seconds})
    print(body)


if __name__ == "__main__":
    main()
