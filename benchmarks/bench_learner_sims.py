"""dac_learner driving 1, 2 and 4 kuka_sim nodes (lockstep) into one replay buffer: env steps per second.

    source tools/env.sh && python benchmarks/bench_learner_sims.py [--steps 3000] [--sims 1 2 4]

Each configuration starts N simulators under /sim0../simN-1 and one learner
(DAC, 10 scripted Kuka-Reach demonstrations, 1000 random warm-up steps, then one
gradient update per env step by the paper's per-episode schedule), with
evaluation only at the start and the end. The rate is taken between the
learner's checkpoints (every 500 env steps), so start-up and the evaluations
are left out. Everything runs on this machine's 2 cores: simulators, learner
and updates share them.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tools"))

from node_processes import ros2run, stop  # noqa: E402
from report import markdown_table, write_section  # noqa: E402


def run_config(n: int, steps: int, tmp: Path) -> dict:
    sims = [ros2run("dac_kuka_sim", "kuka_sim", "--ros-args", "-r", f"__ns:=/sim{i}", "-p", f"seed:={i}",
                    "-p", f"publish_clock:={'true' if i == 0 else 'false'}", log=tmp / f"sim{n}_{i}.log")
            for i in range(n)]
    run_dir = tmp / f"run{n}"
    namespaces = "[" + ", ".join(f"'/sim{i}'" for i in range(n)) + "]"
    learner = ros2run("dac_ros", "dac_learner", "--ros-args", "-p", f"sim_namespaces:={namespaces}",
                      "-p", f"run_dir:={run_dir}", "-p", f"total_steps:={steps}", "-p", "scripted_demos:=10",
                      "-p", "eval_every:=1000000", "-p", "dense_eval_every:=0", "-p", "eval_episodes:=5",
                      "-p", "checkpoint_every:=500", log=tmp / f"learner{n}.log")
    try:
        learner.wait(60 + steps)
    finally:
        for sim in sims:
            stop(sim)
        stop(learner)
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    marks = [(r["env_steps"], r["time"]) for r in rows if r["kind"] == "checkpoint"]
    # Updates start at 1000 env steps; with several simulators a checkpoint lands at the first episode
    # boundary after its mark, so the phases meet at the first checkpoint at or after 1000.
    boundary = next((i for i, m in enumerate(marks) if m[0] >= 1000), len(marks))
    warm, trained = marks[:boundary + 1], marks[boundary:]

    def rate(points):
        if len(points) < 2:
            return float("nan")
        (s0, t0), (s1, t1) = points[0], points[-1]
        return (s1 - s0) / (t1 - t0)

    return {"sims": n, "steps": steps, "warmup_steps_per_s": rate(warm), "training_steps_per_s": rate(trained),
            "checkpoints": marks, "exit_code": learner.returncode}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--sims", type=int, nargs="+", default=[1, 2, 4])
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["OMP_NUM_THREADS"] = "1"
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sims:
            t0 = time.monotonic()
            result = run_config(n, args.steps, Path(tmp))
            result["wall_s"] = time.monotonic() - t0
            print(f"{n} simulator(s): warm-up {result['warmup_steps_per_s']:.0f} steps/s, "
                  f"training {result['training_steps_per_s']:.0f} steps/s, wall {result['wall_s']:.0f} s")
            results.append(result)
    base = results[0]
    rows = [[r["sims"], f"{r['warmup_steps_per_s']:.0f}", f"{r['warmup_steps_per_s'] / base['warmup_steps_per_s']:.2f}x",
             f"{r['training_steps_per_s']:.0f}", f"{r['training_steps_per_s'] / base['training_steps_per_s']:.2f}x",
             r["exit_code"]] for r in results]
    body = (f"Command: `python benchmarks/bench_learner_sims.py --steps {args.steps}`. `dac_learner` (DAC, 10 scripted "
            "Kuka-Reach demonstrations) driving N `kuka_sim` nodes in lockstep, one replay buffer; rates between "
            "checkpoints: warm-up = the 1000 random-action steps (no updates; up to the first checkpoint at or after "
            "1000), training = after it (one gradient update "
            "per env step, the paper's schedule). All processes share the machine's 2 cores.\n\n"
            + markdown_table(["simulators", "warm-up steps/s", "vs 1", "training steps/s", "vs 1", "learner exit"], rows))
    sims = ", ".join(str(r["sims"]) for r in results)
    headline = (", ".join(f"{r['training_steps_per_s']:.0f}" for r in results)
                + f" env steps/s while training with {sims} simulators")
    write_section("learner_sims", "dac_learner with 1, 2 and 4 simulators", body, {"results": results}, headline)
    print(body)


if __name__ == "__main__":
    main()
