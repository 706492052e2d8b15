"""Training from replayed demonstrations (dac_bag play -> dac_learner live_demos) against training from the files.

    python benchmarks/bench_replay.py            # 20 scripted-demo bags, seeds 0 and 1, 3000 env steps

Writes ``--demos`` scripted-expert episodes (Kuka-Reach, action noise 0.1) as
``demo_recorder``-style bags, one per episode. Then, for each seed, trains
twice with ``kuka_sim`` (lockstep) and ``dac_learner`` as separate processes,
with ``max_update_lag`` 0 (the learner is then deterministic given its expert
buffer): once with ``demos`` naming the bags, once with ``live_demos`` and
``dac_bag play --successful --topics /transition --remap
/transition:=/demonstrations`` feeding it. Reports each evaluation's success
both ways, whether the two curves are identical, whether the expert buffers
are (the environment-reward column aside: the live path leaves it at 0; it is
unused by imitation), the replay's duration and each run's wall time.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import re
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
from replay.scripted_bags import scripted_episodes, write_session  # noqa: E402
from report import markdown_table, write_section  # noqa: E402

TASK = "KukaReach-v0"


def failure(what: str, log: Path) -> RuntimeError:
    tail = log.read_text(errors="replace")[-3000:] if log.exists() else "(no log)"
    return RuntimeError(f"{what}; the end of {log.name}:\n{tail}")


def train(session: Path, seed: int, args, tmp: Path, replay: bool) -> dict:
    name = f"{'replay' if replay else 'files'}_seed{seed}"
    run_dir = tmp / name
    source = ["-p", f"live_demos:={args.demos}"] if replay else ["-p", f"demos:=['{session}']"]
    start = time.time()
    sim = ros2run("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=lockstep", log=tmp / f"{name}.sim.log")
    learner = ros2run("dac_ros", "dac_learner", "--ros-args", *source, "-p", f"seed:={seed}",
                      "-p", f"run_dir:={run_dir}", "-p", f"total_steps:={args.steps}", "-p", "max_update_lag:=0",
                      "-p", f"eval_every:={args.eval_every}", "-p", f"dense_eval_every:={args.eval_every}",
                      "-p", f"dense_eval_until:={args.steps}", "-p", f"eval_episodes:={args.eval_episodes}",
                      "-p", f"checkpoint_every:={args.steps}", log=tmp / f"{name}.learner.log")
    player, replay_s = None, None
    try:
        if replay:
            player = ros2run("dac_ros", "dac_bag", "play", str(session), "--successful", "--task", TASK,
                             "--topics", "/transition", "--remap", "/transition:=/demonstrations",
                             "--rate", str(args.rate), "--wait-for-subscribers", "/demonstrations=1",
                             log=tmp / f"{name}.play.log")
            if player.wait(600) != 0:
                raise failure("dac_bag play failed", tmp / f"{name}.play.log")
            found = re.search(r"done: (\d+) messages in ([\d.]+) s", (tmp / f"{name}.play.log").read_text())
            replay_s = float(found.group(2)) if found else None
        code = learner.wait(1800)
    finally:
        for proc in (player, learner, sim):
            if proc is not None:
                stop(proc)
    wall = time.time() - start
    if code != 0:
        raise failure(f"dac_learner exited with {code}", tmp / f"{name}.learner.log")
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    evals = [(r["env_steps"], r["success_rate"]) for r in rows if r["kind"] == "eval"]
    import torch

    expert = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=True)["expert"]
    return {"evals": evals, "wall_s": wall, "replay_s": replay_s, "expert": np.asarray(expert["data"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--eval-every", type=int, default=500)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--rate", type=float, default=10.0, help="dac_bag play --rate")
    args = parser.parse_args()
    # Our own ROS domain, discovery on this machine only: nothing else running here hears the runs.
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(10, 100)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["OMP_NUM_THREADS"] = "1"
    from dac_kuka_sim.layout import observation_layout

    reward_column = 2 * (observation_layout(TASK).dim + 1) + 3
    results = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        episodes = scripted_episodes(args.demos, task=TASK, seed=0, noise=0.1)
        if not all(e["success"] for e in episodes):
            raise RuntimeError("a scripted demonstration failed; live_demos would wait for it forever")
        session = tmp / "scripted"
        write_session(session, episodes, task=TASK)
        print(f"wrote {len(episodes)} scripted-demo bags to {session}", flush=True)
        for seed in range(args.seeds):
            files = train(session, seed, args, tmp, replay=False)
            replay = train(session, seed, args, tmp, replay=True)
            a, b = files["expert"], replay["expert"]
            others = [c for c in range(a.shape[1]) if c != reward_column]
            same_expert = a.shape == b.shape and np.array_equal(a[:, others], b[:, others])
            results.append({"seed": seed, "files": files, "replay": replay, "same_expert": bool(same_expert),
                            "same_curve": files["evals"] == replay["evals"]})
            print(f"seed {seed}: files {files['evals']}, replay {replay['evals']}, same expert buffer "
                  f"{same_expert}, walls {files['wall_s']:.0f} / {replay['wall_s']:.0f} s", flush=True)

    rows = [[r["seed"], " ".join(f"{s:.2f}" for _, s in r["files"]["evals"]),
             " ".join(f"{s:.2f}" for _, s in r["replay"]["evals"]), "yes" if r["same_curve"] else "no",
             "yes" if r["same_expert"] else "no", f"{r['replay']['replay_s']:.1f}",
             f"{r['files']['wall_s']:.0f}", f"{r['replay']['wall_s']:.0f}"] for r in results]
    evals_at = ", ".join(str(s) for s, _ in results[0]["files"]["evals"])
    body = (f"Command: `nice -n 5 python benchmarks/bench_replay.py --demos {args.demos} --seeds {args.seeds} "
            f"--steps {args.steps}`. {args.demos} scripted-expert Kuka-Reach episodes (noise 0.1) written as "
            f"demo_recorder-style bags; per seed, kuka_sim (lockstep) and dac_learner with max_update_lag 0, "
            f"trained once from the files (`demos`) and once from `dac_bag play --successful --topics /transition "
            f"--remap /transition:=/demonstrations --rate {args.rate:g}` into `live_demos:={args.demos}`. "
            f"{args.eval_episodes} noise-free evaluation episodes at {evals_at} env steps. The expert buffers are "
            f"compared from each run's latest.pt, every column but the environment reward (the live path leaves "
            f"it at 0; imitation does not use it). Load average of the machine at the end: "
            f"{os.getloadavg()[0]:.1f} (shared: the wall times are only indicative).\n\n"
            + markdown_table(["seed", "success, from the files", "success, from the replay", "identical curves",
                              "identical expert buffers", "replay s", "wall s, files", "wall s, replay"], rows))
    raw = {"args": vars(args), "results": [{"seed": r["seed"], "same_curve": r["same_curve"],
                                            "same_expert": r["same_expert"],
                                            **{k: {"evals": r[k]["evals"], "wall_s": r[k]["wall_s"],
                                                   "replay_s": r[k]["replay_s"]} for k in ("files", "replay")}}
                                           for r in results]}
    write_section("replay", "Training from replayed demonstrations against training from the files", body, raw)
    print(body)


if __name__ == "__main__":
    main()
