"""The random start's updates: env steps to 90 % from teleoperated demonstrations with and
without ``agent.catch_up``, seed by seed, side by side.

    source tools/env.sh && python benchmarks/bench_catch_up.py [--seeds 0 1 ... 19] [--jobs 2]

1. Records 20 Kuka-Reach demonstrations with the synthetic operator (novice preset) through the
   real nodes, once, as ``make demo`` does (``bench_decay.record``), into ``<work>/demos``.
2. Trains DAC on them with ``dac_train --preset teleop`` (``catch_up`` in it), and the same with
   ``--set agent.catch_up=false``, one process per run, ``--jobs`` at a time (resumable: a
   finished run is kept). 30 noise-free evaluation layouts every 500 env steps; each run stops
   at its first evaluation at 0.9 or more (``--stop-at-success 0.9 --stop-patience 1``), its
   env steps to 90 %. Neither the stop nor ``--eval-give-up`` (an evaluation ends once 0.9 is
   out of reach) changes the training before it: a run up to its stop is the run without them.

Without ``catch_up`` (the paper's schedule) the 1000 random steps earn no updates, and the actor's
first update waits for 1000 critic updates (``td3.actor_warmup_updates``), so it comes after
about 2000 env steps, all of them random. With it, the updates the random steps earned run when
they are done, and the actor starts after about 1000.

Counts only (env steps do not depend on the machine). Writes the section ``catch_up`` of REPORT.md.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tools"))
from bench_decay import EPISODE_SLACK, SPEED_GOAL, by_goal  # noqa: E402
from bench_stop_rule import finished, recorded_session, train_command  # noqa: E402
from report import markdown_table, write_section  # noqa: E402
from run_pool import run_all  # noqa: E402

TASK = "KukaReach-v0"
#: Variant name -> its dac_train flags on top of SETTINGS (the teleop preset, catch_up in it).
VARIANTS = {"no-catch_up": ["--set", "agent.catch_up=false"], "teleop": []}
THRESHOLD = 0.9
SETTINGS = ["--preset", "teleop", "--steps", "10000", "--eval-every", "500", "--dense-eval-until", "0",
            "--eval-episodes", "30", "--stop-at-success", str(THRESHOLD), "--stop-patience", "1", "--eval-give-up",
            "--checkpoint-every", "1000"]


def run_dir(args: argparse.Namespace, variant: str, seed: int) -> Path:
    return args.work / f"{variant}-s{seed}"


def command(args: argparse.Namespace, session: Path, variant: str, seed: int) -> list[str]:
    return train_command(run_dir(args, variant, seed), session, args.demos, seed, [*SETTINGS, *VARIANTS[variant]])


def reach(out: Path) -> int | None:
    """The env steps of the run's first evaluation at ``THRESHOLD`` or more (None: not within its budget)."""
    from dac_ros.core.training import first_step_reaching
    from dac_ros.run_dir import Run

    return first_step_reaching(Run(out).evaluations(), "success_rate", THRESHOLD)


def summary(steps: list[int | None]) -> str:
    hits = [x for x in steps if x is not None]
    slowest = "never" if len(hits) < len(steps) else str(max(hits))
    return (f"median {np.median(hits):.0f} env steps, slowest {slowest}, {by_goal(steps)} of {len(steps)} seeds "
            f"by {SPEED_GOAL}" if hits else f"never, on {len(steps)} seeds")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(20)))
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (one core each)")
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_catch_up",
                        help="where the demonstrations and the runs are kept (resumable)")
    args = parser.parse_args()
    session = recorded_session(args)
    pending = [(run_dir(args, v, s).name, command(args, session, v, s), run_dir(args, v, s).with_suffix(".log"))
               for s in args.seeds for v in VARIANTS if not finished(run_dir(args, v, s))]
    run_all(pending, args.jobs)

    steps: dict[str, list[int | None]] = {v: [reach(run_dir(args, v, s)) for s in args.seeds] for v in VARIANTS}
    base, fast = steps["no-catch_up"], steps["teleop"]
    saved = [b - f for b, f in zip(base, fast) if b is not None and f is not None]
    fmt = lambda x: "never" if x is None else str(x)  # noqa: E731
    rows = [[str(s), fmt(b), fmt(f), "-" if b is None or f is None else f"{b - f:+d}"]
            for s, b, f in zip(args.seeds, base, fast)]
    findings = (
        f"Without catch_up: {summary(base)}. With it: {summary(fast)}. Seed by seed it reached 90 % a median "
        f"{np.median(saved):.0f} env steps sooner (range {min(saved):+d} to {max(saved):+d}), sooner on "
        f"{sum(d > 0 for d in saved)} of {len(saved)} seeds, later on {sum(d < 0 for d in saved)}."
        if saved else "No seed reached 90 % both ways.")
    body = (
        f"Command: `python benchmarks/bench_catch_up.py --seeds {' '.join(map(str, args.seeds))}` (one `dac_train` "
        f"process per run, `--jobs` at a time). {args.demos} novice demonstrations recorded once through the nodes "
        "(a recording of this benchmark's own); DAC in-process with `--preset teleop` (catch_up in it), and the "
        "same with `--set agent.catch_up=false`. With catch_up, when the 1000 random steps are done, the updates they earned run at once, "
        "so the actor's first update (after 1000 critic updates) comes after about 1000 env steps instead of "
        "2000. 30 noise-free layouts every 500 env steps; each run stops at its first evaluation at 0.9 or more, "
        f"which the table gives (the evaluation due at {SPEED_GOAL} runs at the first episode end after it, up to "
        f"{EPISODE_SLACK} env steps later). The stop changes nothing before it: a run is the run without it up to "
        "there.\n\n"
        + markdown_table(["seed", "without catch_up", "the teleop preset (catch_up)", "sooner by"], rows)
        + "\n\n" + findings + "\n")
    write_section("catch_up", "Teleoperated demonstrations: the random start's updates at once (catch_up)", body,
                  {"seeds": args.seeds, "steps": steps},
                  headline=f"to 90 %: without catch_up {summary(base)}; the teleop preset (catch_up) {summary(fast)}")
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
