"""DAC and the biased variants on Kuka-Reach (or Kuka-PushNext) from scripted noisy demonstrations.

    python benchmarks/bench_dac_kuka.py                                   # Reach, 20 demos, 3 seeds, 5k steps
    python benchmarks/bench_dac_kuka.py --task KukaPushNext-v0 --demos 50 --steps 200000 --variants dac gail logd

For each variant and seed: the evaluation success curve (``--eval-episodes`` noise-free
episodes on fixed, varied reset seeds; every ``--dense-eval-every`` steps until
``--dense-eval-until``, then every ``--eval-every``), the first evaluation at which success
reached 80 % and 90 %, and the discriminator's reward scale (logit spread between expert and policy
batches, learned absorbing-state reward, value estimates), averaged over the last 20
training episodes. BC is trained on the same demonstrations and evaluated on the same
episodes (its x axis is gradient steps). Demonstrations are not subsampled (the paper's
Kuka setting). Curves: mean and half a standard deviation over seeds.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import RESULTS, markdown_table, remove_section, write_section  # noqa: E402

from dac_ros.core import AgentConfig, BCAgent, DACAgent, DiscriminatorConfig, TD3Config, variant  # noqa: E402
from dac_ros.core.training import LoopConfig, TrainingLoop, train_bc  # noqa: E402
from dac_ros.plotting import plot_seed_curves  # noqa: E402
from dac_ros.tasks import load_demonstrations, make_env, train_seed  # noqa: E402

PAPER_GAMMA = TD3Config().gamma
SCALE_KEYS = ["logit_spread", "expert_logit", "policy_logit", "absorbing_reward", "absorbing_q", "q", "reward"]


def run(name: str, task: str, seed: int, demos: list, cfg: LoopConfig, base: AgentConfig) -> dict[str, Any]:
    """One variant, one seed: evaluation rows and the reward-scale statistics."""
    env, eval_env = make_env(task, {}), make_env(task, {})
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    if name == "bc":
        agent = BCAgent(obs_dim, act_dim, expert_episodes=demos, subsampling=base.subsampling, seed=seed)
        return {"evals": train_bc(agent, eval_env, cfg), "x_key": "bc_steps"}
    agent = DACAgent(obs_dim, act_dim, variant(name, base), demos, seed=seed)
    episodes: list[dict[str, Any]] = []
    def progress(row: dict[str, Any]) -> None:
        recent = [e for e in episodes[-20:] if "q" in e]
        q = f", mean Q {np.mean([e['q'] for e in recent]):.1f}" if recent else ""
        print(f"  {name} seed {seed}: {row['env_steps']} env steps, evaluation success {row['success_rate']:.2f}{q}",
              flush=True)

    evals = TrainingLoop(agent, env, eval_env, cfg, on_episode=episodes.append, on_eval=progress).run()
    tail = [e for e in episodes if "critic_loss" in e][-20:]
    scale = {k: float(np.mean([e[k] for e in tail])) for k in SCALE_KEYS if tail and all(k in e for e in tail)}
    return {"evals": evals, "x_key": "env_steps", "scale": scale,
            "train_success_last50": float(np.mean([e["success"] for e in episodes[-50:]])),
            "spread_curve": [(e["env_steps"], e["logit_spread"]) for e in episodes if "logit_spread" in e][::5]}


def _first_reaching(out: dict[str, Any], threshold: float = 0.9) -> int | None:
    """The first step count (env steps; BC: gradient steps) whose evaluation reached ``threshold``."""
    key = out.get("x_key", "env_steps")
    return next((int(r[key]) for r in out["evals"] if r["success_rate"] >= threshold), None)


def render(args: argparse.Namespace, results: dict[str, list[dict[str, Any]]], command: str, note: str = "") -> str:
    # command: Markdown saying how the results were made
    """The report section (table, curves) of ``results`` (variant -> one dict per seed)."""
    slug = args.name or f"dac_{args.task.lower().replace('-', '_')}"
    plots = Path(__file__).resolve().parent / "plots"
    plot = plots / f"{slug}.png"
    env_curves = {n: [([r["env_steps"] for r in o["evals"]], [r["success_rate"] for r in o["evals"]]) for o in rs]
                  for n, rs in results.items() if n != "bc"}
    if "bc" in results:  # BC never touches the environment: its final success as a flat line
        finals = [o["evals"][-1]["success_rate"] for o in results["bc"]]
        env_curves[f"BC (final, {args.steps} grad steps)"] = [([0, args.steps], [f, f]) for f in finals]
    plot_seed_curves(env_curves, plot, f"{args.task}, {args.demos} scripted demos (noise {args.demo_noise})",
                     "evaluation success rate", hline=0.9)

    rows = []
    for name, rs in results.items():
        reach = {t: [_first_reaching(o, t) for o in rs] for t in (0.8, 0.9)}
        finals = [o["evals"][-1]["success_rate"] for o in rs]
        peaks = [max(r["success_rate"] for r in o["evals"]) for o in rs]
        scale = [o.get("scale", {}) for o in rs]

        def fmt(key: str) -> str:
            vals = [s[key] for s in scale if key in s]
            return ", ".join(f"{v:.2f}" for v in vals) if vals else "-"

        rows.append([name, ", ".join(str(o.get("seed", "?")) for o in rs),
                     *(", ".join("never" if r is None else str(r) for r in reach[t]) for t in (0.8, 0.9)),
                     ", ".join(f"{f:.2f}" for f in finals), ", ".join(f"{p:.2f}" for p in peaks),
                     fmt("logit_spread"), fmt("absorbing_reward"), fmt("q"),
                     f"{np.median([o['seconds'] for o in rs]):.0f}"])
    body = (f"{command}. {args.demos} scripted demonstrations per seed (noise {args.demo_noise}, "
            f"not subsampled), paper settings otherwise (with the authors' 1000-update actor warm-up"
            + ("; critics with layer normalisation" if getattr(args, "critic_layer_norm", False) else "")
            + (f"; discount gamma {args.gamma}" if getattr(args, "gamma", PAPER_GAMMA) != PAPER_GAMMA else "")
            + "); evaluation: "
            f"{args.eval_episodes} noise-free episodes on fixed varied seeds, "
            + (f"every {args.dense_eval_every} steps until {args.dense_eval_until}, then " if args.dense_eval_until > 0
               else "") + f"every {args.eval_every} steps.\n\n"
            + markdown_table(["variant", "seeds", "env steps to 80 % (per seed; BC: gradient steps)", "to 90 %",
                              "final success", "peak success",
                              "logit spread E-P (last 20 episodes)", "r(s_a)", "mean Q", "wall s/run"], rows)
            + (f"\n\n{note}" if note else "") + f"\n\n![success curves](plots/{plot.name})")
    raw = {"args": vars(args), "results": results}
    # The variants are in the title: two runs of different variants on one task are two sections.
    write_section(slug, f"{', '.join(results)} on {args.task}" + (f" ({args.name})" if args.name else ""), body, raw)
    return body


def _command_of(stored: dict[str, Any]) -> str:
    """The command line of a stored run (rebuilt from its arguments when it was not stored)."""
    if "command" in stored:
        return stored["command"]
    flags = [f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
             for k, v in stored.items() if v is not None and v is not False and k not in ("combine", "command")]
    return " ".join(["python benchmarks/bench_dac_kuka.py", *(f.removesuffix(" True") for f in flags)])


def combine(names: list[str], out_name: str, note: str = "") -> str:
    """Merge the results of sections ``names`` (runs of the same task and settings, e.g. one
    process per seed) into one section ``out_name`` (with ``note`` after its table); the merged
    sections and their plots leave the report, their JSON stays (it is this section's source)."""
    merged: dict[str, list[dict[str, Any]]] = {}
    args = None
    commands = []
    for name in names:
        data = json.loads((RESULTS / f"{name}.json").read_text())
        commands.append(_command_of(data["args"]))
        stored = argparse.Namespace(**data["args"])
        if args is None:
            args = stored
        elif (stored.task, stored.demos, stored.steps) != (args.task, args.demos, args.steps):
            raise SystemExit(f"{name}: another task, demonstration count or budget than {names[0]}")
        for variant_name, runs in data["results"].items():
            for i, run_ in enumerate(runs):
                run_.setdefault("seed", stored.first_seed + i)
            merged.setdefault(variant_name, []).extend(runs)
    assert args is not None
    args.name = out_name
    runs = "; ".join(f"`{c}`" for c in commands)
    body = render(args, merged, f"Runs (one process each): {runs}; merged by `python benchmarks/bench_dac_kuka.py "
                                f"--combine {' '.join(names)} --name {out_name}`", note)
    for name in names:
        if name != out_name:
            remove_section(name)
            (Path(__file__).resolve().parent / "plots" / f"{name}.png").unlink(missing_ok=True)
    return body


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="KukaReach-v0")
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--demo-noise", type=float, default=0.1)
    parser.add_argument("--variants", nargs="+", default=["dac", "gail", "logd", "bc"])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1")
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--eval-every", type=int, default=1000)
    parser.add_argument("--dense-eval-every", type=int, default=250)
    parser.add_argument("--dense-eval-until", type=int, default=5000)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--normalize-obs", action="store_true")
    parser.add_argument("--disc-lr", type=float, default=1e-3)
    parser.add_argument("--critic-layer-norm", action="store_true", help="agent.td3.critic_layer_norm")
    parser.add_argument("--gamma", type=float, default=PAPER_GAMMA, help=f"agent.td3.gamma (paper: {PAPER_GAMMA})")
    parser.add_argument("--name", default=None, help="report section name (default: dac_<task>)")
    parser.add_argument("--note", default="", help="with --combine: a paragraph placed after the table")
    parser.add_argument("--combine", nargs="+", metavar="SECTION", default=None,
                        help="measure nothing: merge the stored results of these sections (e.g. one run per "
                             "seed, run in parallel) into the section --name")
    args = parser.parse_args()
    if args.combine:
        if not args.name:
            parser.error("--combine needs --name")
        print(combine(args.combine, args.name, args.note))
        return
    torch.set_num_threads(1)

    base = AgentConfig(subsampling=1, normalize_observations=args.normalize_obs,
                       discriminator=DiscriminatorConfig(lr=args.disc_lr),
                       td3=TD3Config(critic_layer_norm=args.critic_layer_norm, gamma=args.gamma))
    cfg = LoopConfig(total_steps=args.steps, eval_every=args.eval_every, dense_eval_every=args.dense_eval_every,
                     dense_eval_until=args.dense_eval_until, eval_episodes=args.eval_episodes)
    results: dict[str, list[dict[str, Any]]] = {v: [] for v in args.variants}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        demos = load_demonstrations(args.task, "scripted", args.demos, args.demo_noise, seed, {})
        for name in args.variants:
            start = time.perf_counter()
            out = run(name, args.task, seed, demos, cfg.__class__(**{**cfg.__dict__, "train_seed": train_seed(seed)}),
                      base)
            out["seconds"] = time.perf_counter() - start
            out["seed"] = seed
            results[name].append(out)
            last = out["evals"][-1]["success_rate"]
            print(f"{name} seed {seed}: final success {last:.2f}, to 90%: "
                  f"{_first_reaching(out)}, {out['seconds']:.0f} s", flush=True)

    command = " ".join(["python benchmarks/bench_dac_kuka.py", *sys.argv[1:]])
    args.command = command
    print(render(args, results, f"Command: `{command}`"))


if __name__ == "__main__":
    main()
