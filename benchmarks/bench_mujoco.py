"""The paper's MuJoCo protocol (section 5, figure 3): DAC and BC from 4 subsampled expert
trajectories on HalfCheetah, Hopper and Walker2d, normalised scores over seeds, next to the
``imitation`` library's GAIL.

    python benchmarks/bench_mujoco.py --task Hopper-v5 --method dac --seed 0   # one run; the same command resumes it
    python benchmarks/bench_mujoco.py --task Hopper-v5 --method bc --seed 0
    python benchmarks/bench_mujoco.py --status                                 # every run: how far, what is left
    python benchmarks/bench_mujoco.py --combine                                # report section and figure

Protocol (the paper's, section 5): demonstrations from ``data/mujoco/<task>.npz`` (written by
``benchmarks/mujoco_experts.py export``); each seed takes ``--demos`` (4) of its trajectories,
drawn with the seed, and the agent keeps every 20th step from a random offset per trajectory
(``AgentConfig.subsampling``; absorbing transitions always kept, weighted 1/20); absorbing
states on; time-limit ends are truncations (no absorbing state); the paper's settings
otherwise (TD3 400-300 with actor gradient clip 40 and learning-rate decay, 2x100 tanh
discriminator with gradient penalty 10, batch 100, 1000 random steps, updates after every
episode). Evaluation: 10 noise-free episodes every 10,000 env steps on fixed reset seeds;
score normalised with the provenance file's returns, 0 = random policy, 1 = expert. BC:
the TD3-shaped actor regressed on the same subsampled steps (same seed, same offsets), for
``--bc-steps`` gradient steps, evaluated on the same episodes.

One process per (task, method, seed): ``runs/bench_mujoco/<task>/<method>-s<seed>/`` holds
``config.json`` (its settings: a second command with other settings is refused),
``metrics.jsonl`` (evaluations, episodes, checkpoints with the wall time so far) and
``checkpoints/latest.pt`` (agent and replay buffer), written every ``--checkpoint-every`` env
steps (BC: at every evaluation) and on SIGINT / SIGTERM; the same command resumes it from
there (``dac_ros.run_dir.Run.open``: metrics logged after the checkpoint are cut and redone). ``--combine`` merges complete and partial runs, lists what remains,
and reads the runs of ``benchmarks/imitation/run_imitation.py`` (``imitation-<algo>-s<seed>``)
into the same table and figure: mean and half a standard deviation over seeds against env
steps, env steps to a 0.9 normalised score and their ratio to DAC's.
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import json
import signal
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import report  # noqa: E402
from run_records import Carried, RunRecords, carried_note  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data" / "mujoco"
RUNS = ROOT / "runs" / "bench_mujoco"
SCRIPT = "benchmarks/bench_mujoco.py"
TASKS = ("HalfCheetah-v5", "Hopper-v5", "Walker2d-v5", "Ant-v5")
PLANNED_TASKS = ("HalfCheetah-v5", "Hopper-v5", "Walker2d-v5")
PLANNED_METHODS = ("dac", "bc")
PAPER_SEEDS = 10
GOAL_SEEDS = 3   # the fewest seeds a claim per task rests on
IMITATION_SEEDS = 3
THRESHOLD = 0.9


# ----------------------------------------------------------------------------- arguments
def add_protocol_arguments(parser: argparse.ArgumentParser, runs: Path, methods: list[str]) -> None:
    """The flags of one run (shared with ``bench_reward_bias.py``)."""
    parser.add_argument("--task", choices=TASKS, default="Hopper-v5")
    parser.add_argument("--method", choices=methods, default=methods[0],
                        help="dac, bc, or one of the agent's variants (dac_ros.core.config.VARIANTS)")
    parser.add_argument("--seed", type=int, default=0, help="agent, demonstration choice, subsampling, episodes")
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps (paper: 1M)")
    parser.add_argument("--bc-steps", type=int, default=100_000, help="BC gradient steps")
    parser.add_argument("--demos", type=int, default=4, help="expert trajectories per seed (paper: 4)")
    parser.add_argument("--subsampling", type=int, default=20, help="keep every N-th expert step (paper: 20)")
    parser.add_argument("--eval-every", type=int, default=10_000, help="env steps (BC: gradient steps; paper: 10k)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="noise-free episodes (paper: 10)")
    parser.add_argument("--checkpoint-every", type=int, default=25_000, help="env steps between checkpoints")
    parser.add_argument("--data", type=Path, default=DATA, help="folder of <task>.npz and <task>.json")
    parser.add_argument("--runs", type=Path, default=runs, help="folder of the run directories")
    parser.add_argument("--report-dir", type=Path, default=None,
                        help="with --combine: write REPORT.md, results/ and plots/ here instead of benchmarks/ "
                             "(trial runs)")


def use_report_dir(path: Path | None) -> Path:
    """Where sections, raw results and plots go: ``benchmarks/`` or ``path``."""
    if path is None:
        return report.BENCH_DIR
    path.mkdir(parents=True, exist_ok=True)
    report.REPORT, report.RESULTS = path / "REPORT.md", path / "results"
    return path


# --------------------------------------------------------------------------------- one run
class Stop(Exception):
    """SIGINT or SIGTERM arrived: checkpoint and exit."""


_SIGNALS: list[str] = []


def _on_signal(signum, frame) -> None:  # noqa: ANN001
    _SIGNALS.append(signal.Signals(signum).name)


def _check_stop(_: int) -> None:
    if _SIGNALS:
        raise Stop(_SIGNALS[0])


def run_path(runs: Path, task: str, method: str, seed: int) -> Path:
    return runs / task / f"{method}-s{seed}"


def demonstration_count(method: str, demos: int) -> int:
    """The fixed-discriminator ablations learn from no demonstrations at all."""
    return 0 if method.startswith("fixed-") else demos


@functools.lru_cache(maxsize=None)   # merge_records checks every record against its task's file
def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _fail(message: str) -> None:
    print(f"{Path(sys.argv[0]).name}: {message}", file=sys.stderr)
    raise SystemExit(1)


def _settings(args: argparse.Namespace, demo_file: Path, provenance: dict[str, Any]) -> dict[str, Any]:
    from dac_ros.core import AgentConfig, BCConfig, variant

    demos = demonstration_count(args.method, args.demos)
    settings: dict[str, Any] = {
        "task": args.task, "method": args.method, "seed": args.seed, "demos": demos,
        "subsampling": args.subsampling, "eval_every": args.eval_every, "eval_episodes": args.eval_episodes,
        "demo_file": demo_file.name, "demo_sha256": _sha256(demo_file),
        "expert_return": provenance["expert_return_mean"], "random_return": provenance["random_return_mean"]}
    if args.method == "bc":
        settings["bc"] = dataclasses.asdict(BCConfig())
    else:
        settings["agent"] = variant(args.method, AgentConfig(subsampling=args.subsampling)).to_dict()
    return json.loads(json.dumps(settings))  # as config.json holds them (lists, not tuples)


def upgraded(settings: dict[str, Any]) -> dict[str, Any]:
    """A record's settings as a run of them is planned now: agent settings added since it was made
    take their defaults (each new setting's default keeps the learner as it was)."""
    from dac_ros.core import AgentConfig

    if "agent" not in settings:
        return settings
    agent = AgentConfig.from_dict(settings["agent"]).to_dict()
    return json.loads(json.dumps({**settings, "agent": agent}))


def run_once(args: argparse.Namespace, script: str) -> int:
    """Train (or resume) the run ``(args.task, args.method, args.seed)`` to its budget."""
    import torch

    from dac_ros.core import BCAgent, DACAgent
    from dac_ros.core.config import AgentConfig, BCConfig
    from dac_ros.core.training import LoopConfig, TrainingLoop, train_bc
    from dac_ros.demo_files import load_npz_demonstrations, normalized_score, read_provenance
    from dac_ros.run_dir import CheckpointError, Run, next_checkpoint_step
    from dac_ros.tasks import make_env, train_seed

    torch.set_num_threads(1)
    demo_file = args.data / f"{args.task}.npz"
    try:
        provenance = read_provenance(demo_file)
        count = demonstration_count(args.method, args.demos)
        demos = load_npz_demonstrations(demo_file, count, seed=args.seed) if count else None
    except ValueError as exc:
        _fail(f"{exc} (make it with: python benchmarks/mujoco_experts.py export --task {args.task})")
    settings = _settings(args, demo_file, provenance)
    path = run_path(args.runs, args.task, args.method, args.seed)
    budget = args.bc_steps if args.method == "bc" else args.steps
    stored = json.loads((path / "config.json").read_text()) if (path / "config.json").exists() else None
    if stored is not None and stored["settings"] != settings:
        changed = sorted(k for k in settings if stored["settings"].get(k) != settings[k])
        _fail(f"{path} was started with other settings ({', '.join(changed)} differ); "
              f"use another --runs folder or remove it")
    try:
        run, state = Run.open(path)   # resumes from checkpoints/latest.pt, metrics cut back to it
    except (CheckpointError, OSError) as exc:
        _fail(str(exc))
    done = progress(path)
    if done["steps_done"] >= budget:
        print(f"{path}: complete ({done['steps_done']} of {budget} steps)")
        return 0
    command = " ".join(["python", script, *sys.argv[1:]])
    run.write_settings({"settings": settings, "budget": budget,
                        "commands": [*(stored["commands"] if stored else []), command],
                        "revisions": [*(stored.get("revisions", []) if stored else []), report.git_revision()],
                        "demo_trajectories": [d.metadata["trajectory"] for d in demos or []]})

    env, eval_env = make_env(args.task, {}), make_env(args.task, {})
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    loop_cfg = LoopConfig(total_steps=budget, eval_every=args.eval_every, dense_eval_until=0,
                          eval_episodes=args.eval_episodes, train_seed=train_seed(args.seed))
    started, seconds_before = time.time(), done["seconds"]
    x_key = "bc_steps" if args.method == "bc" else "env_steps"

    def save() -> None:  # the checkpoint row carries the run's wall time so far
        run.save(agent, extra={"seconds": round(seconds_before + time.time() - started, 1)})

    def on_eval(row: dict[str, Any]) -> None:
        row = {**row, "score": normalized_score(row["mean_return"], provenance)}
        run.log("eval", row)
        rate = (row[x_key] - first) / max(1e-9, time.time() - started)
        print(f"{args.task} {args.method} seed {args.seed}: {row[x_key]:>8d} {x_key.replace('_', ' ')}, return "
              f"{row['mean_return']:8.1f}, score {row['score']:.2f} ({rate:.0f} steps/s this session)", flush=True)

    if args.method == "bc":
        agent: Any = BCAgent.from_state_dict(state) if state else BCAgent(
            obs_dim, act_dim, BCConfig(), demos, subsampling=args.subsampling, seed=args.seed)
        first = agent.steps

        def on_bc_eval(row: dict[str, Any]) -> None:
            on_eval(row)
            save()

        train: Callable[[], Any] = lambda: train_bc(agent, eval_env, loop_cfg, on_eval=on_bc_eval,
                                                    on_progress=_check_stop)
    else:
        if state:
            agent = DACAgent.from_state_dict(state)
            agent.end_episode()  # the episode cut by the checkpoint is not continued
            print(f"resuming {path} at {agent.env_steps} env steps", flush=True)
        else:
            expert = demos or None   # a fixed discriminator needs none
            agent = DACAgent(obs_dim, act_dim, AgentConfig.from_dict(settings["agent"]), expert, seed=args.seed)
        first = agent.env_steps
        next_checkpoint = [next_checkpoint_step(agent.env_steps, args.checkpoint_every)]

        def on_episode(row: dict[str, Any]) -> None:
            run.log("episode", row)
            if agent.env_steps >= next_checkpoint[0]:
                save()
                next_checkpoint[0] = next_checkpoint_step(agent.env_steps, args.checkpoint_every)

        train = TrainingLoop(agent, env, eval_env, loop_cfg, on_episode=on_episode, on_eval=on_eval,
                             on_progress=_check_stop).run

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    try:
        train()
    except Stop as why:
        print(f"{why}: saving {path}", flush=True)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if isinstance(agent, DACAgent):
            agent.end_episode()
            if not demos and agent.discriminator_steps:
                raise AssertionError("a run without demonstrations trained its discriminator")
        save()
    return 0


# ------------------------------------------------------------------------------ reading runs
def progress(path: Path) -> dict[str, Any]:
    """How far the run in ``path`` got: its evaluations, steps done, wall seconds."""
    from dac_ros.run_dir import Run

    rows = Run(path).rows()
    evals = [r for r in rows if r.get("kind") == "eval"]
    x_key = "bc_steps" if path.name.startswith("bc-") else "env_steps"
    seconds = [r["seconds"] for r in rows if r.get("kind") == "checkpoint" and "seconds" in r]
    return {"evals": evals, "x_key": x_key, "steps_done": max((r[x_key] for r in evals), default=0),
            "seconds": seconds[-1] if seconds else 0.0, "episodes": [r for r in rows if r.get("kind") == "episode"]}


def collect(runs: Path, data: Path) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """``task -> method -> [run]``: this project's runs and ``imitation``'s, each with its
    ``curve`` ``[(x, score)]``, ``complete``, ``seed``, ``steps_done``, ``budget``, ``seconds``."""
    from dac_ros.demo_files import normalized_score, read_provenance

    found: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for config_file in sorted(runs.glob("*/*-s*/config.json")):
        config = json.loads(config_file.read_text())
        settings, done = config["settings"], progress(config_file.parent)
        found.setdefault(settings["task"], {}).setdefault(settings["method"], []).append({
            "seed": settings["seed"], "curve": [(r[done["x_key"]], r["score"]) for r in done["evals"]],
            "returns": [(r[done["x_key"]], r["mean_return"]) for r in done["evals"]],
            "x_key": done["x_key"], "steps_done": done["steps_done"], "budget": config["budget"],
            "complete": done["steps_done"] >= config["budget"], "seconds": done["seconds"],
            "command": config["commands"][-1], "settings": settings, "revisions": config.get("revisions", []),
            "tail": _tail_stats(done["episodes"])})
    for result_file in sorted(runs.glob("*/imitation-*-s*/result.json")):
        result = json.loads(result_file.read_text())
        try:
            provenance = read_provenance(data / f"{result['task']}.npz")
        except ValueError as exc:
            print(f"skipping {result_file.parent}: {exc}", file=sys.stderr)
            continue
        x_key, evals = result["x_key"], result["evaluations"]
        found.setdefault(result["task"], {}).setdefault(f"imitation-{result['algo']}", []).append({
            "seed": result["seed"], "curve": [(r[x_key], normalized_score(r["mean_return"], provenance)) for r in evals],
            "returns": [(r[x_key], r["mean_return"]) for r in evals], "x_key": x_key,
            "steps_done": evals[-1][x_key] if evals else 0, "budget": result["steps"],
            "complete": bool(result.get("complete")), "seconds": evals[-1].get("seconds") if evals else None,
            "command": result["commands"][-1],
            "settings": result["settings"], "gym_id": result["gym_id"], "tail": {}})
    for methods in found.values():
        for rs in methods.values():
            rs.sort(key=lambda r: r["seed"])
    return found


def merge_records(found: dict[str, dict[str, list[dict[str, Any]]]], section: str, args: argparse.Namespace
                  ) -> dict[str, Carried]:
    """Keep ``found``'s runs in the repository's run records of ``section``, and add the recorded runs
    this machine does not have (made elsewhere or earlier), returning those carried in.

    A run here replaces its record unless the record got further (a partial run started again
    elsewhere: the longer curve stands). A recorded run of the project's own is carried only while
    its settings are still those a run of it gets now (``_settings`` from ``args``' protocol)."""
    from dac_ros.demo_files import read_provenance

    records, carried = RunRecords(section, upgrade=upgraded), {}
    here = set()
    for task, methods in found.items():
        for method, rs in methods.items():
            for i, r in enumerate(rs):
                name = f"{task}/{method}-s{r['seed']}"
                here.add(name)
                summary = json.loads(json.dumps(r))
                earlier = records.load(name, summary["settings"])
                if earlier is not None and earlier.summary["steps_done"] > summary["steps_done"]:
                    rs[i], carried[name] = earlier.summary, earlier
                else:   # the revisions it ran at (none noted: this checkout's)
                    records.save(name, summary["settings"], summary,
                                 "/".join(dict.fromkeys(summary.get("revisions", []))) or None)
    for name, row in records.rows().items():
        if name in here:
            continue
        task, run = name.split("/")
        method, seed = run.rsplit("-s", 1)
        if not method.startswith("imitation-"):
            demo_file = args.data / f"{task}.npz"
            try:
                now = _settings(argparse.Namespace(**{**vars(args), "task": task, "method": method,
                                                      "seed": int(seed)}), demo_file, read_provenance(demo_file))
            except (OSError, ValueError):
                continue
            if row["settings"] != now:
                continue
        found.setdefault(task, {}).setdefault(method, []).append(row["summary"])
        carried[name] = Carried.of(row)
    for task, methods in found.items():   # the same order whichever runs this machine has
        for rs in methods.values():
            rs.sort(key=lambda r: r["seed"])
        found[task] = dict(sorted(methods.items()))
    return carried


def _tail_stats(episodes: list[dict[str, Any]]) -> dict[str, float]:
    """Reward-scale statistics averaged over the last 20 training episodes."""
    tail = [e for e in episodes if "critic_loss" in e][-20:]
    keys = ("logit_spread", "absorbing_reward", "q")
    return {k: float(np.mean([e[k] for e in tail])) for k in keys if tail and all(k in e for e in tail)}


def first_reaching(curve: list[tuple[int, float]], threshold: float = THRESHOLD) -> int | None:
    return next((int(x) for x, y in curve if y >= threshold), None)


def status(runs: Path) -> int:
    paths = sorted(p for p in runs.glob("*/*-s*") if p.is_dir())
    if not paths:
        print(f"no runs under {runs}")
    for path in paths:
        if path.name.startswith("imitation-"):
            result_file = path / "result.json"
            if not result_file.exists():
                continue
            result = json.loads(result_file.read_text())
            evals, budget, x_key = result["evaluations"], result["steps"], result["x_key"]
            done, last = (evals[-1][x_key] if evals else 0), (evals[-1]["mean_return"] if evals else None)
        else:
            if not (path / "config.json").exists():
                continue
            budget = json.loads((path / "config.json").read_text())["budget"]
            p = progress(path)
            x_key, done = p["x_key"], p["steps_done"]
            last = p["evals"][-1]["mean_return"] if p["evals"] else None
        state = "complete" if done >= budget else "partial"
        print(f"{path.parent.name:<15} {path.name:<22} {state:<8} {done:>9d} / {budget} {x_key.replace('_', ' ')}"
              + (f", last return {last:.1f}" if last is not None else ""))
    return 0


# --------------------------------------------------------------------------------- the figure
def mean_curve(curves: list[list[tuple[float, float]]]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(x, mean, half std, seeds)`` over seeds on the union of evaluation steps; at each x only
    the seeds whose run got that far count (partial runs are not extended)."""
    grid = np.unique(np.concatenate([[x for x, _ in c] for c in curves if c]))
    values = np.full((len(curves), len(grid)), np.nan)
    for i, c in enumerate(curves):
        if not c:
            continue
        xs, ys = np.array([x for x, _ in c], float), np.array([y for _, y in c], float)
        inside = grid <= xs[-1]
        values[i, inside] = np.interp(grid[inside], xs, ys)
    seeds = np.sum(~np.isnan(values), axis=0)
    return grid, np.nanmean(values, axis=0), 0.5 * np.nanstd(values, axis=0), seeds


def plot_tasks(found: dict[str, dict[str, list[dict[str, Any]]]], path: Path, title: str,
               value: str = "curve", ylabel: str = "normalised score (0 random, 1 expert)",
               hline: float | None = THRESHOLD, extra: Callable[[Any, str], None] | None = None) -> None:
    """One panel per task: per method the mean and half a standard deviation over seeds
    (``value``: ``curve`` for the score, ``returns`` for the return); BC as a flat line at its
    final value; a log x axis where ``imitation``'s runs go past 3x the others' steps."""
    import matplotlib
    from dac_ros.plotting import seeds_label

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted(found)
    colors = {m: f"C{i}" for i, m in enumerate(sorted({m for ms in found.values() for m in ms}))}
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.2 * len(tasks), 3.8), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        methods = found[task]
        env_runs = [r for m, rs in methods.items() for r in rs if r["x_key"] == "env_steps"]
        ours = max((r["steps_done"] for m, rs in methods.items() if not m.startswith("imitation-") for r in rs
                    if r["x_key"] == "env_steps"), default=0)
        longest = max((r["steps_done"] for r in env_runs), default=0)
        for method, rs in sorted(methods.items()):
            curves, color = [r[value] for r in rs if r[value]], colors[method]
            if not curves:
                continue
            if rs[0]["x_key"] != "env_steps":   # BC: no environment interaction
                finals = [c[-1][1] for c in curves]
                ax.axhline(float(np.mean(finals)), ls=":", color=color, label=f"{method} (final, {seeds_label(len(finals))})")
                continue
            x, mean, half, seeds = mean_curve(curves)
            ax.plot(x, mean, color=color, label=f"{method} ({seeds_label(len(curves))})")
            ax.fill_between(x, mean - half, mean + half, color=color, alpha=0.2)
        if hline is not None:
            ax.axhline(hline, color="grey", lw=0.8, ls="--")
        if extra:
            extra(ax, task)
        if ours and longest > 3 * ours:
            ax.set_xscale("log")
            ax.set_xlim(left=5_000)
        ax.set_title(task)
        ax.set_xlabel("environment steps")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -------------------------------------------------------------------------------- the section
def _fmt_steps(steps: int | None) -> str:
    return "never" if steps is None else (f"{steps / 1e6:.2f}M" if steps >= 1_000_000 else f"{steps // 1000}k")


def rate_of(run: dict[str, Any]) -> float | None:
    """The run's steps (env steps; BC: gradient steps) a wall-clock second so far, if it timed itself."""
    return run["steps_done"] / run["seconds"] if run.get("seconds") else None


def medians_to_threshold(methods: dict[str, list[dict[str, Any]]]) -> dict[str, float | None]:
    """Per method: the median over its seeds that got there of the env steps to the first 0.9."""
    medians: dict[str, float | None] = {}
    for method, rs in methods.items():
        hits = [s for s in (first_reaching(r["curve"]) for r in rs) if s is not None]
        medians[method] = float(np.median(hits)) if hits else None
    return medians


def ratio_text(methods: dict[str, list[dict[str, Any]]], medians: dict[str, float | None], method: str,
               reference: str = "dac") -> str:
    """``method``'s env steps to 0.9 over ``reference``'s (medians); a lower bound where no seed got there."""
    if method == reference or not medians.get(reference) or methods[method][0]["x_key"] != "env_steps":
        return "-"
    if medians[method]:
        return f"{medians[method] / medians[reference]:.1f}x"
    # no seed there yet: each would get there later than the steps it has run
    return f"> {min(r['steps_done'] for r in methods[method]) / medians[reference]:.1f}x"


def headline(found: dict[str, dict[str, list[dict[str, Any]]]], reference: str = "dac") -> str:
    """Per task: the reference's median env steps to 0.9 and each other env-step method's ratio to it."""
    parts = []
    for task in sorted(found):
        methods = found[task]
        if reference not in methods:
            continue
        medians = medians_to_threshold(methods)
        rs = methods[reference]
        hits = sum(first_reaching(r["curve"]) is not None for r in rs)
        ratios = {m: ratio_text(methods, medians, m, reference) for m in methods}
        peers = [f"{m} {ratio}" for m, ratio in ratios.items() if ratio != "-"]
        median = medians[reference]
        parts.append(f"{task.split('-')[0]}: {reference} {THRESHOLD} at {_fmt_steps(int(median) if median else None)} "
                     f"({hits}/{len(rs)} seeds)" + (f", {', '.join(peers)}" if peers else ""))
    return "; ".join(parts)


def task_table(methods: dict[str, list[dict[str, Any]]], reference: str = "dac") -> str:
    """Per method: runs, final and best score, env steps to 0.9 and the ratio to ``reference``'s."""
    medians = medians_to_threshold(methods)
    rows = []
    for method, rs in methods.items():
        finals = [r["curve"][-1][1] for r in rs if r["curve"]]
        bests = [max(y for _, y in r["curve"]) for r in rs if r["curve"]]
        reached = [first_reaching(r["curve"]) for r in rs]
        bc = rs[0]["x_key"] != "env_steps"
        ratio = ratio_text(methods, medians, method, reference)
        runs = ", ".join(f"s{r['seed']}" + ("" if r["complete"] else f" ({_fmt_steps(r['steps_done'])})")
                         for r in rs)
        seconds = [r["seconds"] for r in rs if r["complete"] and r["seconds"]]
        rates = [x for x in map(rate_of, rs) if x is not None]
        # How well it holds: the lowest evaluation from its first at 0.9 on (a swinging curve shows here).
        after = ", ".join("-" if x0 is None else f"{min(y for x, y in r['curve'] if x >= x0):.2f}"
                          for r, x0 in zip(rs, reached))
        rows.append([method, runs,
                     f"{np.mean(finals):.2f} ± {np.std(finals):.2f}" if finals else "-",
                     ", ".join(f"{f:.2f}" for f in finals), f"{np.mean(bests):.2f}" if bests else "-",
                     "-" if bc else f"{_fmt_steps(int(medians[method])) if medians[method] else 'never'} "
                                    f"({sum(s is not None for s in reached)}/{len(rs)} seeds)",
                     "-" if bc else after, ratio, f"{np.median(rates):.0f}" if rates else "-",
                     f"{np.median(seconds) / 60:.1f}" if seconds else "-"])
    return report.markdown_table(
        ["method", "runs (partial: steps so far)", "last score, mean ± std", "per seed", "best score (mean)",
         f"env steps to {THRESHOLD} (median)", f"lowest score after the first {THRESHOLD}, per seed",
         f"ratio to {reference}", "steps/s a run (median; BC: gradient steps)", "min/run (median)"], rows)


def compute_left(found: dict[str, dict[str, list[dict[str, Any]]]], tasks: tuple[str, ...],
                 seed_counts: tuple[int, ...], budget: int, carried: dict[str, Carried],
                 method: str = "dac") -> str:
    """What finishing ``method``'s runs (each of ``seed_counts`` seeds per task, ``budget`` env steps
    each) would take here at the rate its runs have had so far (env steps over their wall seconds).
    A partial run here resumes from its checkpoint; one known only from its record (``carried``: its
    run directory is on another machine, or gone) starts again from 0."""
    runs = [r for t in tasks for r in found.get(t, {}).get(method, [])]
    rates = [x for x in map(rate_of, runs) if x is not None]
    if not rates:
        return ""
    done = {(t, r["seed"]): r["steps_done"] for t in tasks for r in found.get(t, {}).get(method, [])
            if r["complete"] or f"{t}/{method}-s{r['seed']}" not in carried}
    restart = sorted(f"{t} seed {r['seed']}" for t in tasks for r in found.get(t, {}).get(method, [])
                     if (t, r["seed"]) not in done)
    rate = float(np.median(rates))

    def left(seeds: int) -> str:
        steps = sum(max(0, budget - done.get((t, seed), 0)) for t in tasks for seed in range(seeds))
        return f"{seeds} seeds: {steps / 1e6:.2f}M env steps, {steps / rate / 3600:.1f} core-hours"

    return (f"Compute left to take `{method}` to {_fmt_steps(budget)} env steps on {len(tasks)} tasks with "
            + "; with ".join(left(n) for n in sorted(set(seed_counts)))
            + f" (one run per core, at the median rate of its {len(rates)} runs so far: {rate:.0f} env steps/s, "
              f"range {min(rates):.0f}-{max(rates):.0f})"
            + (f"; the partial runs known here only from their records start again from 0 ({', '.join(restart)})"
               if restart else "") + ".")


def remaining(found: dict[str, dict[str, list[dict[str, Any]]]], tasks: tuple[str, ...], methods: tuple[str, ...],
              seeds: int, script: str, imitation_seeds: int = 0) -> list[str]:
    """Commands of the planned runs that are missing or not complete: ``methods`` with seeds
    ``0 .. seeds - 1`` and ``imitation``'s GAIL with seeds ``0 .. imitation_seeds - 1``."""
    plan = [(m, seeds) for m in methods] + ([("imitation-gail", imitation_seeds)] if imitation_seeds else [])
    todo = []
    for task in tasks:
        for method, count in plan:
            have = {r["seed"]: r for r in found.get(task, {}).get(method, [])}
            for seed in range(count):
                if seed in have and have[seed]["complete"]:
                    continue
                if seed in have:   # partial: its own command continues it
                    todo.append(f"{have[seed]['command']}  # at {_fmt_steps(have[seed]['steps_done'])}")
                elif method.startswith("imitation-"):
                    todo.append(f".venv-imitation/bin/python benchmarks/imitation/run_imitation.py --task {task} "
                                f"--algo {method.removeprefix('imitation-')} --seed {seed}")
                else:
                    todo.append(f"python {script} --task {task} --method {method} --seed {seed}")
    return todo


#: The TD3 paper's figures (Fujimoto et al. 2018, table 1: the maximum average return over 10 trials of
#: 1M env steps, MuJoCo -v1 tasks), beside which each expert made here is read.
TD3_PAPER = {"HalfCheetah-v5": "9637 ± 859", "Hopper-v5": "3564 ± 115", "Walker2d-v5": "4683 ± 540",
             "Ant-v5": "4372 ± 1000"}


def experts_table(data: Path) -> str:
    """The experts behind the demonstration files in ``data``: how long each trained, its return over the
    file's trajectories, the random policy's, and the TD3 paper's figure for the task."""
    from dac_ros.demo_files import read_provenance

    rows = []
    for npz in sorted(data.glob("*.npz")):
        prov = read_provenance(npz)
        expert = prov["expert"]
        rows.append([prov["task"], f"{expert['trained_env_steps'] // 1000}k",
                     f"{expert['checkpoint_env_steps'] // 1000}k",
                     f"{prov['expert_return_mean']:.0f} ± {prov['expert_return_std']:.0f} ({prov['trajectories']})",
                     str(len(prov.get("skipped_falls", []))), f"{prov['random_return_mean']:.0f}",
                     TD3_PAPER.get(prov["task"], "-")])
    return ("The experts (`benchmarks/mujoco_experts.py`, the project's TD3 with the TD3 paper's settings, on the "
            "task's own reward) behind the demonstration files in `data/mujoco/`: *checkpoint* is the evaluation the "
            "trajectories were rolled out from (its best); *return* is over the file's trajectories, which all run "
            "to the 1000-step time limit; *falls skipped*: rollouts that fell first and are not in the file; the TD3 "
            "paper's figure is the maximum average return over 10 trials of 1M env steps on the -v1 tasks.\n\n"
            + report.markdown_table(["task", "trained env steps", "checkpoint", "expert return (trajectories)",
                                     "falls skipped", "random policy", "TD3 paper, 1M env steps"], rows))


def combine(args: argparse.Namespace) -> int:
    out = use_report_dir(args.report_dir)
    found = collect(args.runs, args.data)
    carried = merge_records(found, "bench_mujoco", args)
    if not found:
        _fail(f"no runs under {args.runs} and none recorded")
    plot = out / "plots" / "bench_mujoco.png"
    plot_tasks(found, plot, "4 subsampled expert trajectories; mean and half a std over seeds")
    todo = remaining(found, args.tasks, args.methods, args.seeds, SCRIPT, args.imitation_seeds)
    p = protocol_of(found)
    parts = [f"Merged by `python {SCRIPT} --combine` from the runs under `{_relative(args.runs)}` "
             f"(one process each: `python {SCRIPT} --task T --method M --seed S`). The paper's protocol: "
             f"{p['demos']} expert trajectories per seed, every {p['subsampling']}th step kept from a random "
             f"offset, absorbing states, time limits as truncation, paper settings otherwise; evaluation "
             f"{p['eval_episodes']} noise-free episodes every {p['eval_every']} env steps; score 0 = random "
             f"policy, 1 = the expert (the demonstration file's provenance). BC: {p['bc_budget']} gradient steps on "
             f"the same subsampled steps, drawn as a flat line at its final score. `td3`: TD3 alone on the "
             f"task's own reward, no demonstrations, the same settings and evaluations (the learner's validation "
             f"on the task): its lowest score after the first 0.9 says whether plain TD3's noise-free evaluations "
             f"swing as DAC's do. "
             f"`imitation-gail` (and `-airl`, `-bc`): the imitation library (1.0.1) with PPO, its tuned settings and "
             f"`allow_variable_horizon=True`, on gymnasium 0.29's -v4 tasks (`benchmarks/imitation/run_imitation.py`)"
             + (f", evaluated every {p['imitation_eval_every']} env steps (so its first 0.9 lies up to that many env "
                f"steps after the true crossing). Without absorbing states GAIL's positive reward "
                f"-log(1 - D) is also a bonus for staying alive, which on Hopper and Walker2d is most of what the "
                f"expert does." if p["imitation_eval_every"] != "-" else ".")]
    if carried:
        parts.append(carried_note(carried, "benchmarks/results/records/bench_mujoco/"))
    parts.append(experts_table(args.data))
    for task in sorted(found):
        parts.append(f"### {task}\n\n" + task_table(found[task]))
    scale = _scale_table(found)
    if scale:
        parts.append("Reward scale at the end of each run (last 20 training episodes, mean over seeds):\n\n" + scale)
    parts.append(f"![normalised score](plots/{plot.name})")
    planned = (f"{len(args.tasks)} tasks x {len(args.methods)} methods x {args.seeds} seeds"
               + (f", imitation-gail x {args.imitation_seeds} seeds" if args.imitation_seeds else ""))
    left = compute_left(found, args.tasks, (GOAL_SEEDS, args.seeds), args.steps, carried)
    if left:
        parts.append(left)
    if todo:
        shown = "\n".join(todo[:40]) + (f"\n... and {len(todo) - 40} more" if len(todo) > 40 else "")
        parts.append(f"Remaining of the planned runs ({planned}): {len(todo)}\n\n```\n{shown}\n```")
    else:
        parts.append(f"All planned runs ({planned}) are complete.")
    body = "\n\n".join(parts)
    report.write_section("bench_mujoco", "The paper's MuJoCo protocol: DAC, BC and imitation's GAIL", body,
                         {"runs": found, "protocol": {k: v for k, v in vars(args).items()
                                                      if k in ("demos", "subsampling", "eval_every", "eval_episodes",
                                                               "bc_steps")}},
                         headline=headline(found))
    print(body)
    print(f"\nwrote the section to {report.REPORT}", file=sys.stderr)
    return 0


def protocol_of(found: dict[str, dict[str, list[dict[str, Any]]]]) -> dict[str, str]:
    """The settings the project's runs used (``a / b`` where runs differ)."""
    values: dict[str, set] = {k: set() for k in ("demos", "subsampling", "eval_every", "eval_episodes", "bc_budget",
                                                 "imitation_eval_every")}
    for methods in found.values():
        for method, rs in methods.items():
            for r in rs:
                if method.startswith("imitation-"):
                    values["imitation_eval_every"].add(r["settings"]["eval_every"])
                    continue
                for k in ("demos", "subsampling", "eval_every", "eval_episodes"):
                    if not (k == "demos" and method.startswith("fixed-")) and not (k == "eval_every" and method == "bc"):
                        values[k].add(r["settings"][k])
                if method == "bc":
                    values["bc_budget"].add(r["budget"])
    return {k: " / ".join(str(x) for x in sorted(v)) if v else "-" for k, v in values.items()}


def _scale_table(found: dict[str, dict[str, list[dict[str, Any]]]]) -> str:
    rows = []
    for task, methods in sorted(found.items()):
        for method, rs in methods.items():
            tails = [r["tail"] for r in rs if r["tail"]]
            if tails:
                cell = {k: np.mean([t[k] for t in tails if k in t]) for k in ("logit_spread", "absorbing_reward", "q")
                        if any(k in t for t in tails)}
                rows.append([task, method, *(f"{cell[k]:.2f}" if k in cell else "-"
                                             for k in ("logit_spread", "absorbing_reward", "q"))])
    return report.markdown_table(["task", "method", "logit spread expert - policy", "r(s_a)", "mean Q"],
                                 rows) if rows else ""


def _relative(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def main() -> int:
    from dac_ros.core.config import VARIANTS

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_protocol_arguments(parser, RUNS, ["dac", "bc", *sorted(v for v in VARIANTS if v != "dac")])
    parser.add_argument("--status", action="store_true", help="list the runs and exit")
    parser.add_argument("--combine", action="store_true", help="merge the runs into the report section")
    parser.add_argument("--tasks", nargs="+", default=list(PLANNED_TASKS), help="with --combine: the planned tasks")
    parser.add_argument("--methods", nargs="+", default=list(PLANNED_METHODS),
                        help="with --combine: the planned methods")
    parser.add_argument("--seeds", type=int, default=PAPER_SEEDS, help="with --combine: planned seeds 0..N-1 "
                                                                       "(paper: 10)")
    parser.add_argument("--imitation-seeds", type=int, default=IMITATION_SEEDS,
                        help="with --combine: planned seeds of imitation's GAIL (run_imitation.py, 10M steps each)")
    args = parser.parse_args()
    args.tasks, args.methods = tuple(args.tasks), tuple(args.methods)
    if args.status:
        return status(args.runs)
    if args.combine:
        return combine(args)
    return run_once(args, SCRIPT)


if __name__ == "__main__":
    sys.exit(main())
