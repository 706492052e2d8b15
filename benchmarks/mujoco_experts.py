"""MuJoCo experts for the paper's protocol, trained here with the project's own TD3, and the
demonstration files made from them.

    python benchmarks/mujoco_experts.py train --task Hopper-v5              # resumable, 1M env steps
    python benchmarks/mujoco_experts.py status                              # how far every expert got
    python benchmarks/mujoco_experts.py export --task Hopper-v5             # data/mujoco/<task>.npz + provenance

``train`` keeps its run directory in ``runs/experts/<task>-s<seed>`` (checkpoint every
``--checkpoint-every`` env steps, and on SIGINT / SIGTERM); re-running the same command resumes
it. Settings are the TD3 paper's (Fujimoto et al. 2018): 400-300 networks, Adam 1e-3 with no
learning-rate decay, batch 100, exploration N(0, 0.1), 10,000 uniformly random start steps,
updates after each episode; the environment's reward. Evaluation: 10 noise-free episodes every
10,000 env steps. ``export`` rolls out the best checkpoint without noise and writes the
trajectories that run to the 1,000-step time limit as a compressed ``.npz`` (plain arrays; loaded
with ``allow_pickle=False``) with a ``.json`` provenance file: command, seed, revision, expert and
random-policy return (over the kept trajectories), and the reset seeds of any rollout that fell
(skipped: a demonstration that ends in a fall would teach the discriminator that falling is
expert-like).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "runs" / "experts"
DATA = ROOT / "data" / "mujoco"
TASKS = ("Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5")


class Stop(Exception):
    """SIGINT or SIGTERM: save and exit."""


def _stop(signum, frame):  # noqa: ANN001
    raise Stop(signal.Signals(signum).name)


def run_dir(task: str, seed: int) -> Path:
    return RUNS / f"{task}-s{seed}"


def expert_config():
    from dac_ros.core.config import AgentConfig, TD3Config, variant

    td3 = TD3Config(actor_lr_decay=1.0, actor_grad_clip=0.0, actor_warmup_updates=0)
    return variant("td3", AgentConfig(start_steps=10_000, td3=td3))


def train(args: argparse.Namespace) -> int:
    import torch

    from dac_ros.core.agent import DACAgent
    from dac_ros.core.training import LoopConfig, TrainingLoop
    from dac_ros.run_dir import Run, next_checkpoint_step
    from dac_ros.tasks import make_env, train_seed

    torch.set_num_threads(1)
    run = Run(run_dir(args.task, args.seed))
    latest = run.checkpoints / "latest.pt"
    env, eval_env = make_env(args.task, {}), make_env(args.task, {})
    if latest.exists():
        agent = DACAgent.from_state_dict(torch.load(latest, weights_only=True))
        agent.end_episode()
        print(f"resuming {run.path} at {agent.env_steps} env steps", flush=True)
    else:
        agent = DACAgent(env.observation_space.shape[0], env.action_space.shape[0], expert_config(), None,
                         args.seed)
        run.write_settings({"task": args.task, "seed": args.seed, "agent": agent.config.to_dict()})
    loop_cfg = LoopConfig(total_steps=args.steps, eval_every=10_000, dense_eval_until=0, eval_episodes=10,
                          train_seed=train_seed(args.seed))
    next_checkpoint = [next_checkpoint_step(agent.env_steps, args.checkpoint_every)]
    start, start_steps = time.time(), agent.env_steps

    def on_episode(row: dict) -> None:
        if agent.env_steps >= next_checkpoint[0]:
            run.save(agent)
            next_checkpoint[0] = next_checkpoint_step(agent.env_steps, args.checkpoint_every)

    def on_eval(row: dict) -> None:
        row = {**row, "success_rate": row["mean_return"]}  # best.pt = highest return
        run.record_evaluation(agent, row)
        rate = (agent.env_steps - start_steps) / max(1.0, time.time() - start)
        print(f"{args.task} {agent.env_steps:>8d} steps  return {row['mean_return']:8.1f}  "
              f"({rate:.0f} steps/s this session)", flush=True)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        TrainingLoop(agent, env, eval_env, loop_cfg, on_episode=on_episode, on_eval=on_eval).run()
    except Stop as why:
        print(f"{why}: saving at {agent.env_steps} env steps", flush=True)
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        agent.end_episode()
        run.save(agent)
    return 0


def status(args: argparse.Namespace) -> int:
    for path in sorted(RUNS.glob("*-s*")):
        evals = _evaluations(path)
        best = max(evals, key=lambda r: r["mean_return"]) if evals else None
        last = evals[-1] if evals else None
        print(f"{path.name:<22} " + (f"{last['env_steps']:>8d} steps, last {last['mean_return']:.1f}, best "
                                      f"{best['mean_return']:.1f} at {best['env_steps']}" if last else "no evaluation"))
    return 0


def _evaluations(path: Path) -> list[dict]:
    from dac_ros.run_dir import Run

    return Run(path).evaluations()


def export(args: argparse.Namespace) -> int:
    import torch

    from dac_ros.core.agent import DACAgent
    from dac_ros.core.episodes import Episode
    from dac_ros.core.evaluation import evaluate, random_policy
    from dac_ros.demo_files import write_npz_demonstrations
    from dac_ros.tasks import make_env

    path = run_dir(args.task, args.seed)
    checkpoint = path / "checkpoints" / "best.pt"
    agent = DACAgent.from_state_dict(torch.load(checkpoint, weights_only=True))
    env = make_env(args.task, {})
    episodes, returns, fell = [], [], []
    attempts = 4 * args.trajectories
    for i in range(attempts):
        if len(episodes) == args.trajectories:
            break
        obs, _ = env.reset(seed=args.demo_seed + i)
        rows: dict[str, list] = {k: [] for k in ("observations", "actions", "next_observations", "rewards")}
        done, term, trunc = False, False, False
        while not done:
            action = agent.act(obs, explore=False)
            nxt, reward, term, trunc, _ = env.step(action)
            for k, v in zip(rows, (obs, action, nxt, reward)):
                rows[k].append(v)
            obs, done = nxt, term or trunc
        if term:   # it fell: not a demonstration of the task (its absorbing state would read as expert-like)
            fell.append(args.demo_seed + i)
            print(f"rollout {i}: fell after {len(rows['rewards'])} steps (return {sum(rows['rewards']):.1f}); "
                  "skipped", flush=True)
            continue
        episodes.append(Episode(*(np.asarray(rows[k], dtype=np.float32) for k in ("observations", "actions",
                                                                                 "next_observations")),
                                terminated=False, truncated=bool(trunc),
                                rewards=np.asarray(rows["rewards"], dtype=np.float32)))
        returns.append(float(np.sum(rows["rewards"])))
        print(f"trajectory {i}: {len(rows['rewards'])} steps, return {returns[-1]:.1f}", flush=True)
    if len(episodes) < args.trajectories:
        raise SystemExit(f"export: only {len(episodes)} of {attempts} rollouts ran to the time limit; the expert "
                         f"at {checkpoint} falls too often to demonstrate")
    last_seed = args.demo_seed + len(episodes) + len(fell) - 1
    lengths = np.array([len(e) for e in episodes], dtype=np.int64)
    target = write_npz_demonstrations(args.out / f"{args.task}.npz", episodes)
    rand = evaluate(env, random_policy(env.action_space.shape[0], args.demo_seed), 10, args.demo_seed)
    revision = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True).stdout.strip()
    evals = _evaluations(path)
    best = max(evals, key=lambda r: r["mean_return"])
    provenance = {
        "task": args.task, "trajectories": args.trajectories, "steps": int(lengths.sum()),
        "expert_return_mean": float(np.mean(returns)), "expert_return_std": float(np.std(returns)),
        "random_return_mean": rand.mean_return,
        "expert": {"trained_with": f"python benchmarks/mujoco_experts.py train --task {args.task} --seed {args.seed} "
                                   f"--steps {evals[-1]['env_steps']}",
                   "checkpoint_env_steps": best["env_steps"], "checkpoint_eval_return": best["mean_return"],
                   "trained_env_steps": evals[-1]["env_steps"],
                   "settings": dataclasses.asdict(expert_config())},
        "command": f"python benchmarks/mujoco_experts.py export --task {args.task} --seed {args.seed} "
                   f"--trajectories {args.trajectories} --demo-seed {args.demo_seed}"
                   + ("" if args.out == DATA else f" --out {args.out}"),
        "demo_reset_seeds": [args.demo_seed, last_seed],
        "skipped_falls": fell,
        "revision": revision, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    target.with_suffix(".json").write_text(json.dumps(provenance, indent=2) + "\n")
    print(f"wrote {target} ({target.stat().st_size / 1e6:.2f} MB): expert return {provenance['expert_return_mean']:.1f}"
          f" +- {provenance['expert_return_std']:.1f}, random {rand.mean_return:.1f}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train (or resume) an expert")
    t.add_argument("--task", choices=TASKS, required=True)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--steps", type=int, default=1_000_000)
    t.add_argument("--checkpoint-every", type=int, default=25_000)
    sub.add_parser("status", help="how far every expert run got")
    e = sub.add_parser("export", help="demonstration file from an expert's best checkpoint")
    e.add_argument("--task", choices=TASKS, required=True)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--trajectories", type=int, default=25)
    e.add_argument("--demo-seed", type=int, default=2_000_000)
    e.add_argument("--out", type=Path, default=DATA, help="folder of the .npz and .json (default: data/mujoco)")
    args = parser.parse_args()
    return {"train": train, "status": status, "export": export}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
