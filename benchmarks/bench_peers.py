"""DAC against its peers on Kuka-Reach, same demonstrations: the project's DAC and BC, and the
``imitation`` library's (1.0.1) GAIL and AIRL with PPO generators.

    bash benchmarks/imitation/setup.sh                 # once: .venv-imitation (the library's own pins)
    python benchmarks/bench_peers.py --jobs 2          # every run not yet complete, then the report section
    python benchmarks/bench_peers.py --status          # which runs are complete, which remain
    python benchmarks/bench_peers.py --report-only     # the report section from the runs so far

Demonstrations: the scripted expert's (action noise 0.1), ``--demos`` episodes, the set a project
run of that seed loads (``dac_train --seed s``); they are written once per seed to
``runs/bench_peers/demos/`` as a demonstration file (``dac_ros.demo_files``), which the library's
runs read, so every method learns from the same steps. No subsampling (the paper's Kuka setting).

Runs, one process each, resumable (the same command continues an interrupted one):

* ``dac``, ``bc``: ``dac_train`` (``--steps`` env steps; BC: ``--bc-steps`` gradient steps),
  evaluated as ``dac_train`` does (every 1000 env steps, every 250 before 5000, 50 layouts);
* ``gail``, ``airl``: ``benchmarks/imitation/run_imitation.py`` in ``.venv-imitation``,
  ``--adversarial-steps`` env steps (8 environments), evaluated every ``--adversarial-eval-every``
  env steps on the same 50 layouts. The library ships no settings for these tasks; two are
  compared, on seed 0 only: ``kuka`` (``benchmarks/imitation/kuka_<algo>.json``: PPO with
  Stable-Baselines3's defaults, 2048-step rounds, 8 discriminator updates a round) and
  ``seals-hopper`` (the library's own tuned settings for its Hopper task: 8192-step rounds,
  16 discriminator updates, reward output normalised). The one with the higher mean success
  over its seed-0 evaluations runs the other seeds. Both are built with
  ``allow_variable_horizon=True`` (Kuka episodes end when the block is reached), which the
  library warns biases them: GAIL's reward ``-log(1 - D)`` is positive everywhere, a survival
  bonus that pays for not finishing, the bias the DAC paper's absorbing states remove.
* Pinned runs, which say where a run reached 90 % to within the time its policy takes to change,
  and on more than one lucky evaluation: evaluated as often as that, and stopped at the first
  policy at 90 % on 3 disjoint sets of 50 layouts, evaluated one after the other with no training
  between (the rule ``make demo`` stops on). Their ratios are to each other.
* ``dac-dense``, ``dac-catch-up-dense``: the same as ``dac`` and ``dac-catch-up``, pinned:
  evaluated every 50 env steps (``--dense-eval-every 50 --stop-at-success 0.9 --stop-confirm
  --stop-patience 3``).
* ``<algo>`` with ``<settings>-each-round``: where a library method's chosen settings reached
  90 % on every seed, the same runs again, pinned: evaluated after every PPO round
  (``run_imitation.py --stop-at 0.9 --stop-patience 3``). At the same code a run's training does
  not depend on how often it is evaluated (the evaluations draw on none of its random streams:
  runs evaluated every 2048 and every 4096 env steps hold the same weights after 8192); the
  report counts the evaluations an each-round run shares with its coarser run that agree, and
  names the revisions both were made at.

The figure a user would deploy by: each run's final policy on 100 held-out layouts (reset seeds
3,000,000 + i, used by no run for anything else).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from report import markdown_table, write_section  # noqa: E402
from run_pool import RunPool  # noqa: E402
from run_records import RunRecords, carried_note  # noqa: E402

TASK = "KukaReach-v0"
IMITATION_PYTHON = ROOT / ".venv-imitation" / "bin" / "python"
LIBRARY_TUNED = "imitation/scripts/config/tuned_hps/{algo}_seals_hopper_best_hp_eval.json"


def library_tuned(algo: str) -> Path:
    """The library's own tuned settings for its Hopper task, in ``.venv-imitation``."""
    found = sorted((ROOT / ".venv-imitation" / "lib").glob(f"python3*/site-packages/{LIBRARY_TUNED.format(algo=algo)}"))
    if not found:
        raise SystemExit(f"bench_peers: no {LIBRARY_TUNED.format(algo=algo)} in .venv-imitation")
    return found[0]


SETTINGS = {"kuka": lambda algo: HERE / "imitation" / f"kuka_{algo}.json", "seals-hopper": library_tuned}
TUNING_SEED = 0
ADVERSARIAL = ("airl", "gail")   # the library's methods, each with both settings on the tuning seed
#: The project's methods -> their dac_train flags (dac-catch-up: the random start's updates at once, agent.catch_up).
OURS = {"dac": ["--algo", "dac"], "dac-catch-up": ["--algo", "dac", "--set", "agent.catch_up=true"],
        "bc": ["--algo", "bc"]}
#: A run that pins its crossing: evaluated as often as its policy changes, or nearly, and stopped at
#: the first policy at 90 % on PATIENCE disjoint sets of 50 layouts, evaluated one after the other
#: with no training between (dac_train's --stop-confirm), so a lucky evaluation does not count.
#: The library's (a settings tag's suffix): after every PPO round, the only times its policy
#: changes. The project's (a method's suffix): every DENSE_EVERY env steps (its policy changes
#: every env step; an evaluation waits for the episode's end).
EACH_ROUND, DENSE, DENSE_EVERY, PATIENCE = "-each-round", "-dense", 50, 3
OURS.update({f"{m}{DENSE}": [*OURS[m], "--dense-eval-every", str(DENSE_EVERY), "--stop-at-success", "0.9",
                             "--stop-confirm", "--stop-patience", str(PATIENCE)] for m in ("dac", "dac-catch-up")})
METHODS = (*ADVERSARIAL, *OURS)
PLOT = HERE / "plots" / "peers_kukareach.png"


# ------------------------------------------------------------------ demonstrations
def demo_file(work: Path, demos: int, seed: int) -> Path:
    return work / "demos" / f"{TASK}-scripted-{demos}-s{seed}.npz"


def export_demos(work: Path, demos: int, seed: int) -> Path:
    """The demonstrations ``dac_train --seed seed --demos demos`` loads, as a demonstration file."""
    from dac_ros.demo_files import write_npz_demonstrations
    from dac_ros.tasks import load_demonstrations

    path = demo_file(work, demos, seed)
    if not path.exists():
        episodes = load_demonstrations(TASK, "scripted", demos, 0.1, seed)
        write_npz_demonstrations(path, episodes)
        print(f"wrote {path}: {len(episodes)} episodes, {sum(len(e) for e in episodes)} steps", flush=True)
    return path


# ------------------------------------------------------------------ the runs
def run_dir(work: Path, method: str, seed: int, tag: str = "") -> Path:
    if method in OURS:
        return work / TASK / f"{method}-s{seed}"
    return work / TASK / f"imitation-{method}{'-' + tag if tag else ''}-s{seed}"


def evaluations(path: Path) -> list[dict[str, Any]]:
    """A run's evaluations so far, each with ``x`` (env steps; BC: gradient steps) and ``success_rate``."""
    result = path / "result.json"
    if result.exists():
        r = json.loads(result.read_text())
        return [{"x": e[r["x_key"]], **e} for e in r["evaluations"]]
    from dac_ros.run_dir import Run

    if not (path / "metrics.jsonl").exists():
        return []
    return [{"x": e.get("bc_steps", e["env_steps"]), **e} for e in Run(path).evaluations()]


def held_out(path: Path) -> dict[str, Any] | None:
    result = path / "result.json"
    if result.exists():
        return json.loads(result.read_text()).get("held_out")
    out = path / "held_out.json"
    return json.loads(out.read_text()) if out.exists() else None


def budget(args: argparse.Namespace, method: str) -> int:
    return args.bc_steps if method == "bc" else args.steps if method in OURS else args.adversarial_steps


def settings_file(method: str, tag: str) -> Path:
    return SETTINGS[tag.removesuffix(EACH_ROUND)](method)


def eval_every(args: argparse.Namespace, method: str, tag: str) -> int:
    """A library run's env steps between evaluations: ``--adversarial-eval-every``, or its
    settings' PPO round (the rollout batch of every environment) for an each-round run."""
    if tag.endswith(EACH_ROUND):
        return int(json.loads(settings_file(method, tag).read_text())["rl"]["batch_size"])
    return args.adversarial_eval_every


def pinned(method: str, tag: str) -> bool:
    return tag.endswith(EACH_ROUND) or method.endswith(DENSE)


def coarse_of(method: str, seed: int, tag: str) -> tuple[str, int, str]:
    """The run a pinned run pins the crossing of."""
    return method.removesuffix(DENSE), seed, tag.removesuffix(EACH_ROUND)


def label_of(method: str, tag: str) -> str:
    if method.endswith(DENSE):
        return f"{method.removesuffix(DENSE)} (evaluated every {DENSE_EVERY} env steps)"
    if not tag:
        return method
    if tag.endswith(EACH_ROUND):
        return f"{method} ({tag.removesuffix(EACH_ROUND)} settings, evaluated each round)"
    return f"{method} ({tag} settings)"


def run_settings(args: argparse.Namespace, method: str, seed: int, tag: str) -> dict[str, Any]:
    """What defines a run: a record of it stands for the run only while these are the same."""
    settings = {"task": TASK, "method": method, "seed": seed, "tag": tag, "demos": args.demos,
                "budget": budget(args, method), "held_out_episodes": args.held_out_episodes}
    if method not in OURS:
        settings["eval_every"] = eval_every(args, method, tag)
    if pinned(method, tag):
        settings["stop"] = f"0.9 on {PATIENCE} sets of layouts"
    return settings


def record_name(method: str, seed: int, tag: str) -> str:
    return f"{method}{'-' + tag if tag else ''}-s{seed}"


def summary(args: argparse.Namespace, method: str, seed: int, tag: str) -> dict[str, Any] | None:
    """The run's evaluations and result: from its run directory under ``--work``, else from its
    record (with ``carried``, where it came from), else ``None``. Reads only: ``report`` keeps the
    complete local runs as records."""
    path = run_dir(args.work, method, seed, tag)
    evals = evaluations(path)
    if not evals:
        carried = RunRecords("peers").load(record_name(method, seed, tag), run_settings(args, method, seed, tag))
        return None if carried is None else {**carried.summary, "carried": carried}
    test, ordinary, pin = held_out(path), [e for e in evals if not e.get("confirms")], pinned(method, tag)
    held = held_at(evals, 0.9) if pin else None
    return {"seed": seed, "reach_90": held if pin else first_reaching(ordinary, 0.9),
            "best": max(e["success_rate"] for e in ordinary), "final": ordinary[-1]["success_rate"],
            "last_x": int(evals[-1]["x"]), "held_out": None if test is None else test["success_rate"],
            "curve": ([e["x"] for e in ordinary], [e["success_rate"] for e in ordinary]),
            "complete": test is not None and (evals[-1]["x"] >= budget(args, method) or held is not None)}


def held_at(evals: list[dict[str, Any]], threshold: float) -> int | None:
    """The steps at which a pinned run's policy reached ``threshold`` on PATIENCE sets of layouts,
    one after the other (its last evaluation and the confirmations before it), else None."""
    tail = evals[-PATIENCE:]
    if (len(tail) == PATIENCE and tail[-1].get("confirms", 0) == PATIENCE - 1
            and all(e["x"] == tail[-1]["x"] and e["success_rate"] >= threshold for e in tail)):
        return int(tail[-1]["x"])
    return None


def complete(args: argparse.Namespace, method: str, seed: int, tag: str = "") -> bool:
    found = summary(args, method, seed, tag)
    return found is not None and found["complete"]


def command(args: argparse.Namespace, method: str, seed: int, tag: str) -> list[str]:
    path = run_dir(args.work, method, seed, tag)
    demos = str(demo_file(args.work, args.demos, seed))
    if method in OURS:
        if (path / "checkpoints" / "latest.pt").exists():
            train = [sys.executable, "-m", "dac_ros.train_cli", "--resume", str(path), "--no-progress"]
        else:
            train = [sys.executable, "-m", "dac_ros.train_cli", "--task", TASK, *OURS[method], "--seed", str(seed),
                     "--demos", str(args.demos), "--steps", str(budget(args, method)), "--run-dir", str(path),
                     "--no-progress"]
        return [sys.executable, str(Path(__file__).resolve()), "--held-out-of", str(path),
                str(args.held_out_episodes), "--", *train]
    stop = ["--stop-at", "0.9", "--stop-patience", str(PATIENCE)] if tag.endswith(EACH_ROUND) else []
    return [str(IMITATION_PYTHON), str(HERE / "imitation" / "run_imitation.py"), "--task", TASK, "--algo", method,
            "--seed", str(seed), "--steps", str(args.adversarial_steps), "--demos", str(args.demos),
            "--subsampling", "1", "--eval-every", str(eval_every(args, method, tag)), "--eval-episodes", "50",
            "--checkpoint-every", str(args.adversarial_eval_every), "--demo-file", demos, "--tag", tag,
            "--held-out-episodes", str(args.held_out_episodes), "--runs", str(args.work),
            "--settings", str(settings_file(method, tag)), *stop]


def train_then_test(path: Path, train: list[str], episodes: int) -> int:
    """Run a project training command, then test its final policy on held-out layouts."""
    if subprocess.call(train) != 0:
        return 1
    from dac_ros.run_dir import Run, load_checkpoint
    from dac_ros.selection import load_agent, score
    from dac_ros.tasks import HELD_OUT_SEED, make_env

    agent = load_agent(load_checkpoint(Run(path).latest))
    row = {"episodes": episodes, "seed": HELD_OUT_SEED, **score(agent, lambda: make_env(TASK), episodes, HELD_OUT_SEED)}
    (path / "held_out.json").write_text(json.dumps(row, indent=1) + "\n")
    print(f"held-out success {row['success_rate']:.2f} on {episodes} layouts", flush=True)
    return 0


def chosen_settings(args: argparse.Namespace, algo: str) -> str | None:
    """The settings that did better on the tuning seed: the higher mean success over its
    evaluations (None until both runs are complete)."""
    runs = {tag: summary(args, algo, TUNING_SEED, tag) for tag in SETTINGS}
    if not all(r is not None and r["complete"] for r in runs.values()):
        return None
    return max(SETTINGS, key=lambda tag: sum(runs[tag]["curve"][1]) / len(runs[tag]["curve"][1]))


#: The seeds the report covers, whichever seeds a command runs (so a one-seed command adds its runs
#: to the section instead of rewriting it with that seed alone).
SEEDS = (0, 1, 2, 3, 4)


def every_seed(args: argparse.Namespace) -> argparse.Namespace:
    """``args`` with the report's seeds, and any seed ``args`` asks for besides."""
    return argparse.Namespace(**{**vars(args), "seeds": sorted({*SEEDS, *args.seeds})})


def reached_on_every_seed(args: argparse.Namespace, algo: str, tag: str) -> bool:
    runs = [summary(args, algo, s, tag) for s in args.seeds]
    return all(r is not None and r["complete"] and r["reach_90"] is not None for r in runs)


def planned(args: argparse.Namespace) -> list[tuple[str, int, str]]:
    """Every run of the benchmark as (method, seed, settings tag); later seeds of the library's
    methods appear once the tuning seed has chosen their settings, and their each-round runs once
    those reached 90 % on every seed."""
    runs = []
    for algo in ADVERSARIAL:   # the longest first
        runs += [(algo, TUNING_SEED, tag) for tag in SETTINGS]
        tag = chosen_settings(args, algo)
        runs += [(algo, s, tag or "?") for s in args.seeds if s != TUNING_SEED]
        if tag is not None and reached_on_every_seed(args, algo, tag):
            runs += [(algo, s, tag + EACH_ROUND) for s in args.seeds]
    return runs + [(m, s, "") for m in METHODS if m not in ADVERSARIAL for s in args.seeds]


def train_all(args: argparse.Namespace) -> None:
    """Every run not yet complete, ``--jobs`` at a time; planned again whenever one ends, since the
    library's later seeds wait on the tuning runs that choose their settings."""
    pool, started = RunPool(args.jobs), set()
    while True:
        todo = [r for r in planned(args) if r[0] in args.methods and r[2] != "?" and r not in started
                and not complete(args, *r)]
        waiting = [r for r in planned(args) if r[0] in args.methods and r[2] == "?"]
        if not todo and not pool.running and not waiting:
            return
        while todo and not pool.full:
            run = todo.pop(0)
            path = run_dir(args.work, *run)
            pool.start(path.name, command(args, *run), path.parent / f"{path.name}.log")
            started.add(run)
        if not pool.running:
            raise SystemExit(f"bench_peers: {len(waiting)} runs wait on tuning runs that did not complete")
        pool.wait()


# ------------------------------------------------------------------ the report
def first_reaching(evals: list[dict[str, Any]], threshold: float) -> int | None:
    return next((int(e["x"]) for e in evals if e["success_rate"] >= threshold), None)


def last_below(curve: tuple[list[int], list[float]], threshold: float) -> int:
    """The steps of the last evaluation below ``threshold`` before the first at or above it: the
    crossing lies after them (at most at the first evaluation at or above)."""
    xs, rates = curve
    first = next(i for i, rate in enumerate(rates) if rate >= threshold)
    return int(xs[first - 1]) if first else 0


def crossed_after(run: dict[str, Any], pinned_run: bool) -> int:
    """The steps of the evaluation before the one at which ``run`` counts as at 90 %: its last one below
    90 %, or for a pinned run its last one before the policy that held."""
    if pinned_run:
        return max([x for x in run["curve"][0] if x < run["reach_90"]], default=0)
    return last_below(run["curve"], 0.9)


def median_of(xs: list[int]) -> int:
    return sorted(xs)[len(xs) // 2]


def report(args: argparse.Namespace) -> None:
    from dac_ros.plotting import plot_seed_curves

    args = every_seed(args)
    groups: dict[str, list[dict[str, Any]]] = {}
    missing, carried, records, found, revisions = [], {}, RunRecords("peers"), {}, {}
    for method, seed, tag in planned(args):
        s = summary(args, method, seed, tag) if tag != "?" else None
        found[method, seed, tag] = s
        if s is not None and method in ADVERSARIAL:
            revisions[method, seed, tag] = run_revision(args, method, seed, tag, s)
        if s is None:
            missing.append(f"{label_of(method, '' if tag == '?' else tag)} seed {seed}")
        if s is not None:
            label = label_of(method, tag)
            if "carried" in s:
                carried[f"{label} seed {seed}"] = s.pop("carried")
            elif s["complete"]:   # this machine's run: kept for the machines that lack its directory
                records.save(record_name(method, seed, tag), run_settings(args, method, seed, tag), s)
            groups.setdefault(label, []).append(s)
    if not groups:
        raise SystemExit("bench_peers: no runs yet")
    fmt = lambda xs: ", ".join("-" if x is None else (f"{x:.2f}" if isinstance(x, float) else str(x)) for x in xs)  # noqa: E731
    rows, curves, medians, never = [], {}, {}, {}
    for label, runs in groups.items():
        runs.sort(key=lambda r: r["seed"])
        unit = "gradient steps" if label == "bc" else "env steps"
        reached = [r["reach_90"] for r in runs]
        rows.append([label, fmt([r["seed"] for r in runs]), f"{fmt(reached).replace('-', 'never')} ({unit})",
                     fmt([r["best"] for r in runs]), fmt([r["final"] for r in runs]), fmt([r["held_out"] for r in runs]),
                     fmt([r["last_x"] for r in runs]) + ("" if all(r["complete"] for r in runs) else " (not finished)")])
        if label != "bc":
            curves[label] = [r["curve"] for r in runs]
        if all(x is not None for x in reached):
            medians[label] = median_of(reached)
        elif all(x is None for x in reached):   # none there yet: each would get there after the steps it ran
            never[label] = min(r["last_x"] for r in runs)
    PLOT.parent.mkdir(exist_ok=True)
    plot_seed_curves(curves, PLOT, f"{TASK} from {args.demos} scripted demonstrations", "evaluation success rate",
                     hline=0.9, log_x_above=1000)
    ratios, is_pinned = [], {label_of(m, t): pinned(m, t) for m, _, t in found}
    for ours in (label_of(m, "") for m in OURS if m != "bc" and label_of(m, "") in medians):
        dac, name = medians[ours], "DAC's" if ours == "dac" else f"{ours}'s"
        for label, median in medians.items():
            if label.startswith(ADVERSARIAL) and is_pinned[label] == is_pinned[ours]:
                low, high = (median_of([crossed_after(r, is_pinned[side]) for r in groups[side]])
                             for side in (label, ours))
                ratios.append(f"{label}: {median / dac:.2f}x {name} env steps to 90 % (medians over seeds, "
                              f"{median} against {dac}); each crossed 90 % after its last evaluation below "
                              f"(medians {low} and {high}), so the ratio lies between {low / dac:.1f}x and "
                              f"{median / max(high, 1):.1f}x")
        for label, steps in never.items():
            if label.startswith(ADVERSARIAL) and ours == "dac":
                ratios.append(f"{label}: more than {steps / dac:.2f}x DAC's env steps to 90 % (never there in its "
                              f"{steps} env steps, against DAC's median {dac})")
    seeds = " ".join(map(str, args.seeds))
    agreement, dense_agreement = [], []   # each pinned run's evaluations against its coarser run's
    for (method, seed, tag), fine in found.items():
        coarse = coarse_of(method, seed, tag)
        if not pinned(method, tag) or fine is None or found.get(coarse) is None:
            continue
        same, shared = shared_agreement(fine, found[coarse])
        if method.endswith(DENSE):
            dense_agreement.append((same, shared))
            continue
        at = (f"both at revision {revisions[coarse]}" if revisions[coarse] == revisions[method, seed, tag] else
              f"the coarser run at revision {revisions[coarse]}, this one at {revisions[method, seed, tag]}")
        agreement.append(f"{same} of {shared} for seed {seed} ({at})")
    body = (
        f"Command: `python benchmarks/bench_peers.py --seeds {seeds} --demos {args.demos} --steps {args.steps} "
        f"--adversarial-steps {args.adversarial_steps} --report-only` (this section, from every run there is). "
        f"Runs: the same without `--report-only` (`--jobs` runs at a time, one process per run, resumable; "
        f"the library's runs in `.venv-imitation`, made by `bash benchmarks/imitation/setup.sh`). "
        f"{args.demos} scripted demonstrations (noise 0.1) per seed, the same file for every method; "
        f"`dac`: the paper's settings; `dac-catch-up`: the same with `--set agent.catch_up=true` (the updates "
        f"the 1000 random start steps earned run when they are done, so the actor starts after about 1000 env "
        f"steps, not 2000); "
        f"evaluations on 50 noise-free layouts (reset seeds 1,000,000 + i), the final policy then on "
        f"{args.held_out_episodes} held-out ones (3,000,000 + i). Settings of the library's methods: "
        f"`kuka` (benchmarks/imitation/kuka_<algo>.json) and `seals-hopper` (the library's tuned "
        f"`{LIBRARY_TUNED}`) compared on seed {TUNING_SEED}; the one with the higher mean success over its "
        f"evaluations ran the other seeds. Both are built with `allow_variable_horizon=True`, which "
        f"biases them: without absorbing states GAIL's reward is a survival bonus. "
        f"Pinned runs say where a run reached 90 % to within the time its policy takes to change, and not on "
        f"one lucky evaluation: they stop at the first policy at 90 % on {PATIENCE} disjoint sets of 50 layouts "
        f"(reset seeds 1,000,000 + 50k + i, the k-th), evaluated one after the other with no training between "
        f"(the rule `make demo` stops on); their steps to 90 % are that policy's, best and final are over the "
        f"first set's evaluations, and the held-out figure is the policy they stopped on. "
        f"`evaluated each round`: where a library method's chosen settings reached 90 % on every seed, the "
        f"same runs again, pinned, evaluated after every PPO round (the only times its policy changes; "
        f"`run_imitation.py --stop-at 0.9 --stop-patience {PATIENCE}`)"
        + ("; of the evaluations an each-round run shares with the coarser run of its seed (the same env "
           "steps), the success rates agree on " + ", ".join(agreement) if agreement else "")
        + f". `evaluated every {DENSE_EVERY} env steps`: the project's DAC runs again, pinned, evaluated every "
        f"{DENSE_EVERY} env steps up to 5000 and every 1000 after (each at the first episode end after it is "
        f"due; `--dense-eval-every {DENSE_EVERY} --stop-at-success 0.9 --stop-confirm --stop-patience {PATIENCE}`)"
        + (f"; their evaluations at the env steps the coarser runs evaluated at agree with those on "
           f"{sum(a[0] for a in dense_agreement)} of {sum(a[1] for a in dense_agreement)}" if dense_agreement else "")
        + ". The ratios set pinned runs against pinned runs and the others against the others.\n\n"
        + (carried_note(carried, "benchmarks/results/records/peers/") + "\n\n" if carried else "")
        + markdown_table(["method", "seeds", "steps to 90 %", "best", "final", "held-out (final policy)",
                          "steps run"], rows)
        + ("\n\n" + "; ".join(ratios) + "." if ratios else "")
        + ("\n\nNot run yet: " + ", ".join(missing) + "." if missing else "")
        + f"\n\n![success curves](plots/{PLOT.name})\n")
    headline = "; ".join(f"{label}: 90 % at {fmt([r['reach_90'] for r in runs]).replace('-', 'never')}, "
                         f"held-out {fmt([r['held_out'] for r in runs])}" for label, runs in groups.items())
    write_section("peers", "Kuka-Reach: DAC against BC, GAIL and AIRL on the same demonstrations", body,
                  {"groups": groups, "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}},
                  headline=headline)
    print(body)


def run_revision(args: argparse.Namespace, method: str, seed: int, tag: str, found: dict[str, Any]) -> str:
    """The revision a library run was made at: its record's, else its ``result.json``'s."""
    if "carried" in found:
        return found["carried"].revision
    result = run_dir(args.work, method, seed, tag) / "result.json"
    return json.loads(result.read_text()).get("revision", "unknown") if result.exists() else "unknown"


def shared_agreement(fine: dict[str, Any], coarse: dict[str, Any]) -> tuple[int, int]:
    """(agreeing, shared): of the env-step counts at which both a pinned run and its coarser run
    were evaluated, how many have the same success rate in both."""
    rates = dict(zip(*coarse["curve"]))
    shared = [(x, r) for x, r in zip(*fine["curve"]) if x in rates]
    return sum(r == rates[x] for x, r in shared), len(shared)


def status(args: argparse.Namespace) -> None:
    for method, seed, tag in planned(args):
        if tag == "?":
            print(f"{method} seed {seed}: waits on the tuning runs (seed {TUNING_SEED})")
            continue
        path, found = run_dir(args.work, method, seed, tag), summary(args, method, seed, tag)
        state = ("not started" if found is None else "complete" if found["complete"] else "partial")
        if found is not None and "carried" in found:
            state += f" (its record, revision {found['carried'].revision})"
        last = (f", at {found['last_x']:,} of {budget(args, method):,}, success {found['final']:.2f}"
                if found is not None else "")
        print(f"{path.name:<34} {state}{last}")


def main() -> int:
    if "--held-out-of" in sys.argv:   # a project run's process: train, then test its final policy
        i = sys.argv.index("--held-out-of")
        return train_then_test(Path(sys.argv[i + 1]), sys.argv[sys.argv.index("--") + 1:], int(sys.argv[i + 2]))
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--steps", type=int, default=10_000, help="DAC's env steps")
    parser.add_argument("--bc-steps", type=int, default=5_000, help="BC's gradient steps")
    parser.add_argument("--adversarial-steps", type=int, default=300_000, help="GAIL's and AIRL's env steps")
    parser.add_argument("--adversarial-eval-every", type=int, default=10_000)
    parser.add_argument("--held-out-episodes", type=int, default=100)
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS),
                        help="the methods whose runs to make (the report shows every run there is)")
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time (one core each)")
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_peers")
    parser.add_argument("--status", action="store_true")
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()
    if args.status:
        status(args)
        return 0
    if not args.report_only:
        if not IMITATION_PYTHON.exists():
            raise SystemExit(f"bench_peers: no {IMITATION_PYTHON}; run bash benchmarks/imitation/setup.sh first")
        for seed in args.seeds:
            export_demos(args.work, args.demos, seed)
        train_all(args)
    report(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
