"""Late decay: does DAC keep the success it reached, from teleoperated demonstrations?

    source tools/env.sh && python benchmarks/bench_decay.py [--seeds 0 1 2] [--steps 18000] [--jobs 2]
    python benchmarks/bench_decay.py --report-only          # the report from the runs there are

1. Records ``--demos`` Kuka-Reach demonstrations with the synthetic 6-DOF operator (the
   novice preset), through the real nodes, as ``make demo`` does (``tools/demo.py``'s
   record stage, layouts ``dac_ros.tasks.demo_seed(0) + k``), into ``<work>/demos``, once.
2. Trains every variant on them with ``dac_train``, one process per run, ``--jobs`` at a
   time, each in ``<work>/<variant>-s<seed>``: an interrupted run is resumed from its
   checkpoint, a finished one is kept, so the benchmark can be run again to go on.
3. Reads each run's ``metrics.jsonl``: env steps to 90 %, best and final success, the
   success at 3x the steps to 90 % (the goal: within 5 points of the best there, and at
   the end), and the learned absorbing-state reward along the way (the diagnosis).

Writes the section ``decay`` of REPORT.md, ``results/decay.json`` and two plots.
"""
from __future__ import annotations

import argparse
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
from report import markdown_table, write_section  # noqa: E402
from run_pool import run_all  # noqa: E402

TASK = "KukaReach-v0"
#: The idle threshold of the last variants (``--idle-action``), also in the demonstrations' note.
HESITATION = 0.05
#: A shorter random start: 500 uniformly random env steps and 500 critic updates before the first actor
#: update, instead of 1000 and 1000 (a tenth of a 10k-step budget instead of a fifth).
QUICK_START = ["--start-steps", "500", "--set", "agent.td3.actor_warmup_updates=500"]
QUICK_START_NOTE = "500 random steps and 500 critic updates before the first actor update (not 1000 and 1000)"
#: Larger idle thresholds: near the block the operator slows down (a careful final approach), and a
#: policy that imitates it can stall a few centimetres short of the 5 cm the task needs.
SLOW_APPROACH = (0.1, 0.2)
#: Variant name -> (dac_train flags, what it is).
VARIANTS = {
    "paper": ([], "the paper's settings"),
    "absorbing-weight-4": (["--absorbing-weight", "4"], "the demonstrations' absorbing transitions weighted 4"),
    f"absorbing-weight-4-idle-{HESITATION}": (["--absorbing-weight", "4", "--idle-action", str(HESITATION)],
                                              f"weighted 4, and steps with no action component above {HESITATION} "
                                              "dropped as idle (hesitations)"),
    f"absorbing-weight-4-idle-{HESITATION}-gp-1": (["--absorbing-weight", "4", "--idle-action", str(HESITATION),
                                                    "--gradient-penalty", "1"],
                                                   "as the last, and the discriminator's gradient penalty 1 "
                                                   "instead of the paper's 10 (a sharper reward)"),
    **{f"absorbing-weight-4-idle-{slow}": (["--absorbing-weight", "4", "--idle-action", str(slow)],
                                           f"weighted 4, and every step with no action component above {slow} "
                                           "dropped (the operator's slow final approach too)")
       for slow in SLOW_APPROACH},
    f"absorbing-weight-4-idle-{HESITATION}-start-500": (["--absorbing-weight", "4", "--idle-action", str(HESITATION),
                                                       *QUICK_START],
                                                      f"weighted 4, idle {HESITATION}, and {QUICK_START_NOTE}"),
    f"absorbing-weight-4-idle-{HESITATION}-gp-1-start-500": (["--absorbing-weight", "4", "--idle-action",
                                                            str(HESITATION), "--gradient-penalty", "1",
                                                            *QUICK_START],
                                                           f"weighted 4, idle {HESITATION}, gradient penalty 1, and {QUICK_START_NOTE}"),
}
PLOT = HERE / "plots" / "decay.png"
PLOT_ABSORBING = HERE / "plots" / "decay_absorbing.png"


def record(work: Path, demos: int) -> Path:
    """The demonstrations, recorded once into ``work/demos/synthetic``."""
    import demo

    session = work / "demos" / "synthetic"
    if (work / "demos" / "done").exists():
        return session
    logs = work / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    procs = demo.Processes(logs)
    try:
        demo.record(procs, argparse.Namespace(task=TASK, seed=0, operator="novice", demos=demos), work / "demos")
    finally:
        procs.stop_all()
    (work / "demos" / "done").write_text("")
    return session


def finished(run_dir: Path, steps: int) -> bool:
    from dac_ros.run_dir import Run

    evals = Run(run_dir).evaluations()
    return bool(evals) and evals[-1]["env_steps"] >= steps


def command(args: argparse.Namespace, session: Path, variant: str, seed: int) -> list[str]:
    run_dir = args.work / f"{variant}-s{seed}"
    if (run_dir / "checkpoints" / "latest.pt").exists():
        return [sys.executable, "-m", "dac_ros.train_cli", "--resume", str(run_dir), "--steps", str(args.steps),
                "--no-progress"]
    return [sys.executable, "-m", "dac_ros.train_cli", "--task", TASK, "--demo-source", str(session),
            "--demos", str(args.demos), "--algo", "dac", "--seed", str(seed), "--steps", str(args.steps),
            "--eval-every", str(args.eval_every), "--dense-eval-until", "0",
            "--eval-episodes", str(args.eval_episodes), "--checkpoint-every", "1000",
            "--run-dir", str(run_dir), "--no-progress", *VARIANTS[variant][0]]


def train_all(args: argparse.Namespace, session: Path) -> None:
    run_all([(f"{v}-s{s}", command(args, session, v, s), args.work / f"{v}-s{s}.log")
             for v in args.variants for s in args.seeds if not finished(args.work / f"{v}-s{s}", args.steps)],
            args.jobs)


def summarise(run_dir: Path) -> dict[str, Any] | None:
    from dac_ros.core.training import first_step_reaching
    from dac_ros.run_dir import Run

    metrics = Run(run_dir).rows()
    evals = [r for r in metrics if r.get("kind") == "eval"]
    if not evals:
        return None
    steps = [r["env_steps"] for r in evals]
    success = [r["success_rate"] for r in evals]
    reach = first_step_reaching(evals, "success_rate", 0.9)
    best = max(success)
    at_3x = None
    if reach is not None and 3 * reach <= steps[-1]:
        at_3x = next(v for s, v in zip(steps, success) if s >= 3 * reach)
    absorbing = [(r["env_steps"], r["absorbing_reward"]) for r in metrics
                 if r.get("kind") == "episode" and "absorbing_reward" in r]
    after = [v for s, v in zip(steps, success) if reach is not None and s >= reach]
    return {"steps": steps, "success": success, "lowest_after_90": min(after) if after else None,
            "absorbing_final": absorbing[-1][1] if absorbing else None, "lengths": [r["mean_length"] for r in evals], "reach_90": reach,
            "best": best, "final": success[-1], "at_3x": at_3x, "absorbing": absorbing,
            "last_step": steps[-1]}


def holds(s: dict[str, Any]) -> bool:
    return s["at_3x"] is not None and s["at_3x"] >= s["best"] - 0.05 and s["final"] >= s["best"] - 0.05


def report(args: argparse.Namespace, runs: dict[str, dict[int, dict[str, Any]]], demo_note: str) -> None:
    from dac_ros.plotting import plot_seed_curves

    table, curves, absorbing, headline = [], {}, {}, []
    for variant, by_seed in runs.items():
        seeds = sorted(by_seed)
        if not seeds:
            continue
        rs = [by_seed[s] for s in seeds]
        fmt = lambda xs: ", ".join("-" if x is None else (f"{x:.2f}" if isinstance(x, float) else str(x)) for x in xs)  # noqa: E731
        held = sum(holds(r) for r in rs)
        complete = all(r["last_step"] >= args.steps for r in rs)
        table.append([variant, VARIANTS[variant][1], ", ".join(map(str, seeds)),
                      fmt([r["reach_90"] for r in rs]).replace("-", "never"), fmt([r["best"] for r in rs]),
                      fmt([r["lowest_after_90"] for r in rs]), fmt([r["at_3x"] for r in rs]),
                      fmt([r["final"] for r in rs]), fmt([r["absorbing_final"] for r in rs]),
                      ", ".join(f"{r['lengths'][-1]:.1f}" for r in rs),
                      f"{held} of {len(rs)}" + ("" if complete else " (runs not finished)")])
        curves[variant] = [(r["steps"], r["success"]) for r in rs]
        absorbing[variant] = [([x for x, _ in r["absorbing"]], [y for _, y in r["absorbing"]]) for r in rs
                              if r["absorbing"]]
        headline.append(f"{variant}: final {fmt([r['final'] for r in rs])} (best {fmt([r['best'] for r in rs])}), "
                        f"holds on {held} of {len(rs)}")
    PLOT.parent.mkdir(exist_ok=True)
    plot_seed_curves(curves, PLOT, f"DAC on {TASK} from {args.demos} synthetic-teleop demonstrations",
                     "evaluation success rate", hline=0.9)
    plot_seed_curves(absorbing, PLOT_ABSORBING, "learned reward of the absorbing state, r(s_a, 0)",
                     "absorbing reward", hline=0.0)
    seeds = " ".join(map(str, args.seeds))
    body = (
        f"Command: `python benchmarks/bench_decay.py --seeds {seeds} --steps {args.steps} --demos {args.demos}` "
        f"(one `dac_train` process per run, `--jobs` at a time, one torch thread each; resumable). "
        f"{demo_note} Every run: DAC, the paper's settings except the variant's, {args.steps} env steps, "
        f"evaluated every {args.eval_every} env steps on {args.eval_episodes} noise-free episodes of the 50-step task. "
        f"*at 3x*: the first evaluation at or after 3 times the steps to 90 %. *holds*: success there and at the "
        f"end within 5 points of the run's best (the goal).\n\n"
        + markdown_table(["variant", "what", "seeds", "env steps to 90 %", "best", "lowest after 90 %", "at 3x",
                          "final", "absorbing reward at the end", "final mean length", "holds"], table)
        + "\n\nWhy it decays. The discriminator sees the absorbing state in both buffers and scores it by how "
        "often each side ends its episodes per transition. The operator's episodes are slow (pauses, "
        "hesitations, a slow final approach), so once the policy finishes in a handful of steps its buffer "
        "holds the absorbing state more often than the demonstrations do, and the learned absorbing reward "
        "r(s_a, 0) falls from positive to about zero or below (the second plot): finishing stops paying, and "
        "the policy learns to linger near the block, as the demonstrations' slow approach does, until some "
        "evaluation episodes run into the 50-step limit (their mean length grows). The success then swings "
        "with the absorbing reward. Weighting the demonstrations' absorbing transitions by w tells the "
        "discriminator that finishing up to w times as often as the operator is still expert-like; the "
        "absorbing reward stays positive and the policy keeps finishing at full speed."
        + f"\n\n![success curves](plots/{PLOT.name})\n\n![absorbing reward](plots/{PLOT_ABSORBING.name})\n")
    write_section("decay", "Late decay from teleoperated demonstrations", body,
                  {"runs": {v: {str(s): r for s, r in by.items()} for v, by in runs.items()},
                   "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}},
                  headline="; ".join(headline))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=18_000,
                        help="env steps per run: 3 times the steps to 90 % and more")
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--eval-every", type=int, default=500)
    parser.add_argument("--eval-episodes", type=int, default=30)
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_decay",
                        help="where the demonstrations and the runs are kept (resumable)")
    parser.add_argument("--report-only", action="store_true", help="write the report from the runs there are")
    args = parser.parse_args()
    args.work = args.work.resolve()
    args.work.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    session = args.work / "demos" / "synthetic"
    if not args.report_only:
        session = record(args.work, args.demos)
        train_all(args, session)
    from dac_ros.core.absorbing import IDLE_ACTION
    from dac_ros.tasks import load_demonstrations

    demos = load_demonstrations(TASK, session)
    lengths = [len(d) for d in demos]
    largest = [np.abs(d.actions).max(axis=1) for d in demos]
    idle = sum(int((a <= IDLE_ACTION).sum()) for a in largest)
    hesitant = sum(int(((a > IDLE_ACTION) & (a <= HESITATION)).sum()) for a in largest)
    demo_note = (f"Demonstrations: {len(demos)} episodes by the synthetic operator (novice), {sum(lengths)} steps, "
                 f"length median {np.median(lengths):.0f} (range {min(lengths)}-{max(lengths)}), {idle} of them "
                 f"idle (zero action, dropped from the expert buffer) and {hesitant} more with no action component "
                 f"above {HESITATION} (hesitations: the operator's small corrections and the slow ends of its moves).")
    runs = {v: {s: r for s in args.seeds if (r := summarise(args.work / f"{v}-s{s}")) is not None}
            for v in args.variants}
    report(args, runs, demo_note)
    return 0


if __name__ == "__main__":
    sys.exit(main())
