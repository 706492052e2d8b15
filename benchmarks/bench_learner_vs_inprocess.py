"""DAC on Kuka-Reach over ROS (dac_learner + kuka_sim) against the in-process trainer, same seeds.

    python benchmarks/bench_learner_vs_inprocess.py            # 20 recorded demos, 3 seeds, 10k steps

First records ``--demos`` synthetic-teleop demonstrations (kuka_sim realtime,
synthetic_teleop, demo_recorder: the ``make demo`` path); then, for each seed,
trains once in-process (``TrainingLoop``, the ``dac_train`` path) and once over
ROS (``kuka_sim`` in lockstep and ``dac_learner`` with its default
``max_update_lag``, in separate processes), from the same bags, with the same
agent settings, training seeds and evaluation episodes. Reports env steps and
wall time to the first evaluation at 90 % success, and the total wall time
(ROS: from starting the two processes to the learner's exit).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from bench_recorder import synthetic_episodes  # noqa: E402
from node_processes import ros2run, stop  # noqa: E402
from report import markdown_table, write_section  # noqa: E402

from dac_ros.core import AgentConfig, DACAgent, variant  # noqa: E402
from dac_ros.core.training import LoopConfig, TrainingLoop, first_step_reaching  # noqa: E402
from dac_ros.plotting import plot_seed_curves  # noqa: E402
from dac_ros.tasks import load_demonstrations, make_env, train_seed  # noqa: E402

TASK = "KukaReach-v0"


def first_time_reaching(evals: list[dict], start: float, threshold: float = 0.9) -> float | None:
    for r in evals:
        if r["success_rate"] >= threshold:
            return r["time"] - start
    return None


def in_process(session: Path, seed: int, loop: LoopConfig) -> dict:
    demos = load_demonstrations(TASK, [session])
    env, eval_env = make_env(TASK, {}), make_env(TASK, {})
    start = time.time()
    agent = DACAgent(env.observation_space.shape[0], env.action_space.shape[0],
                     variant("dac", AgentConfig(subsampling=1)), demos, seed=seed)
    evals: list[dict] = []
    TrainingLoop(agent, env, eval_env, loop, on_eval=lambda r: evals.append({**r, "time": time.time()})).run()
    return {"evals": evals, "wall_s": time.time() - start, "start": start}


def over_ros(session: Path, seed: int, loop: LoopConfig, tmp: Path) -> dict:
    run_dir = tmp / f"ros_seed{seed}"
    start = time.time()
    sim = ros2run("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=lockstep", log=tmp / f"sim{seed}.log")
    learner = ros2run("dac_ros", "dac_learner", "--ros-args", "-p", f"demos:=['{session}']", "-p", f"seed:={seed}",
                      "-p", f"run_dir:={run_dir}", "-p", f"total_steps:={loop.total_steps}",
                      "-p", f"eval_every:={loop.eval_every}", "-p", f"dense_eval_every:={loop.dense_eval_every}",
                      "-p", f"dense_eval_until:={loop.dense_eval_until}", "-p", f"eval_episodes:={loop.eval_episodes}",
                      "-p", f"checkpoint_every:={loop.total_steps}", log=tmp / f"learner{seed}.log")
    try:
        code = learner.wait(1800)
    finally:
        stop(learner)
        stop(sim)
    wall = time.time() - start
    if code != 0:
        raise RuntimeError(f"dac_learner exited with {code}; see {tmp / f'learner{seed}.log'}")
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return {"evals": [r for r in rows if r["kind"] == "eval"], "wall_s": wall, "start": start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=10000)
    parser.add_argument("--eval-every", type=int, default=500)
    parser.add_argument("--eval-episodes", type=int, default=30)
    args = parser.parse_args()
    torch.set_num_threads(1)
    loop_args = dict(total_steps=args.steps, eval_every=args.eval_every, dense_eval_every=args.eval_every,
                     dense_eval_until=args.steps, eval_episodes=args.eval_episodes)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        recorded = synthetic_episodes(tmp, args.demos, seed=0)
        print(f"recorded {recorded['episodes']} episodes ({recorded['successes']} successful)", flush=True)
        session = tmp / "synthetic"
        results = {"in-process": [], "ROS": []}
        for seed in range(args.seeds):
            loop = LoopConfig(**loop_args, train_seed=train_seed(seed))
            for name, fn in (("in-process", lambda: in_process(session, seed, loop)),
                             ("ROS", lambda: over_ros(session, seed, loop, tmp))):
                out = fn()
                out["steps_to_90"] = first_step_reaching(out["evals"], "success_rate", 0.9)
                out["wall_to_90"] = first_time_reaching(out["evals"], out["start"])
                results[name].append(out)
                print(f"{name} seed {seed}: to 90 % {out['steps_to_90']} steps, {out['wall_to_90']} s; "
                      f"final {out['evals'][-1]['success_rate']:.2f}; wall {out['wall_s']:.0f} s", flush=True)

    plot = Path(__file__).resolve().parent / "plots" / "learner_vs_inprocess.png"
    curves = {n: [([r["env_steps"] for r in o["evals"]], [r["success_rate"] for r in o["evals"]]) for o in rs]
              for n, rs in results.items()}
    plot_seed_curves(curves, plot, f"{TASK}, {args.demos} recorded synthetic-teleop demos: ROS vs in-process",
                     "evaluation success rate", hline=0.9)

    def fmt(v, spec="{:.0f}"):
        return "never" if v is None else spec.format(v)

    rows = []
    for seed in range(args.seeds):
        a, b = results["in-process"][seed], results["ROS"][seed]
        rows.append([seed, fmt(a["steps_to_90"]), fmt(b["steps_to_90"]), fmt(a["wall_to_90"]), fmt(b["wall_to_90"]),
                     f"{a['evals'][-1]['success_rate']:.2f}", f"{b['evals'][-1]['success_rate']:.2f}",
                     f"{a['wall_s']:.0f}", f"{b['wall_s']:.0f}", f"{b['wall_s'] / a['wall_s']:.2f}"])
    ratio = statistics.median(b["wall_s"] / a["wall_s"] for a, b in zip(results["in-process"], results["ROS"]))
    body = (f"Command: `python benchmarks/bench_learner_vs_inprocess.py --demos {args.demos} --seeds {args.seeds} "
            f"--steps {args.steps}`. {recorded['episodes']} synthetic-teleop episodes recorded through kuka_sim, "
            f"synthetic_teleop and demo_recorder ({recorded['wall_s']:.0f} s); DAC with the default settings from "
            f"those bags, {args.eval_episodes} noise-free evaluation episodes every {args.eval_every} steps; the same "
            f"seeds, training episodes and evaluation episodes on both paths. ROS: kuka_sim (lockstep) and dac_learner "
            f"(default max_update_lag) as separate processes, wall time from their start to the learner's exit.\n\n"
            + markdown_table(["seed", "steps to 90 % in-process", "steps to 90 % ROS", "wall s to 90 % in-process",
                              "wall s to 90 % ROS", "final success in-process", "final success ROS",
                              "total wall s in-process", "total wall s ROS", "wall ROS / in-process"], rows)
            + f"\n\nMedian wall-time ratio ROS / in-process: **{ratio:.2f}** (goal: at most 1.3).\n\n"
            f"![curves](plots/{plot.name})")
    write_section("learner_vs_inprocess", "dac_learner over ROS against the in-process trainer", body,
                  {"args": vars(args), "recorded": recorded,
                   "results": {n: [{k: v for k, v in o.items()} for o in rs] for n, rs in results.items()}},
                  f"wall time over ROS {ratio:.2f} of in-process (median; goal at most 1.3)")
    print(body)


if __name__ == "__main__":
    main()
