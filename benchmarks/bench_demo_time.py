"""How long ``make demo`` takes, stage by stage, and what it deploys.

    source tools/env.sh && python benchmarks/bench_demo_time.py [--seeds 0 1 2] [--threads 0 1]

Runs ``tools/demo.py`` (what ``make demo`` runs once the workspace is set up) once per seed and
learner thread setting (``--threads``: 0, the default, one per core; 1 as before), one at a time,
alternating, each into ``runs/bench_demo_time/s<seed>-t<threads>`` (a finished one is kept and
read again; ``--fresh`` runs them all again), as a separate process with its default settings:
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
from report import markdown_table, write_section  # noqa: E402

#: The issue's goal for ``make demo`` after set-up, seconds.
GOAL_S = 150


def run_demo(out: Path, seed: int, threads: int) -> dict:
    """One ``tools/demo.py`` run into ``out`` (kept if it finished), its ``report.json``."""
    if (out / "report.json").exists():
        return json.loads((out / "report.json").read_text())
    if out.exists():
        shutil.rmtree(out)   # an interrupted run: start it again
    print(f"make demo, seed {seed}, learner threads {threads}, into {out}", flush=True)
    subprocess.run([sys.executable, str(ROOT / "tools" / "demo.py"), "--seed", str(seed), "--threads", str(threads),
                    "--out", str(out)], check=True)
    return json.loads((out / "report.json").read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--threads", type=int, nargs="+", default=[0],
                        help="the learner's torch threads to compare (tools/demo.py --threads; 0: one per core)")
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_demo_time")
    parser.add_argument("--fresh", action="store_true", help="run every seed again")
    args = parser.parse_args()
    if args.fresh and args.work.exists():
        shutil.rmtree(args.work)
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    reports = {(seed, t): run_demo(args.work / f"s{seed}-t{t}", seed, t) for seed in args.seeds for t in args.threads}
    per_step = {k: 1000 * r["wall_s"]["train"] / r["last_env_steps"] for k, r in reports.items()}
    rows = []
    for (seed, t), r in reports.items():
        wall = r["wall_s"]
        rows.append([str(seed), str(t), f"{wall['total']:.0f}", f"{wall['record']:.0f}", f"{wall['train']:.0f}",
                     f"{wall['report']:.0f}", f"{r['last_env_steps']}" + (" (stopped)" if r["stopped_early"] else ""),
                     f"{per_step[seed, t]:.1f}", f"{r['deployed']} ({r['deployed_steps']})",
                     f"{r['held_out']['success_rate']:.2f}"])
    summary, headline_parts = [], []
    for t in args.threads:
        runs = [r for (_, tt), r in reports.items() if tt == t]
        totals = [r["wall_s"]["total"] for r in runs]
        held = ", ".join(f"{r['held_out']['success_rate']:.2f}" for r in runs)
        ms = float(np.median([v for (_, tt), v in per_step.items() if tt == t]))
        median = float(np.median(totals))
        summary.append(f"threads {t}: median total {median:.0f} s (range {min(totals):.0f}-{max(totals):.0f}), "
                       f"{sum(x <= GOAL_S for x in totals)} of {len(totals)} runs within {GOAL_S} s, training "
                       f"{ms:.1f} ms per env step (median), held-out success {held}")
        headline_parts.append(f"threads {t}: median {median:.0f} s, held-out {held}")
    if len(args.threads) > 1:
        base = args.threads[-1]
        for t in args.threads[:-1]:
            ratios = [per_step[s, base] / per_step[s, t] for s in args.seeds]
            summary.append(f"training with threads {t} against {base}, per env step and same seed: "
                           f"{float(np.median(ratios)):.2f}x as fast (median; range {min(ratios):.2f}-"
                           f"{max(ratios):.2f})")
    body = (
        f"Command: `python benchmarks/bench_demo_time.py --seeds {' '.join(map(str, args.seeds))} --threads "
        f"{' '.join(map(str, args.threads))}` (`tools/demo.py --seed s --threads t`, what `make demo` runs after "
        "set-up, one run at a time, alternating, with nothing else running; its defaults otherwise: 20 novice "
        "demonstrations recorded in realtime, DAC over ROS for up to 10,000 env steps with the early stop, the "
        "deployed checkpoint chosen on 50 validation layouts and tested on 50 held-out ones). `threads`: the "
        "learner's torch threads (0: one per core, `make demo`'s default). Wall times in seconds, one run each; "
        "ms per env step: the training stage's wall time over the env steps it trained (evaluations "
        "included).\n\n"
        + markdown_table(["seed", "threads", "total", "record", "train", "report", "env steps trained",
                          "train ms per env step", "deployed", "held-out success"], rows)
        + "\n\n" + "; ".join(summary) + ".\n")
    headline = "make demo after set-up: " + "; ".join(headline_parts)
    write_section("demo_time", "make demo: wall time by stage, and what it deploys", body,
                  {"runs": {f"s{k[0]}-t{k[1]}": v for k, v in reports.items()}, "goal_s": GOAL_S},
                  headline=headline)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
