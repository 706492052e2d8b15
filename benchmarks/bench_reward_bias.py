"""The paper's reward-bias experiment (section 5.2, figure 4) on Hopper: a fixed, untrained
discriminator (D = 0.5) with GAIL's reward ``-log(1 - D)`` and no demonstrations at all,
GAIL's ``-log(1 - D)`` and ``log D`` without absorbing states, and DAC.

    python benchmarks/bench_reward_bias.py --method fixed-gail --seed 0   # one run; the same command resumes it
    python benchmarks/bench_reward_bias.py --method gail --seed 0
    python benchmarks/bench_reward_bias.py --status
    python benchmarks/bench_reward_bias.py --combine                      # report section and figure

``fixed-gail`` is a pure survival bonus: ``-log(0.5) = 0.69`` for every step, so the learner
is paid for staying alive, which on Hopper is most of what the expert does; the paper
reached about 1000 return (a third of its expert), more than BC. ``gail`` adds the learned
discriminator with the same positive reward, ``logd`` (always negative) is a step penalty
that pays for ending episodes early; ``dac`` learns the absorbing state's reward instead.

Everything else is ``benchmarks/bench_mujoco.py``'s protocol and run design (4 expert
trajectories subsampled every 20 steps, paper settings, 10 noise-free evaluation episodes
every 10k env steps, one resumable run directory per (task, method, seed), here under
``runs/bench_reward_bias/``). DAC's and BC's runs are ``bench_mujoco``'s own (the same protocol
and settings, so they are not run twice): ``dac`` is read from there unless a run of it is
under ``runs/bench_reward_bias/``. The figure: the three reward functions of D (left) and the
evaluation return over seeds (right), with the expert's and the random policy's return and
BC's final return where its runs exist.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import report  # noqa: E402
from bench_mujoco import (ROOT, RUNS, _fail, _fmt_steps, _relative, add_protocol_arguments,  # noqa: E402
                          collect, first_reaching, mean_curve, merge_records, protocol_of, remaining, run_once,
                          status, use_report_dir)
from run_records import carried_note  # noqa: E402

BIAS_RUNS = ROOT / "runs" / "bench_reward_bias"
SCRIPT = "benchmarks/bench_reward_bias.py"
METHODS = ("fixed-gail", "gail", "logd", "dac")
#: Methods whose runs are bench_mujoco's (its protocol, the same settings) where none is here.
FROM_MUJOCO = ("dac",)
SEEDS = 5


def plot(found: dict[str, list[dict[str, Any]]], bc_runs: list[dict[str, Any]], lines: dict[str, float],
         path: Path, task: str) -> None:
    import matplotlib
    from dac_ros.plotting import seeds_label

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 3.9), gridspec_kw={"width_ratios": [1, 1.6]})
    d = np.linspace(0.01, 0.99, 199)
    for label, r in (("-log(1 - D)  (GAIL)", -np.log(1 - d)), ("log D", np.log(d)),
                     ("log D - log(1 - D)  (DAC)", np.log(d) - np.log(1 - d))):
        left.plot(d, r, label=label)
    left.plot([0.5], [np.log(2.0)], "o", color="C0")
    left.annotate("fixed D = 0.5: +0.69 a step", (0.5, np.log(2.0)), textcoords="offset points", xytext=(-40, 10),
                  fontsize=7)
    left.axhline(0, color="grey", lw=0.8)
    left.axvline(0.5, color="grey", lw=0.8, ls=":")
    left.set_xlabel("D(s, a)  (1 = expert-like)")
    left.set_ylabel("reward")
    left.set_ylim(-4.5, 4.5)
    left.set_title("reward functions of the discriminator")
    left.legend(fontsize=8)
    left.grid(alpha=0.3)
    for method, rs in found.items():
        curves = [r["returns"] for r in rs if r["returns"]]
        if curves:
            x, mean, half, _ = mean_curve(curves)
            line, = right.plot(x, mean, label=f"{method} ({seeds_label(len(curves))})")
            right.fill_between(x, mean - half, mean + half, color=line.get_color(), alpha=0.2)
    if bc_runs:
        right.axhline(float(np.mean([r["returns"][-1][1] for r in bc_runs])), color="k", ls=":",
                      label=f"BC final ({seeds_label(len(bc_runs))})")
    for label, value in lines.items():
        right.axhline(value, color="grey", lw=0.8, ls="--")
        right.annotate(label, (0, value), textcoords="offset points", xytext=(4, 3), fontsize=7, color="grey")
    right.set_xlabel("environment steps")
    right.set_ylabel("evaluation return")
    right.set_title(f"{task}: mean and half a std over seeds")
    right.legend(fontsize=8)
    right.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: Evaluations a run's recent level is averaged over: single noise-free evaluations swing on Hopper.
RECENT = 5


def recent_score(run: dict[str, Any]) -> float | None:
    """The mean normalised score of the run's last ``RECENT`` evaluations."""
    tail = [y for _, y in run["curve"][-RECENT:]]
    return float(np.mean(tail)) if tail else None


def level(rs: list[dict[str, Any]]) -> str:
    """Each run's mean normalised score over its last ``RECENT`` evaluations, per seed."""
    values = [v for v in map(recent_score, rs) if v is not None]
    return ", ".join(f"{v:.2f}" for v in values) if values else "-"


def bc_finals(bc_runs: list[dict[str, Any]]) -> list[float]:
    """Each BC run's final normalised score."""
    return [r["curve"][-1][1] for r in bc_runs if r["curve"]]


def headline(found: dict[str, list[dict[str, Any]]], bc_runs: list[dict[str, Any]]) -> str:
    bc = bc_finals(bc_runs)
    return (f"mean score of the last {RECENT} evaluations: " + "; ".join(f"{m} {level(rs)}" for m, rs in found.items())
            + (f"; BC final {', '.join(f'{v:.2f}' for v in bc)}" if bc else ""))


def findings(found: dict[str, list[dict[str, Any]]], bc_runs: list[dict[str, Any]]) -> str:
    """What the runs show, in one paragraph: each method's recent level beside the paper's figure."""
    parts = [f"`{m}` {level(rs)}" for m, rs in found.items()]
    bc = bc_finals(bc_runs)
    return (f"The level each run has settled at: its mean normalised score over its last {RECENT} evaluations "
            f"(1 = the expert), per seed: " + "; ".join(parts)
            + (f"; BC's final score {', '.join(f'{v:.2f}' for v in bc)}" if bc else "")
            + ". The paper: the fixed discriminator at about a third of the expert, above BC.")


def table(found: dict[str, list[dict[str, Any]]], bc_runs: list[dict[str, Any]]) -> str:
    rows = []
    for method, rs in [*found.items(), *([("bc (bench_mujoco)", bc_runs)] if bc_runs else [])]:
        last = [r["returns"][-1][1] for r in rs if r["returns"]]
        score = [r["curve"][-1][1] for r in rs if r["curve"]]
        best = [max(y for _, y in r["returns"]) for r in rs if r["returns"]]
        reached = [first_reaching(r["curve"]) for r in rs]
        hits = [s for s in reached if s is not None]
        tails = [r["tail"] for r in rs if r["tail"]]

        def tail(key: str) -> str:
            values = [t[key] for t in tails if key in t]
            return f"{np.mean(values):.2f}" if values else "-"

        bc = rs[0]["x_key"] != "env_steps"
        rows.append([method, ", ".join(f"s{r['seed']}" + ("" if r["complete"] else f" ({_fmt_steps(r['steps_done'])})")
                                       for r in rs),
                     f"{np.mean(last):.0f} ± {np.std(last):.0f}" if last else "-",
                     f"{np.mean(score):.2f}" if score else "-", f"{np.mean(best):.0f}" if best else "-",
                     "-" if bc else f"{_fmt_steps(int(np.median(hits))) if hits else 'never'} "
                                    f"({len(hits)}/{len(rs)} seeds)",
                     tail("q"), tail("absorbing_reward")])
    return report.markdown_table(["method", "runs (partial: steps so far)", "last return, mean ± std",
                                  "last score", "best return (mean)", "env steps to 0.9 (median)",
                                  "mean Q (last 20 episodes)", "r(s_a)"], rows)


def combine(args: argparse.Namespace) -> int:
    from dac_ros.demo_files import read_provenance

    out = use_report_dir(args.report_dir)
    slug = f"reward_bias_{args.task.lower().replace('-', '_')}"
    everything = collect(args.runs, args.data)
    carried = merge_records(everything, slug, args)
    found = everything.get(args.task, {})
    if not found:
        _fail(f"no {args.task} runs under {args.runs} and none recorded")
    mujoco = collect(args.mujoco_runs, args.data) if args.mujoco_runs.exists() else {}
    merge_records(mujoco, "bench_mujoco", args)
    mujoco = mujoco.get(args.task, {})
    bc_runs = mujoco.get("bc", [])
    shared = [m for m in FROM_MUJOCO if m not in found and mujoco.get(m)]
    found.update({m: mujoco[m] for m in shared})
    try:
        provenance = read_provenance(args.data / f"{args.task}.npz")
    except ValueError as exc:
        _fail(str(exc))
    lines = {"expert": provenance["expert_return_mean"], "random policy": provenance["random_return_mean"]}
    figure = out / "plots" / f"{slug}.png"
    plot(found, bc_runs, lines, figure, args.task)
    p = protocol_of({args.task: found})
    own = tuple(m for m in args.methods if m not in shared)   # the methods this script runs
    todo = remaining({args.task: found}, (args.task,), own, args.seeds, SCRIPT)
    parts = [f"Merged by `python {SCRIPT} --combine` from the runs under `{_relative(args.runs)}` (one process each: "
             f"`python {SCRIPT} --task {args.task} --method M --seed S`). `fixed-gail`: an untrained "
             f"discriminator (D = 0.5 everywhere) with the reward -log(1 - D), no demonstrations (no discriminator "
             f"step runs); `gail`: -log(1 - D), `logd`: log D, both without absorbing states; `dac`: log D - "
             f"log(1 - D) with learned absorbing states"
             + (f" ({', '.join(shared)}: `bench_mujoco`'s runs, the same protocol and settings)" if shared else "")
             + f". {p['demos']} expert trajectories subsampled every "
             f"{p['subsampling']} steps, paper settings otherwise; evaluation {p['eval_episodes']} noise-free "
             f"episodes every {p['eval_every']} env steps; score 0 = random, 1 = expert "
             f"({lines['random policy']:.0f} and {lines['expert']:.0f} return). The paper: the fixed discriminator "
             f"reached about 1000 return on Hopper, a third of its expert, above BC.",
             *([carried_note(carried, f"benchmarks/results/records/{slug}/")] if carried else []),
             table(found, bc_runs), findings(found, bc_runs), f"![reward bias](plots/{figure.name})"]
    if todo:
        parts.append(f"Remaining of the planned runs ({len(own)} methods x {args.seeds} seeds): "
                     f"{len(todo)}\n\n```\n" + "\n".join(todo) + "\n```")
    body = "\n\n".join(parts)
    report.write_section(slug, f"Reward bias on {args.task}: a fixed discriminator, GAIL and log D without "
                               f"absorbing states, DAC", body, {"runs": found, "bc_runs": bc_runs},
                         headline=headline(found, bc_runs))
    print(body)
    print(f"\nwrote the section to {report.REPORT}", file=sys.stderr)
    return 0


def main() -> int:
    from dac_ros.core.config import VARIANTS

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_protocol_arguments(parser, BIAS_RUNS, [*METHODS, *sorted(set(VARIANTS) - set(METHODS))])
    parser.add_argument("--status", action="store_true", help="list the runs and exit")
    parser.add_argument("--combine", action="store_true", help="merge the runs into the report section")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), help="with --combine: the planned methods")
    parser.add_argument("--seeds", type=int, default=SEEDS, help="with --combine: planned seeds 0..N-1")
    parser.add_argument("--mujoco-runs", type=Path, default=RUNS,
                        help="with --combine: bench_mujoco's runs (BC's, and DAC's where none is here)")
    args = parser.parse_args()
    args.methods = tuple(args.methods)
    if args.status:
        return status(args.runs)
    if args.combine:
        return combine(args)
    return run_once(args, SCRIPT)


if __name__ == "__main__":
    sys.exit(main())
