"""How long ``make demo`` takes, stage by stage, and what it deploys.

    source tools/env.sh && python benchmarks/bench_demo_time.py [--seeds 0 1 2]

Runs ``tools/demo.py`` (what ``make demo`` runs once the workspace is set up) once per seed,
one at a time, each into ``runs/bench_demo_time/s<seed>`` (a finished one is kept and read
again; ``--fresh`` runs them all again), as a separate process with its default settings:
20 novice demonstrations recorded in realtime, DAC trained over ROS for up to 10,000 env
steps with its early stop, the deployed checkpoint chosen on validation layouts and tested on
held-out ones. Reads each ``report.json``: wall time in total and per stage, where training
stopped, and the held-out success.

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


def run_demo(out: Path, seed: int) -> dict:
    """One ``tools/demo.py`` run into ``out`` (kept if it finished), its ``report.json``."""
    if (out / "report.json").exists():
        return json.loads((out / "report.json").read_text())
    if out.exists():
        shutil.rmtree(out)   # an interrupted run: start it again
    print(f"make demo, seed {seed}, into {out}", flush=True)
    subprocess.run([sys.executable, str(ROOT / "tools" / "demo.py"), "--seed", str(seed), "--out", str(out)],
                   check=True)
    return json.loads((out / "report.json").read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_demo_time")
    parser.add_argument("--fresh", action="store_true", help="run every seed again")
    args = parser.parse_args()
    if args.fresh and args.work.exists():
        shutil.rmtree(args.work)
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    reports = {seed: run_demo(args.work / f"s{seed}", seed) for seed in args.seeds}
    rows = []
    for seed, r in reports.items():
        wall = r["wall_s"]
        rows.append([str(seed), f"{wall['total']:.0f}", f"{wall['record']:.0f}", f"{wall['train']:.0f}",
                     f"{wall['report']:.0f}", f"{r['last_env_steps']}" + (" (stopped)" if r["stopped_early"] else ""),
                     f"{r['deployed']} ({r['deployed_steps']})", f"{r['held_out']['success_rate']:.2f}"])
    totals = [r["wall_s"]["total"] for r in reports.values()]
    held = [r["held_out"]["success_rate"] for r in reports.values()]
    median = float(np.median(totals))
    within = sum(t <= GOAL_S for t in totals)
    body = (
        f"Command: `python benchmarks/bench_demo_time.py --seeds {' '.join(map(str, args.seeds))}` "
        "(`tools/demo.py --seed s`, what `make demo` runs after set-up, one run at a time with nothing else "
        "running; its defaults: 20 novice demonstrations recorded in realtime, DAC over ROS for up to 10,000 env "
        "steps with the early stop, the deployed checkpoint chosen on 50 validation layouts and tested on 50 "
        "held-out ones). Wall times in seconds, one run per seed.\n\n"
        + markdown_table(["seed", "total", "record", "train", "report", "env steps trained", "deployed",
                          "held-out success"], rows)
        + f"\n\nMedian total {median:.0f} s (range {min(totals):.0f}-{max(totals):.0f}); {within} of "
          f"{len(totals)} runs within {GOAL_S} s; held-out success {', '.join(f'{h:.2f}' for h in held)}.\n")
    headline = (f"make demo: median {median:.0f} s after set-up (range {min(totals):.0f}-{max(totals):.0f}), "
                f"held-out success {', '.join(f'{h:.2f}' for h in held)}")
    write_section("demo_time", "make demo: wall time by stage, and what it deploys", body,
                  {"runs": {str(k): v for k, v in reports.items()}, "goal_s": GOAL_S}, headline=headline)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
