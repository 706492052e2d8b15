"""The early stop, rule against rule: where each stops, what its evaluations cost, and how good the
policy it stops on is on layouts that chose nothing.

    source tools/env.sh && python benchmarks/bench_stop_rule.py [--seeds 0 1 2] [--jobs 1]

1. Records 20 Kuka-Reach demonstrations with the synthetic operator (novice preset) through the
   real nodes, once, as ``make demo`` does (``bench_decay.record``), into ``<work>/demos``.
2. Trains DAC on them with ``dac_train`` and ``make demo``'s learner settings (absorbing weight
   4, idle action 0.05, 30 evaluation layouts every 500 env steps, stop with patience 3 at 0.9
   unless the rule says otherwise, at most 10,000 env steps) under each stop rule, one process
   per run (resumable: a finished
   run is kept): ``in-a-row`` (3 evaluations 500 env steps apart, on the same layouts) and
   ``confirm`` (``--stop-confirm --eval-give-up``: one policy on 3 disjoint sets of layouts,
   back to back, and an evaluation ends once 0.9 is out of reach) and ``confirm-0.95`` (the same
   at 0.95: does a higher target make the deployed policy's held-out success safe?). In-process, a
   seed trains identically under every rule until its first evaluation at 0.9: only the rule differs.
3. Scores the policy each run stopped on (``latest.pt``) on 100 held-out layouts
   (``dac_ros.tasks.HELD_OUT_SEED``), which neither training nor its evaluations saw.

Counts (env steps, evaluation episodes and steps, held-out success) do not depend on the
machine; the wall times are measured side by side, one run at a time with ``--jobs 1``.
Writes the section ``stop_rule`` of REPORT.md.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import sys
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tools"))
from bench_decay import record  # noqa: E402
from demo import STOP_AT_SUCCESS  # noqa: E402
from report import markdown_table, write_section  # noqa: E402
from run_pool import run_all  # noqa: E402

TASK = "KukaReach-v0"
#: Rule name -> its dac_train flags.
CONFIRM = ["--stop-confirm", "--eval-give-up"]
#: make demo's rule: confirm at its target (tools/demo.py).
MAKE_DEMO = f"confirm-{STOP_AT_SUCCESS}"
RULES = {"in-a-row": [], "confirm": CONFIRM, MAKE_DEMO: [*CONFIRM, "--stop-at-success", str(STOP_AT_SUCCESS)]}
#: The success the first column times every rule to.
FIRST = 0.9
#: make demo's learner settings (tools/demo.py's defaults), with the stop at 0.9 that the rules vary.
SETTINGS = ["--preset", "teleop", "--steps", "10000", "--eval-every", "500",
            "--dense-eval-every", "0", "--eval-episodes", "30", "--stop-at-success", "0.9", "--stop-patience", "3",
            "--checkpoint-every", "1000"]
HELD_OUT = 100


def run_dir(args: argparse.Namespace, rule: str, seed: int) -> Path:
    return args.work / f"{rule}-s{seed}"


def train_command(out: Path, session: Path, demos: int, seed: int, flags: list[str]) -> list[str]:
    """``dac_train`` for DAC on ``demos`` of the recording ``session`` with ``flags`` into ``out``, or resuming
    it from its checkpoint."""
    if (out / "checkpoints" / "latest.pt").exists():
        return [sys.executable, "-m", "dac_ros.train_cli", "--resume", str(out), "--no-progress"]
    return [sys.executable, "-m", "dac_ros.train_cli", "--task", TASK, "--demo-source", str(session),
            "--demos", str(demos), "--algo", "dac", "--seed", str(seed), *flags, "--run-dir", str(out),
            "--no-progress"]


def command(args: argparse.Namespace, session: Path, rule: str, seed: int) -> list[str]:
    return train_command(run_dir(args, rule, seed), session, args.demos, seed, [*SETTINGS, *RULES[rule]])


def finished(out: Path) -> bool:
    from dac_ros.core.training import LoopConfig, target_held
    from dac_ros.run_dir import Run

    if not (out / "config.json").exists():
        return False
    run = Run(out)
    evals, loop = run.evaluations(), LoopConfig(**run.settings()["loop"])
    return bool(evals) and (target_held(evals, loop) or evals[-1]["env_steps"] >= loop.total_steps)


def held_out(out: Path) -> dict[str, Any]:
    """The stopped-on policy (``latest.pt``) on the held-out layouts, scored once and kept."""
    path = out / "held_out.json"
    if not path.exists():
        from dac_ros.run_dir import load_checkpoint
        from dac_ros.selection import load_agent, score
        from dac_ros.tasks import HELD_OUT_SEED, make_env

        agent = load_agent(load_checkpoint(out / "checkpoints" / "latest.pt"))
        path.write_text(json.dumps(score(agent, lambda: make_env(TASK), HELD_OUT, HELD_OUT_SEED)) + "\n")
    return json.loads(path.read_text())


def summarise(out: Path) -> dict[str, Any]:
    from dac_ros.core.training import LoopConfig, episodes_run, first_step_reaching, target_held
    from dac_ros.run_dir import Run

    run = Run(out)
    rows = run.rows()
    evals = [r for r in rows if r.get("kind") == "eval"]
    loop = LoopConfig(**run.settings()["loop"])
    episodes = [episodes_run(r, loop) for r in evals]
    times = [r["time"] for r in rows if "time" in r]
    return {"stop_step": evals[-1]["env_steps"], "stopped_early": target_held(evals, loop),
            "evaluations": sum(n > 0 for n in episodes), "eval_episodes": sum(episodes),
            "eval_steps": round(sum(n * r["mean_length"] for n, r in zip(episodes, evals))),
            "first_90": first_step_reaching(evals, "success_rate", FIRST),
            "wall_s": times[-1] - times[0], "held_out": held_out(out)["success_rate"]}


def recorded_session(args: argparse.Namespace) -> Path:
    """The recording of ``args.demos`` demonstrations in ``args.work`` (made there once, on a ROS domain of this
    process's own unless ``ROS_DOMAIN_ID`` names one)."""
    args.work = args.work.resolve()
    args.work.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return record(args.work, args.demos)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=1, help="runs at once (1: the wall times are comparable)")
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_stop_rule",
                        help="where the demonstrations and the runs are kept (resumable)")
    args = parser.parse_args()
    session = recorded_session(args)
    pending = [(f"{rule}-s{seed}", command(args, session, rule, seed), args.work / f"{rule}-s{seed}.log")
               for seed in args.seeds for rule in RULES if not finished(run_dir(args, rule, seed))]
    run_all(pending, args.jobs)
    runs = {(rule, seed): summarise(run_dir(args, rule, seed)) for seed in args.seeds for rule in RULES}

    rows = []
    for (rule, seed), r in sorted(runs.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        rows.append([str(seed), rule, str(r["first_90"] or "never"),
                     f"{r['stop_step']}" + ("" if r["stopped_early"] else " (budget)"), str(r["evaluations"]),
                     str(r["eval_episodes"]), str(r["eval_steps"]), f"{r['wall_s']:.0f}", f"{r['held_out']:.2f}"])
    ratio = lambda key: [runs["in-a-row", s][key] / runs["confirm", s][key] for s in args.seeds]  # noqa: E731
    med = lambda xs: float(np.median(xs))  # noqa: E731
    fmt = lambda rule, key: ", ".join(f"{runs[rule, s][key]:.2f}" for s in args.seeds)  # noqa: E731
    steps, evals, wall = ratio("stop_step"), ratio("eval_steps"), ratio("wall_s")
    higher = [runs[MAKE_DEMO, s]["stop_step"] / runs["confirm", s]["stop_step"] for s in args.seeds]
    findings = (
        f"Per seed, in-a-row against confirm: env steps trained {med(steps):.2f}x (median; range "
        f"{min(steps):.2f}-{max(steps):.2f}), evaluation steps {med(evals):.2f}x ({min(evals):.2f}-{max(evals):.2f}), "
        f"wall time {med(wall):.2f}x ({min(wall):.2f}-{max(wall):.2f}). Held-out success of the policy each stopped "
        f"on: confirm {fmt('confirm', 'held_out')}; in-a-row {fmt('in-a-row', 'held_out')}. Confirm at {STOP_AT_SUCCESS} "
        f"against at 0.9: env steps trained {med(higher):.2f}x (median; range {min(higher):.2f}-{max(higher):.2f}), "
        f"held-out success {fmt(MAKE_DEMO, 'held_out')}.")
    body = (
        f"Command: `python benchmarks/bench_stop_rule.py --seeds {' '.join(map(str, args.seeds))}` (one `dac_train` "
        f"process per run, one at a time, one torch thread). {args.demos} novice demonstrations recorded once "
        "through the nodes; DAC in-process with `make demo`'s learner settings (`--preset teleop`, "
        "30 noise-free layouts every 500 env steps, stop with patience 3 at 0.9 unless the rule says otherwise, at most 10,000 env "
        "steps). `in-a-row`: 3 evaluations in a row, 500 env steps apart, on the same 30 layouts. `confirm` "
        "(`--stop-confirm --eval-give-up`): an evaluation at 0.9 or more is followed at once by "
        "the same policy on 30 fresh layouts, then 30 more, and an evaluation gives up once 0.9 is out of reach. "
        f"`{MAKE_DEMO}` (`make demo`'s rule): the same at {STOP_AT_SUCCESS} ({math.ceil(STOP_AT_SUCCESS * 30 - 1e-9)} "
        "of 30 on each of the three sets). "
        "A seed trains identically under every rule until its first evaluation at 0.9. *evaluation steps*: "
        "simulator steps the evaluations took; *wall s*: the run's first to last metrics row; *held-out*: the "
        f"policy the run stopped on (`latest.pt`) on {HELD_OUT} held-out layouts.\n\n"
        + markdown_table(["seed", "rule", "first evaluation at 0.9", "stopped at env step", "evaluations",
                          "evaluation episodes", "evaluation steps", "wall s", "held-out"], rows)
        + "\n\n" + findings + "\n")
    write_section("stop_rule", "The early stop: confirming on fresh layouts against evaluations in a row", body,
                  {"runs": {f"{rule}-s{seed}": r for (rule, seed), r in runs.items()}},
                  headline=f"in-a-row trains {med(steps):.2f}x the env steps of confirm (median); held-out "
                           f"confirm {fmt('confirm', 'held_out')}, in-a-row {fmt('in-a-row', 'held_out')}, "
                           f"{MAKE_DEMO} {fmt(MAKE_DEMO, 'held_out')}")
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
