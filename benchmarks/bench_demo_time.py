"""How long ``make demo`` takes, stage by stage, and what it deploys.

    source tools/env.sh && python benchmarks/bench_demo_time.py [--seeds 0 1 2] [--threads 0 1]
        [--stop-rules confirm in-a-row]

Runs ``tools/demo.py`` (what ``make demo`` runs once the workspace is set up) once per seed,
learner thread setting (``--threads``: 0, the default, one per core; 1 as before) and early stop
(``--stop-rules``: confirm, the default, or in-a-row as before), one at a time, alternating, each
into ``runs/bench_demo_time/s<seed>-t<threads>-<rule>`` (a finished one is kept and read again;
``--fresh`` runs them all again), as a separate process with its default settings:
20 novice demonstrations recorded in realtime, DAC trained over ROS for up to 10,000 env
steps with its early stop, the deployed checkpoint chosen on validation layouts and tested on
held-out ones. Reads each ``report.json``: wall time in total and per stage, the training
stage's time per env step (the runs stop at different steps), where training stopped, and the
held-out success.

Timing needs a quiet machine: run it with nothing else running (the section names the
machine; the wall times are one run per seed, so their spread is part of the figure).
Writes the section ``demo_time`` of REPORT.md.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tools"))
from demo import STOP_AT_SUCCESS  # noqa: E402
from report import markdown_table, write_section  # noqa: E402

#: The issue's goal for ``make demo`` after set-up, seconds.
GOAL_S = 150


def run_demo(out: Path, seed: int, threads: int, stop_rule: str) -> dict:
    """One ``tools/demo.py`` run into ``out`` (kept if it finished), its ``report.json``."""
    if (out / "report.json").exists():
        return json.loads((out / "report.json").read_text())
    if out.exists():
        shutil.rmtree(out)   # an interrupted run: start it again
    print(f"make demo, seed {seed}, learner threads {threads}, stop rule {stop_rule}, into {out}", flush=True)
    subprocess.run([sys.executable, str(ROOT / "tools" / "demo.py"), "--seed", str(seed), "--threads", str(threads),
                    "--stop-rule", stop_rule, "--out", str(out)], check=True)
    return json.loads((out / "report.json").read_text())


def evaluation_steps(run_dir: Path) -> int:
    """Simulator steps the learner's evaluations took (repeated rows ran none; a row that gave up ran
    ``cut_after`` episodes)."""
    from dac_ros.core.training import LoopConfig, episodes_run
    from dac_ros.run_dir import Run

    run = Run(run_dir)
    loop = LoopConfig(**run.settings()["loop"])
    return round(sum(episodes_run(row, loop) * row["mean_length"] for row in run.evaluations()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--threads", type=int, nargs="+", default=[0],
                        help="the learner's torch threads to compare (tools/demo.py --threads; 0: one per core)")
    parser.add_argument("--stop-rules", nargs="+", default=["confirm"], choices=("confirm", "in-a-row"),
                        help="the early stops to compare (tools/demo.py --stop-rule)")
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_demo_time")
    parser.add_argument("--fresh", action="store_true", help="run every seed again")
    args = parser.parse_args()
    if args.fresh and args.work.exists():
        shutil.rmtree(args.work)
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    settings = [(t, rule) for t in args.threads for rule in args.stop_rules]
    name = lambda seed, t, rule: f"s{seed}-t{t}-{rule}"  # noqa: E731
    reports = {(seed, t, rule): run_demo(args.work / name(seed, t, rule), seed, t, rule)
               for seed in args.seeds for t, rule in settings}
    eval_steps = {k: evaluation_steps(args.work / name(*k) / "run") for k in reports}
    per_step = {k: 1000 * r["wall_s"]["train"] / r["last_env_steps"] for k, r in reports.items()}
    rows = []
    for (seed, t, rule), r in reports.items():
        wall = r["wall_s"]
        rows.append([str(seed), str(t), rule, f"{wall['total']:.0f}", f"{wall['record']:.0f}", f"{wall['train']:.0f}",
                     f"{wall['report']:.0f}", f"{r['last_env_steps']}" + (" (stopped)" if r["stopped_early"] else ""),
                     f"{eval_steps[seed, t, rule]}", f"{per_step[seed, t, rule]:.1f}",
                     f"{r['deployed']} ({r['deployed_steps']})", f"{r['held_out']['success_rate']:.2f}"])
    summary, headline_parts = [], []
    for t, rule in settings:
        runs = [r for (_, tt, rr), r in reports.items() if (tt, rr) == (t, rule)]
        totals = [r["wall_s"]["total"] for r in runs]
        held = ", ".join(f"{r['held_out']['success_rate']:.2f}" for r in runs)
        ms = float(np.median([v for (_, tt, rr), v in per_step.items() if (tt, rr) == (t, rule)]))
        median = float(np.median(totals))
        label = f"threads {t}, {rule}"
        summary.append(f"{label}: median total {median:.0f} s (range {min(totals):.0f}-{max(totals):.0f}), "
                       f"{sum(x <= GOAL_S for x in totals)} of {len(totals)} runs within {GOAL_S} s, training "
                       f"{ms:.1f} ms per env step (median), held-out success {held}")
        headline_parts.append(f"{label}: median {median:.0f} s, held-out {held}")
    base = settings[-1]
    for setting in settings[:-1]:
        # Threads change the time per env step; the stop rule changes the steps and evaluations too.
        key, what = ("per env step", per_step) if setting[1] == base[1] else \
            ("training stage", {k: r["wall_s"]["train"] for k, r in reports.items()})
        ratios = [what[(s, *base)] / what[(s, *setting)] for s in args.seeds]
        summary.append(f"threads {setting[0]}, {setting[1]} against threads {base[0]}, {base[1]}, {key} and same "
                       f"seed: {float(np.median(ratios)):.2f}x as fast (median; range {min(ratios):.2f}-"
                       f"{max(ratios):.2f})")
    body = (
        f"Command: `python benchmarks/bench_demo_time.py --seeds {' '.join(map(str, args.seeds))} --threads "
        f"{' '.join(map(str, args.threads))} --stop-rules {' '.join(args.stop_rules)}` (`tools/demo.py --seed s "
        "--threads t --stop-rule r`, what `make demo` runs after set-up, one run at a time, alternating, with "
        "nothing else running; its defaults otherwise: 20 novice demonstrations recorded in realtime, DAC over ROS "
        f"for up to 10,000 env steps with the early stop at {STOP_AT_SUCCESS} on 30 layouts, 3 in a row, the deployed "
        "checkpoint "
        "chosen on 50 validation layouts and tested on 50 held-out ones). `threads`: the learner's torch threads "
        "(0: one per core, `make demo`'s default). Stop rule `in-a-row`: 3 evaluations 500 env steps apart; "
        f"`confirm` (`make demo`'s default): an evaluation at {STOP_AT_SUCCESS} or more is followed at once by two of "
        f"the same policy on fresh layouts, and an evaluation gives up once it can no longer reach {STOP_AT_SUCCESS} "
        "(the learner's "
        "`stop_confirm` and `eval_give_up`). Wall times in seconds, one run each; evaluation steps: the "
        "simulator steps of the learner's evaluations; ms per env step: the training stage's wall time over the "
        "env steps it trained (evaluations included).\n\n"
        + markdown_table(["seed", "threads", "stop rule", "total", "record", "train", "report", "env steps trained",
                          "evaluation steps", "train ms per env step", "deployed", "held-out success"], rows)
        + "\n\n" + "; ".join(summary) + ".\n")
    headline = "make demo after set-up: " + "; ".join(headline_parts)
    write_section("demo_time", "make demo: wall time by stage, and what it deploys", body,
                  {"runs": {name(*k): {**v, "evaluation_steps": eval_steps[k]} for k, v in reports.items()},
                   "goal_s": GOAL_S}, headline=headline)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
