"""Which method when: DAC against BC by task, demonstration source, count and subsampling.

    source tools/env.sh
    python benchmarks/bench_which_method.py [--jobs 1]     # every run not yet complete, then the report section
    python benchmarks/bench_which_method.py --status       # which runs are complete, which remain
    python benchmarks/bench_which_method.py --report-only  # the report section from the runs so far
    python benchmarks/bench_which_method.py --sources novice --counts 4 --subsampling 20   # one cell
    python benchmarks/bench_which_method.py --task KukaPushNext-v0 --sources novice      # 50 demos, 200k steps
    python benchmarks/bench_which_method.py --methods imitation-airl --sources novice --counts 20 --seeds 0

Each task has its plan (``PLANS``): Kuka-Reach every source, 1, 4 and 20 demonstrations and
10k env steps; Kuka-PushNext the synthetic operators' and the scripted expert's 50 demonstrations,
200k env steps and the settings its report section found (gamma 0.95, layer-normalised critics).

1. Demonstrations: ``--record`` episodes per source, recorded once into ``<work>/demos/<task>/<source>``
   (layouts ``dac_ros.tasks.demo_seed(0) + k``), through the real nodes:

   * ``novice``, ``practised``: the synthetic 6-DOF operator, with ``tools/demo.py``'s presets
     (the practised one moves faster, makes no detours and rarely pauses);
   * ``keyboard``, ``mouse`` (Kuka-Reach): ``bench_teleop_demos.py``'s scripted person at
     ``keyboard_teleop`` in a terminal and with ``web_teleop``'s page in headless Chromium;
   * ``scripted``: the task's scripted expert (action noise 0.1), made by ``dac_train`` itself,
     a different set per seed, as in ``bench_peers.py``.

   A count of ``N`` takes the first ``N`` successful episodes of the source.
2. Runs, one process each, ``--jobs`` at a time, resumable (the same command continues an
   interrupted one): ``dac_train`` for every source x count x subsampling x seed, DAC for
   ``--steps`` env steps and BC for ``--bc-steps`` gradient steps (with ``--methods imitation-airl
   imitation-gail imitation-bc``: the imitation library's methods instead, in ``.venv-imitation``,
   GAIL and AIRL for ``--adversarial-steps`` env steps, BC for ``--bc-steps`` gradient steps, on
   the steps of the same episodes the project's learners keep, written to a demonstration file,
   their final policy tested; ``bash benchmarks/imitation/setup.sh`` makes it), evaluated on 50 layouts as
   ``dac_train`` does (Kuka-Reach: every 1000 env steps, every 250 before 5000; Kuka-PushNext:
   every 10,000). DAC learns from teleoperated
   demonstrations with the settings the README gives for them (``Plan.teleop_flags``: on
   Kuka-Reach the teleop preset), from the scripted ones with the paper's.
3. The checkpoint a user would deploy, ``best.pt`` or ``latest.pt`` chosen on 50 validation
   layouts (``dac_ros.selection``, as ``make demo`` chooses), is then tested on 100 held-out
   layouts (reset seeds 3,000,000 + i), which chose nothing.

Writes a section per task (``which_method_kukareach``, ``which_method_kukapushnext``) of REPORT.md,
its ``results/<section>.json`` and a plot.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
from pathlib import Path
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tools"))
from report import git_revision, markdown_table, write_section  # noqa: E402
from bench_peers import evaluations, first_reaching  # noqa: E402
from run_pool import run_all  # noqa: E402
from run_records import RunRecords, carried_note  # noqa: E402

SOURCES = ("novice", "practised", "keyboard", "mouse", "scripted")


@dataclass(frozen=True)
class Plan:
    """A task's defaults: what to record and run, and its ``dac_train`` flags for every run."""

    sources: tuple[str, ...]
    counts: tuple[int, ...]
    record: int
    steps: int
    threshold: float = 0.9   # the success a run is timed to (the goal for the task)
    flags: tuple[str, ...] = ()
    #: DAC's flags for teleoperated demonstrations (from scripted ones: the paper's settings).
    teleop_flags: tuple[str, ...] = ("--preset", "teleop")


PLANS = {
    # DAC from teleoperated demonstrations: the teleop preset (dac_ros.core.config.PRESETS), measured in the
    # ``decay`` section.
    "KukaReach-v0": Plan(SOURCES, (1, 4, 20), record=20, steps=10_000),
    # The settings of the "DAC and variants on KukaPushNext-v0" section; from teleoperated demonstrations the
    # absorbing weight and idle threshold of the teleop preset, as measured there (its gradient penalty and
    # exploration noise were measured on Kuka-Reach only).
    "KukaPushNext-v0": Plan(("novice", "practised", "scripted"), (50,), record=50, steps=200_000, threshold=0.8,
                            flags=("--gamma", "0.95", "--critic-layer-norm", "--eval-every", "10000",
                                   "--dense-eval-until", "0"),
                            teleop_flags=("--absorbing-weight", "4", "--idle-action", "0.05")),
}
#: The project's methods, the table's two column groups and its verdict.
METHODS = ("dac", "bc")


class Library(NamedTuple):
    """One of the imitation library's methods (``benchmarks/imitation/run_imitation.py`` in ``.venv-imitation``)."""

    algo: str
    #: Its settings, a file of ``bench_peers.SETTINGS``: for GAIL and AIRL the ones ``bench_peers`` chose on its
    #: tuning seed; for BC the library's own tuned ones (it ships none for these tasks).
    settings: str
    #: Timed in gradient steps (BC: ``--bc-steps``, evaluated as often as the project's BC), not env steps
    #: (``--adversarial-steps``, evaluated every ``--adversarial-eval-every``).
    gradient_steps: bool = False


#: The imitation library's methods; they run only when ``--methods`` names them.
LIBRARY = {"imitation-airl": Library("airl", "kuka"), "imitation-gail": Library("gail", "seals-hopper"),
           "imitation-bc": Library("bc", "seals-hopper", gradient_steps=True)}
#: How often the project's BC is evaluated on Kuka-Reach (``dac_train``: every 250 gradient steps up to 5000),
#: the library's BC with it.
BC_EVAL_EVERY = 250
#: The seeds of every cell.
SEEDS = (0, 1, 2)
#: Subsampling strides of every plan: every step, and the paper's MuJoCo setting.
SUBSAMPLING = (1, 20)
#: What ``dac_train`` says when subsampling leaves no demonstration step (``expert_transitions``).
NOTHING_LEFT = "no demonstration step is left"
def plot_path(task: str) -> Path:
    return HERE / "plots" / f"which_method_{task.split('-')[0].lower()}.png"


def section(task: str) -> str:
    return f"which_method_{task.split('-')[0].lower()}"


# ------------------------------------------------------------------ demonstrations
def demos_dir(work: Path, task: str, source: str) -> Path:
    return work / "demos" / task / source


def record(work: Path, task: str, source: str, episodes: int) -> None:
    """``episodes`` demonstrations by ``source``, once (``done``, written when finished, holds the session's
    path relative to ``demos_dir``)."""
    out = demos_dir(work, task, source)
    if source == "scripted" or (out / "done").exists():
        return
    if out.exists():   # an interrupted recording: start it again
        import shutil

        shutil.rmtree(out)
    print(f"recording {episodes} {source} demonstrations into {out}", flush=True)
    if source in ("novice", "practised"):
        import demo

        (out / "logs").mkdir(parents=True)
        procs = demo.Processes(out / "logs")
        try:
            session = demo.record(procs, argparse.Namespace(task=task, seed=0, operator=source, demos=episodes), out)
        finally:
            procs.stop_all()
    else:
        import bench_teleop_demos

        person = argparse.Namespace(demos=episodes, reaction=0.25, key_speed=0.12, key_stop=0.015)
        session = Path(bench_teleop_demos.record(source, person, out.parent, 0)["session"])
    (out / "done").write_text(f"{Path(session).resolve().relative_to(out.resolve())}\n")


def demo_source(work: Path, task: str, source: str) -> str:
    """What ``dac_train --demo-source`` takes for ``source``: ``scripted``, or its recorded session."""
    if source == "scripted":
        return source
    out = demos_dir(work, task, source)
    return str(out / (out / "done").read_text().strip())


# ------------------------------------------------------------------ the runs
def cells(args: argparse.Namespace) -> list[tuple[str, int, int]]:
    """(source, count, subsampling), in the order they run."""
    return [(source, count, sub) for source in args.sources for count in args.counts for sub in args.subsampling]


def whole_plan(args: argparse.Namespace) -> argparse.Namespace:
    """``args`` with the task's whole plan of cells and seeds, and any cell or seed ``args`` asks for besides."""
    plan = PLANS[args.task]
    return argparse.Namespace(**{**vars(args), "sources": [s for s in SOURCES if s in {*plan.sources, *args.sources}],
                                 "counts": sorted({*plan.counts, *args.counts}),
                                 "subsampling": sorted({*SUBSAMPLING, *args.subsampling}),
                                 "seeds": sorted({*SEEDS, *args.seeds})})


def planned(args: argparse.Namespace) -> list[tuple[str, int, int, str, int]]:
    """Every run of ``--methods``: (source, count, subsampling, method, seed)."""
    return [(*cell, method, seed) for cell in cells(args) for seed in args.seeds for method in args.methods]


def run_dir(args: argparse.Namespace, source: str, count: int, sub: int, method: str, seed: int) -> Path:
    return args.work / args.task / f"{source}-{count}-sub{sub}" / f"{method}-s{seed}"


def run_name(run: tuple[str, int, int, str, int]) -> str:
    source, count, sub, method, seed = run
    return f"{source}-{count}-sub{sub}/{method}-s{seed}"


def run_flags(args: argparse.Namespace, run: tuple[str, int, int, str, int]) -> list[str]:
    """The ``dac_train`` flags a run adds to its cell's."""
    source, method = run[0], run[3]
    plan = PLANS[args.task]
    if method in LIBRARY:
        return []
    return [*plan.flags, *(plan.teleop_flags if method == "dac" and teleoperated(source) else ())]


def teleoperated(source: str) -> bool:
    """Whether a source's demonstrations come from people (DAC learns from them with the plan's teleop flags)."""
    return source != "scripted"


def run_settings(args: argparse.Namespace, run: tuple[str, int, int, str, int]) -> dict[str, Any]:
    """What defines a run's result: a record made with other settings is not this run."""
    source, count, sub, method, seed = run
    flags = run_flags(args, run)
    settings = {"task": args.task, "source": source, "count": count, "subsampling": sub, "method": method,
                "seed": seed, "budget": budget(args, method), "flags": flags, "recorded": args.record,
                "validation_episodes": args.validation_episodes, "held_out_episodes": args.held_out_episodes,
                **preset_settings(flags)}
    if method in LIBRARY:   # no checkpoint is chosen: its final policy is tested
        settings.pop("validation_episodes")
        settings.update(settings_tag=LIBRARY[method].settings, eval_every=library_eval_every(args, method),
                        demonstration_steps=LIBRARY_STEPS)
    return settings


def preset_settings(flags: list[str]) -> dict[str, Any]:
    """What ``--preset NAME`` among ``flags`` sets (``dac_ros.core.config.PRESETS``), as ``{"preset": ...}``:
    a preset's name alone would keep a record standing after the preset changed."""
    if "--preset" not in flags:
        return {}
    from dac_ros.core.config import PRESETS

    return {"preset": PRESETS[flags[flags.index("--preset") + 1]]}


def records(args: argparse.Namespace) -> RunRecords:
    return RunRecords(section(args.task))


def recorded(args: argparse.Namespace, run: tuple[str, int, int, str, int]):
    """The run's summary measured earlier (elsewhere), if there is one with its settings."""
    return records(args).load(run_name(run), run_settings(args, run))


def budget(args: argparse.Namespace, method: str) -> int:
    """A run's env steps (BC's: gradient steps)."""
    if method == "bc" or (method in LIBRARY and LIBRARY[method].gradient_steps):
        return args.bc_steps
    return args.adversarial_steps if method in LIBRARY else args.steps


def library_eval_every(args: argparse.Namespace, method: str) -> int:
    return BC_EVAL_EVERY if LIBRARY[method].gradient_steps else args.adversarial_eval_every


def deployed(path: Path) -> dict[str, Any] | None:
    """What a complete run deploys: its ``deployed.json``, or (the library's runs) its final policy's held-out
    test from ``result.json``."""
    out = path / "deployed.json"
    if out.exists():
        return json.loads(out.read_text())
    result = path / "result.json"
    if result.exists() and "held_out" in (r := json.loads(result.read_text())):
        return {"revision": r["revision"], "chosen": "final", "held_out": r["held_out"]}
    return None


def progress(args: argparse.Namespace, run: tuple[str, int, int, str, int]) -> tuple[list, dict | None, bool]:
    """A run's evaluations, its deployment record and whether it is complete, read once."""
    path = run_dir(args, *run)
    test = deployed(path)
    if test is not None and "nothing_to_learn" in test:
        return [], test, True
    evals = evaluations(path)
    return evals, test, bool(evals) and evals[-1]["x"] >= budget(args, run[3]) and test is not None


def complete(args: argparse.Namespace, run: tuple[str, int, int, str, int]) -> bool:
    return progress(args, run)[2]


#: What the library's runs get of the cell's episodes: the steps every learner of the project keeps by default.
LIBRARY_STEPS = "zero-action steps dropped"


def kept_steps(episode):
    """The steps of ``episode`` the project's learners keep from a demonstration by default: every step but the
    ordinary idle ones (a zero action: the operator's pauses; ``dac_ros.core.absorbing.drop_idle``), the step into
    a terminal state always. Each kept ``(s, a, s')`` is a valid transition on its own."""
    from dac_ros.core.absorbing import drop_idle, wrap_episode
    from dac_ros.core.episodes import Episode

    kept = drop_idle(wrap_episode(episode, absorbing=False))
    return Episode(kept.observations[:, :-1], kept.actions, kept.next_observations[:, :-1], episode.terminated,
                   episode.truncated, metadata=episode.metadata)


def library_demos(args: argparse.Namespace, source: str, count: int, seed: int) -> Path:
    """The cell's demonstrations as a demonstration file the library's runs read, written once: the episodes
    ``dac_train --demo-source ... --demos count --seed seed`` loads (scripted: a set per seed), each with the
    steps the project's learners keep of it (:func:`kept_steps`), so that both learn from the same steps."""
    out = demos_dir(args.work, args.task, source) / f"{count}{f'-s{seed}' if source == 'scripted' else ''}-kept.npz"
    if not out.exists():
        from dac_ros.demo_files import write_npz_demonstrations
        from dac_ros.tasks import load_demonstrations

        out.parent.mkdir(parents=True, exist_ok=True)
        noise = 0.1 if source == "scripted" else None
        episodes = load_demonstrations(args.task, demo_source(args.work, args.task, source), count, noise, seed)
        write_npz_demonstrations(out, [kept_steps(e) for e in episodes])
    return out


def library_command(args: argparse.Namespace, run: tuple[str, int, int, str, int]) -> list[str]:
    """``run_imitation.py`` for a library method's run, on its cell's demonstration file (through ``train``: a
    cell whose subsampling leaves no step is recorded as such, as the project's runs are)."""
    import bench_peers

    source, count, sub, method, seed = run
    path = run_dir(args, *run)
    library, every = LIBRARY[method], library_eval_every(args, method)
    demos = library_demos(args, source, count, seed)
    return [sys.executable, str(Path(__file__).resolve()), "--train", str(path), "--",
            str(bench_peers.IMITATION_PYTHON), str(HERE / "imitation" / "run_imitation.py"), "--task", args.task,
            "--algo", library.algo, "--seed", str(seed), "--steps", str(budget(args, method)), "--demos", str(count),
            "--subsampling", str(sub), "--eval-every", str(every), "--eval-episodes", "50",
            "--checkpoint-every", str(every), "--demo-file", str(demos), "--tag", library.settings,
            "--held-out-episodes", str(args.held_out_episodes), "--run-dir", str(path),
            "--settings", str(bench_peers.SETTINGS[library.settings](library.algo))]


def command(args: argparse.Namespace, run: tuple[str, int, int, str, int]) -> list[str]:
    source, count, sub, method, seed = run
    path = run_dir(args, *run)
    if method in LIBRARY:
        return library_command(args, run)
    if (path / "checkpoints" / "latest.pt").exists():
        train = [sys.executable, "-m", "dac_ros.train_cli", "--resume", str(path), "--no-progress"]
    else:
        train = [sys.executable, "-m", "dac_ros.train_cli", "--task", args.task, "--algo", method, "--seed",
                 str(seed), "--demo-source", demo_source(args.work, args.task, source), "--demos", str(count),
                 "--subsampling", str(sub), "--steps", str(budget(args, method)), "--run-dir", str(path),
                 "--no-progress", *run_flags(args, run)]
    return [sys.executable, str(Path(__file__).resolve()), "--deploy", args.task, str(path),
            str(args.validation_episodes), str(args.held_out_episodes), "--", *train]


def train(path: Path, command: list[str]) -> int | None:
    """Run a training command (``dac_train`` or the library's runner), its error lines passed on as they come.
    A run refused because its demonstrations leave nothing to learn from is recorded as such (``deployed.json``,
    all the run leaves). Returns the exit status of a run that failed or was refused, None once it trained."""
    refused = []
    with subprocess.Popen(command, stderr=subprocess.PIPE, text=True) as trained:   # its lines reach the log as they come
        for line in trained.stderr:
            sys.stderr.write(line)
            sys.stderr.flush()
            if NOTHING_LEFT in line:
                refused.append(line.strip())
    if trained.returncode == 0:
        return None
    if refused:
        path.mkdir(parents=True, exist_ok=True)
        (path / "deployed.json").write_text(json.dumps({"nothing_to_learn": refused[-1]}, indent=1) + "\n")
    return 0 if refused else 1


def train_then_deploy(task: str, path: Path, command: list[str], validation: int, held_out: int) -> int:
    """Run a training command; choose the checkpoint to deploy on validation layouts; test it on held-out ones.
    A run refused because its demonstrations leave nothing to learn from is recorded as such."""
    revision = git_revision()   # the code the run trains with
    if (status := train(path, command)) is not None:
        return status
    from dac_ros.run_dir import Run
    from dac_ros.selection import choose_checkpoint, score
    from dac_ros.tasks import HELD_OUT_SEED, make_env

    chosen, candidates = choose_checkpoint(Run(path), lambda: make_env(task), validation)
    test = score(chosen.agent, lambda: make_env(task), held_out, HELD_OUT_SEED)
    row = {"revision": revision, "chosen": chosen.name, "steps": chosen.steps, "held_out": test, "held_out_episodes": held_out,
           "validation": {c.name: c.validation["success_rate"] for c in candidates}}
    (path / "deployed.json").write_text(json.dumps(row, indent=1) + "\n")
    print(f"deployed {chosen.line()}; held-out success {test['success_rate']:.2f} on {held_out} layouts", flush=True)
    return 0


def train_all(args: argparse.Namespace) -> None:
    runs = [run for run in planned(args) if not complete(args, run) and recorded(args, run) is None]
    if any(run[3] in LIBRARY for run in runs):
        import bench_peers

        if not bench_peers.IMITATION_PYTHON.exists():
            raise SystemExit("bench_which_method: the library's methods need .venv-imitation "
                             "(bash benchmarks/imitation/setup.sh)")
    run_all([(str(run_dir(args, *run).relative_to(args.work)), command(args, run),
              run_dir(args, *run).with_suffix(".log")) for run in runs], args.jobs)


# ------------------------------------------------------------------ the report
def summary(args: argparse.Namespace, run: tuple[str, int, int, str, int], carried: dict) -> dict[str, Any] | None:
    """A complete run's summary: measured here (and recorded), or carried from its record (noted in ``carried``)."""
    evals, test, done = progress(args, run)
    if not done:
        earlier = recorded(args, run)
        if earlier is not None:
            carried[run_name(run)] = earlier
            return earlier.summary
        return None
    s = measured(args, run, evals, test)
    records(args).save(run_name(run), run_settings(args, run), s, test.get("revision"))
    return s


def measured(args: argparse.Namespace, run: tuple[str, int, int, str, int], evals: list,
             test: dict[str, Any]) -> dict[str, Any]:
    if "nothing_to_learn" in test:   # no policy at all: a user gets nothing from these demonstrations
        return {"seed": run[4], "reach_90": None, "best": 0.0, "final": 0.0, "held_out": 0.0, "chosen": None,
                "nothing_to_learn": test["nothing_to_learn"], "curve": [[], []]}
    return {"seed": run[4], "reach_90": first_reaching(evals, PLANS[args.task].threshold),
            "best": max(e["success_rate"] for e in evals), "final": evals[-1]["success_rate"],
            "held_out": test["held_out"]["success_rate"], "chosen": test["chosen"],
            "curve": [[e["x"] for e in evals], [e["success_rate"] for e in evals]]}


def verdict(dac: list[float], bc: list[float]) -> str:
    """Which method a user should take, from the held-out success of the deployed checkpoints."""
    if not dac or not bc:
        return "-"
    d, b = float(np.median(dac)), float(np.median(bc))
    if abs(d - b) < 0.05:
        return "either"
    return "DAC" if d > b else "BC"


def successful_recorded(args: argparse.Namespace, source: str) -> int | None:
    """How many successful episodes the source's recording holds: counted in the recording here (and
    recorded), or read from its record where the cells were run elsewhere (``None``: scripted, or no
    recording of it anywhere)."""
    if source == "scripted":
        return None
    name, settings = f"recording-{source}", {"task": args.task, "source": source, "recorded": args.record}
    if not (demos_dir(args.work, args.task, source) / "done").exists():
        earlier = records(args).load(name, settings)
        return None if earlier is None else earlier.summary["successful"]
    from dac_ros.tasks import load_demonstrations

    successful = len(load_demonstrations(args.task, demo_source(args.work, args.task, source)))
    records(args).save(name, settings, {"successful": successful})
    return successful


class Cell(NamedTuple):
    """One row of the table: its demonstrations, each method's run summaries and the verdict."""

    source: str
    count: int
    subsampling: int
    dac: list[dict[str, Any]]
    bc: list[dict[str, Any]]
    verdict: str


def which_method_when(grid: list[Cell], pct: str) -> str:
    """The "which method when" paragraph, drawn from the cells: where each method wins, how subsampling and the
    count move each one's held-out success, and what DAC costs in env steps."""
    def held(method: str, keep) -> str:
        xs = [r["held_out"] for cell in grid if keep(cell) for r in getattr(cell, method)]
        return f"{np.median(xs):.2f}" if xs else "-"

    def label(c: Cell) -> str:
        return f"{c.source} {c.count}{'' if c.subsampling == 1 else f' every {c.subsampling}th step'}"

    def named(v: str) -> str:
        found = [label(c) for c in grid if c.verdict == v]
        return "; ".join(found) if found else "none"

    counts = sorted({c.count for c in grid})
    subs = sorted({c.subsampling for c in grid})
    steps = [r["reach_90"] for c in grid for r in c.dac if r.get("reach_90") is not None]
    never = sum(r.get("reach_90") is None for c in grid for r in c.dac)
    drops = [r["best"] - r["final"] for c in grid for r in c.bc if "nothing_to_learn" not in r]
    drop = float(np.median(drops)) if drops else 0.0
    close = [c for c in grid if c.verdict == "either"]
    lowest = "; ".join(f"{label(c)} {min(r['held_out'] for r in c.bc):.2f} against "
                       f"{min(r['held_out'] for r in c.dac):.2f}" for c in close)
    lines = [
        f"**Which method when.** BC is ahead in: {named('BC')}. Within 5 points: {named('either')}"
        + (f". There BC does as well at the median and needs no env step; its lowest seed against DAC's: {lowest}. "
           if close else ". ")
        + "Median held-out success of the deployed checkpoints, BC against DAC: "
        + "; ".join(f"{n} demonstration{'' if n == 1 else 's'} {held('bc', lambda c, n=n: c.count == n)} against "
                    f"{held('dac', lambda c, n=n: c.count == n)}" for n in counts) + "; "
        + "; ".join(f"{'every step' if k == 1 else f'every {k}th step'} "
                    f"{held('bc', lambda c, k=k: c.subsampling == k)} against "
                    f"{held('dac', lambda c, k=k: c.subsampling == k)}" for k in subs) + ". ",
        (f"What DAC costs: a median {np.median(steps):.0f} env steps to {pct} (range {min(steps)}-{max(steps)}) on "
         "the robot or its simulator" + (f", and {never} of its runs did not get there within their budget"
                                         if never else "")
         + "; BC needs no env step, and its gradient steps take seconds. " if steps else ""),
        "".join(holding([r for c in grid if teleoperated(c.source) == people for r in c.dac], pct, label)
                for people, label in ((True, "from teleoperated demonstrations"),
                                      (False, "from scripted demonstrations"))),
        (f"BC's best evaluation during training is a median {drop:.2f} above its last"
         + (": it falls as it trains on" if drop >= 0.05 else "")
         + "; the checkpoint deployed is whichever of the best and the latest does better on the validation "
         "layouts." if drops else ""),
    ]
    return "".join(lines)


#: A run holds when its last evaluation is within this much of its best (the late-decay goal: 5 points).
HOLD_MARGIN = 0.05


def after_reaching(run: dict[str, Any]) -> list[float]:
    """A run's evaluations from its first one at the threshold on (none: it never got there)."""
    xs, ys = run["curve"]
    return [] if run.get("reach_90") is None else [y for x, y in zip(xs, ys) if x >= run["reach_90"]]


def holding(runs: list[dict[str, Any]], pct: str, which: str = "") -> str:
    """Whether the runs that got to the threshold stay there: their last evaluation against their best, and the
    lowest evaluation after the first at the threshold. ``which``: the runs' kind, as the sentence names it."""
    reached = [(r, after) for r in runs if (after := after_reaching(r))]
    if not reached:
        return ""
    held = sum(r["final"] >= r["best"] - HOLD_MARGIN for r, _ in reached)
    lowest = [min(after) for _, after in reached]
    if len(reached) == 1:
        margin = f"{HOLD_MARGIN * 100:.0f} points"
        return (f"DAC's one run at {pct}{f' {which}' if which else ''} ends "
                f"{f'within {margin} of' if held else f'more than {margin} below'} its best evaluation; after "
                f"its first evaluation at {pct}, its lowest is {lowest[0]:.2f}. ")
    return (f"Of DAC's {len(reached)} runs at {pct}{f' {which}' if which else ''}, {held} end within "
            f"{HOLD_MARGIN * 100:.0f} points of their best "
            f"evaluation; after their first evaluation at {pct}, their lowest is a median {np.median(lowest):.2f} "
            f"(the lowest of all {min(lowest):.2f}). ")


def against_dac(runs: list[dict[str, Any]], dac: list[dict[str, Any]]) -> str:
    """A library method's env steps to the threshold against DAC's in the same cell (medians over seeds; a seed
    that never got there counts as later than any that did, and a median that never got there gives a bound)."""
    def median(rs):
        return float(np.median([np.inf if r.get("reach_90") is None else r["reach_90"] for r in rs])) if rs else None

    theirs, ours = median(runs), median(dac)
    if not ours or ours == np.inf or theirs is None:
        return "-"
    if theirs == np.inf:
        return f"> {min(r['curve'][0][-1] for r in runs if r['curve'][0]) / ours:.1f}x"
    return f"{theirs / ours:.1f}x"


def seed_figures(runs: list[dict[str, Any]], key: str) -> str:
    """A table cell: one figure per seed (``never`` for a threshold not reached); ``none left`` where subsampling
    left no demonstration step to learn from; ``-`` without runs."""
    def figure(r: dict[str, Any]) -> str:
        x = r[key]
        return "none left" if "nothing_to_learn" in r else "never" if x is None else (
            f"{x:.2f}" if isinstance(x, float) else str(x))

    return ", ".join(figure(r) for r in runs) or "-"


def library_table(args: argparse.Namespace, results: dict[str, dict[str, list]], carried: dict,
                  usable: dict[str, int | None], pct: str) -> str:
    """The library's methods on the cells they ran on, beside the project's figures of the same cell."""
    rows = []
    for source, count, sub in cells(args):
        key = f"{source}-{count}-sub{sub}"
        for method in LIBRARY:
            runs = [r for seed in args.seeds if (r := summary(args, (source, count, sub, method, seed), carried))]
            if not runs:
                continue
            results.setdefault(key, {})[method] = runs
            dac, bc = results.get(key, {}).get("dac", []), results.get(key, {}).get("bc", [])
            have = usable.get(source)
            rows.append([source, str(count) if have is None or have >= count else f"{have} ({count} asked)", str(sub),
                         method, ", ".join(str(r["seed"]) for r in runs),
                         *(seed_figures(runs, k) for k in ("reach_90", "best", "final", "held_out")),
                         seed_figures(dac, "held_out"), seed_figures(bc, "held_out"),
                         "-" if LIBRARY[method].gradient_steps else against_dac(runs, dac)])
    if not rows:
        return ""
    settings = "; ".join(f"{m}: {lib.algo} with the `{lib.settings}` settings" for m, lib in LIBRARY.items())
    return ("The imitation library's methods (1.0.1; GAIL and AIRL with PPO generators and "
            "`allow_variable_horizon=True`; in `.venv-imitation`; " + settings + ": for GAIL and AIRL the settings "
            "the peers section chose on its tuning seed, for BC the library's own tuned ones for its Hopper task) on "
            "the cells they have run on (`--methods " + " ".join(LIBRARY) + "`), from the same episodes, written to a "
            "demonstration file without the zero-action steps every learner of the project drops by default (DAC's "
            "teleop preset drops more: the steps with no action component above 0.05): GAIL and AIRL "
            f"{args.adversarial_steps} env steps, evaluated every {args.adversarial_eval_every} env steps on the same "
            "50 layouts (so their first evaluation at the threshold lies up to that many env steps after the "
            f"crossing); BC {args.bc_steps} gradient steps, evaluated every {BC_EVAL_EVERY} as the project's BC is; "
            "their final policy tested on the held-out layouts (no checkpoint is chosen). *steps to " + pct + "*: env steps, "
            "BC's gradient steps. *DAC held-out*, *BC held-out*: the project's deployed checkpoints in the same cell "
            "(the table above). *against DAC*: their median env steps to " + pct + " over DAC's in the same cell.\n\n"
            + markdown_table(["source", "demos", "subsampling", "method", "seeds", f"steps to {pct}", "best",
                              "final", "held-out (final policy)", "DAC held-out", "BC held-out", "against DAC"], rows) + "\n\n")


def report(args: argparse.Namespace) -> None:
    from dac_ros.plotting import plot_seed_curves

    rows, results, missing, curves, carried, grid = [], {}, [], {}, {}, []
    args = whole_plan(args)   # the section covers every cell and seed, whichever this command trained
    usable = {source: successful_recorded(args, source) for source in args.sources}
    for cell in cells(args):
        source, count, sub = cell
        per_method, absent = {}, []
        for method in METHODS:
            runs = [summary(args, (*cell, method, seed), carried) for seed in args.seeds]
            gone = [str(seed) for seed, r in zip(args.seeds, runs) if r is None]
            if gone:
                absent.append(f"{method} seed{'s' if len(gone) > 1 else ''} {', '.join(gone)}")
            per_method[method] = [r for r in runs if r is not None]
        if not any(per_method.values()):
            missing.append(f"{source}-{count}-sub{sub}")
            continue
        if absent:
            missing.append(f"{source}-{count}-sub{sub} ({'; '.join(absent)})")
        results[f"{source}-{count}-sub{sub}"] = per_method
        dac, bc = per_method["dac"], per_method["bc"]
        have = usable.get(source)
        demos = str(count) if have is None or have >= count else f"{have} ({count} asked)"
        rows.append([source, demos, str(sub),
                     *(seed_figures(runs, key) for runs in (dac, bc)
                       for key in ("reach_90", "best", "final", "held_out")),
                     verdict([r["held_out"] for r in dac], [r["held_out"] for r in bc])])
        grid.append(Cell(source, count, sub, dac, bc, rows[-1][-1]))
        if dac and sub == 1 and count == max(args.counts):
            curves[f"DAC, {count} {source}"] = [r["curve"] for r in dac]
    if not rows:
        raise SystemExit("bench_which_method: no complete runs yet")
    if curves:
        plot_path(args.task).parent.mkdir(exist_ok=True)
        plot_seed_curves(curves, plot_path(args.task), f"{args.task}: DAC by demonstration source (subsampling 1)",
                         "evaluation success rate", hline=PLANS[args.task].threshold)
    flags = " ".join(PLANS[args.task].teleop_flags)
    tally = {v: sum(r[-1] == v for r in rows) for v in ("DAC", "BC", "either")}
    pct = f"{PLANS[args.task].threshold:.0%}".replace("%", " %")
    task_flags = (f"Every run of this task with `{' '.join(PLANS[args.task].flags)}`. "
                  if PLANS[args.task].flags else "")
    library = library_table(args, results, carried, usable, pct)   # before the carried note: it adds to it
    body = (
        f"Command: `python benchmarks/bench_which_method.py --task {args.task} --seeds "
        f"{' '.join(map(str, args.seeds))} --steps {args.steps} --bc-steps {args.bc_steps} --report-only` (this "
        f"section, from every run there is). Runs: `python benchmarks/bench_which_method.py --task {args.task} "
        f"--sources S --counts C --subsampling K --seeds {' '.join(map(str, args.seeds))} --steps {args.steps} "
        f"--bc-steps {args.bc_steps}` for the cells (one process per run, resumable; without `--sources` and "
        f"`--counts`: the task's whole plan). {task_flags}Demonstrations: {args.record} recorded per teleoperated source through the real "
        "nodes "
        "(novice and practised: the synthetic 6-DOF operator's presets; keyboard and mouse: a scripted person at "
        "`keyboard_teleop` and at `web_teleop`'s page), the first N successful ones taken; scripted: the scripted "
        "expert (noise 0.1), a set per seed. The teleoperated sources are recorded in realtime where the cells "
        "run, so two machines' recordings of one source are alike, not identical (the operator is seeded, its "
        f"timing is not). DAC from teleoperated demonstrations with `{flags}`, from scripted "
        f"ones with the paper's settings; {args.steps} env steps. BC: {args.bc_steps} gradient steps. Subsampling "
        "k keeps every k-th demonstration step (random offset per episode; absorbing transitions always). Steps to "
        f"{pct}: the first evaluation on 50 layouts at or above {PLANS[args.task].threshold} (DAC: env steps; BC: "
        "gradient steps). "
        f"Held-out: the checkpoint a user would deploy (best or latest, chosen on {args.validation_episodes} "
        f"validation layouts) on {args.held_out_episodes} held-out layouts. Verdict: the method with the higher "
        "median held-out success, `either` within 5 points; `none left`: subsampling kept no demonstration step "
        "(episodes shorter than the stride lose every step but the absorbing one, which BC does not use), so "
        "there is no policy, counted as 0 held-out success.\n\n"
        "Best and final: the highest and the last evaluation on 50 layouts during training. A source whose "
        "recording holds fewer successful episodes than a count asks for gives the cell all it has (its demos "
        "column says how many). "
        f"Of the {len(rows)} cells with runs, DAC is ahead in {tally['DAC']}, BC in {tally['BC']}, and the two are "
        f"within 5 points in {tally['either']}."
        + (" " + carried_note(carried, f"benchmarks/results/records/{section(args.task)}/") if carried else "")
        + "\n\n"
        + markdown_table(["source", "demos", "subsampling", f"DAC env steps to {pct}", "DAC best", "DAC final",
                          "DAC held-out", f"BC gradient steps to {pct}", "BC best", "BC final", "BC held-out",
                          "verdict"], rows)
        + "\n\n" + library + which_method_when(grid, pct)
        + ("\n\nNot run yet (cells, or their runs): " + ", ".join(missing) + "." if missing else "")
        + (f"\n\n![DAC success curves](plots/{plot_path(args.task).name})\n" if curves else "\n"))
    headline = (f"{len(rows)} cells: DAC ahead in {tally['DAC']}, BC in {tally['BC']}, within 5 points in "
                f"{tally['either']}")
    settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
    write_section(section(args.task), f"{args.task}: DAC or BC, by demonstration source, count and subsampling",
                  body, {"results": results, "args": settings}, headline=headline)
    print(body)


def status(args: argparse.Namespace) -> None:
    for run in planned(args):
        path = run_dir(args, *run)
        evals, _, done = progress(args, run)
        earlier = None if done else recorded(args, run)
        state = ("complete" if done else f"recorded (revision {earlier.revision}, {earlier.measured})" if earlier
                 else "partial" if evals else "not started")
        last = f", at {evals[-1]['x']:,} of {budget(args, run[3]):,}, success {evals[-1]['success_rate']:.2f}" \
            if evals else ""
        print(f"{str(path.relative_to(args.work)):<48} {state}{last}")


def main() -> int:
    if sys.argv[1:2] == ["--train"]:   # a library run's process: train (its final policy is tested by the runner)
        return train(Path(sys.argv[2]), sys.argv[sys.argv.index("--") + 1:]) or 0
    if "--deploy" in sys.argv:   # one run's process: train, then choose and test the deployed checkpoint
        i = sys.argv.index("--deploy")
        return train_then_deploy(sys.argv[i + 1], Path(sys.argv[i + 2]), sys.argv[sys.argv.index("--") + 1:],
                                 int(sys.argv[i + 3]), int(sys.argv[i + 4]))
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", choices=sorted(PLANS), default="KukaReach-v0")
    parser.add_argument("--sources", nargs="+", choices=SOURCES, help="default: the task's plan")
    parser.add_argument("--counts", type=int, nargs="+", help="demonstrations per run; default: the task's plan")
    parser.add_argument("--subsampling", type=int, nargs="+", default=list(SUBSAMPLING))
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--steps", type=int, help="DAC's env steps; default: the task's plan")
    parser.add_argument("--bc-steps", type=int, default=5_000, help="BC's gradient steps")
    parser.add_argument("--methods", nargs="+", choices=[*METHODS, *LIBRARY], default=list(METHODS),
                        help="the methods to run (the report covers every run there is)")
    parser.add_argument("--adversarial-steps", type=int, default=300_000, help="the library methods' env steps")
    parser.add_argument("--adversarial-eval-every", type=int, default=10_000)
    parser.add_argument("--record", type=int, help="demonstrations recorded per teleoperated source; default: the "
                                                   "task's plan")
    parser.add_argument("--validation-episodes", type=int, default=50)
    parser.add_argument("--held-out-episodes", type=int, default=100)
    parser.add_argument("--jobs", type=int, default=1, help="runs at a time (one core each)")
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_which_method")
    parser.add_argument("--status", action="store_true")
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()
    plan = PLANS[args.task]
    args.sources = args.sources or list(plan.sources)
    args.counts = args.counts or list(plan.counts)
    args.steps = args.steps or plan.steps
    args.record = args.record or plan.record
    if args.task != "KukaReach-v0" and {"keyboard", "mouse"} & set(args.sources):
        parser.error("the keyboard and mouse person solves Kuka-Reach only")
    if max(args.counts) > args.record and set(args.sources) - {"scripted"}:
        parser.error(f"--counts up to {max(args.counts)} needs --record at least that")
    if args.status:
        status(args)
        return 0
    if not args.report_only:
        os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        for source in args.sources:
            record(args.work, args.task, source, args.record)
        train_all(args)
    report(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
