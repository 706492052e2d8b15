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

What the section needs of a run (its summary), of a diagnosis run (its failure profile) and of
the recording (its statistics) is kept in ``benchmarks/results/records/decay/``; the section is
written from the run directories there are here and from those records for the rest, so it
can be re-written on a machine that has none of the runs.

Recordings differ: the operator is seeded, its timing in realtime is not, so two machines' (or
two days') recordings of the same 20 episodes are alike, not identical. Every run is tied to its
recording (``recording_id``, a hash of the demonstrations; the first recording's runs, made
before that, are ``MAIN_RECORDING``'s), and the tables describe the recording with the most
runs; the variants run on another recording as well are compared across recordings in the
section's last table.

Writes the section ``decay`` of REPORT.md, ``results/decay.json`` and two plots.
"""
from __future__ import annotations

import argparse
import functools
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
from run_records import Carried, RunRecords, carried_note  # noqa: E402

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
#: Behavioural-cloning steps of the actor before the first env step (``agent.bc_pretrain_steps``).
BC_START = 2000
#: make demo's settings for teleoperated demonstrations, the base of the later variants.
TELEOP = ["--absorbing-weight", "4", "--idle-action", str(HESITATION)]
#: The teleop preset's settings (``--preset teleop``) before catch_up joined it, spelled out as flags.
PRESET_FLAGS = [*TELEOP, "--gradient-penalty", "1", "--set", "agent.td3.exploration_noise=0.2"]
#: Variant name -> (dac_train flags, what it is).
VARIANTS = {
    "paper": ([], "the paper's settings"),
    "absorbing-weight-4": (["--absorbing-weight", "4"], "the demonstrations' absorbing transitions weighted 4"),
    f"absorbing-weight-4-idle-{HESITATION}": (TELEOP,
                                              f"weighted 4, and steps with no action component above {HESITATION} "
                                              "dropped as idle (hesitations)"),
    f"absorbing-weight-4-idle-{HESITATION}-gp-1": ([*TELEOP, "--gradient-penalty", "1"],
                                                   "as the last, and the discriminator's gradient penalty 1 "
                                                   "instead of the paper's 10 (a sharper reward)"),
    **{f"absorbing-weight-4-idle-{slow}": (["--absorbing-weight", "4", "--idle-action", str(slow)],
                                           f"weighted 4, and every step with no action component above {slow} "
                                           "dropped (the operator's slow final approach too)")
       for slow in SLOW_APPROACH},
    f"absorbing-weight-4-idle-{HESITATION}-utd-2": ([*TELEOP, "--schedule", "step", "--updates-per-step", "2"],
                                                  f"weighted 4, idle {HESITATION}, and two discriminator and two TD3 "
                                                  "steps per env step (not one per step, after each episode)"),
    **{f"absorbing-weight-4-idle-{HESITATION}-noise-{noise}": ([*TELEOP, "--set",
                                                               f"agent.td3.exploration_noise={noise}"],
                                                              f"weighted 4, idle {HESITATION}, and exploration noise "
                                                              f"{noise} (TD3: 0.1), to leave the stalls sooner")
       for noise in (0.2, 0.3)},
    f"absorbing-weight-4-idle-{HESITATION}-norm-obs": ([*TELEOP, "--normalize-obs"],
                                                     f"weighted 4, idle {HESITATION}, and observations standardised "
                                                     "with the demonstrations' statistics (Orsini et al. 2021)"),
    f"absorbing-weight-4-idle-{HESITATION}-start-500": ([*TELEOP, *QUICK_START],
                                                      f"weighted 4, idle {HESITATION}, and {QUICK_START_NOTE}"),
    f"absorbing-weight-4-idle-{HESITATION}-gp-1-start-500": ([*TELEOP, "--gradient-penalty", "1", *QUICK_START],
                                                           f"weighted 4, idle {HESITATION}, gradient penalty 1, and {QUICK_START_NOTE}"),
    f"absorbing-weight-4-idle-{HESITATION}-states": ([*TELEOP, "--set", "agent.discriminator.inputs=states"],
                                                   f"weighted 4, idle {HESITATION}, and the state-only discriminator "
                                                   "D(s, s'): a downward command at the floor moves nothing and "
                                                   "scores as standing still"),
    f"absorbing-weight-4-idle-{HESITATION}-gp-1-noise-0.2": (PRESET_FLAGS,
                                                            f"weighted 4, idle {HESITATION}, gradient penalty 1 and "
                                                            "exploration noise 0.2: the two fastest changes together (the preset until catch_up joined it)"),
    f"absorbing-weight-4-idle-{HESITATION}-gp-1-noise-0.2-catch-up": ([*PRESET_FLAGS, "--set", "agent.catch_up=true"],
                                                                     "as the gp-1-noise-0.2 row (weighted 4, idle 0.05, "
                                                                     "gradient penalty 1, noise 0.2), and an "
                                                                     "update booked for each of the 1000 random "
                                                                     "steps once they are "
                                                                     "done (`agent.catch_up`): the actor's first "
                                                                     "update comes after 1000 env steps, not 2000 "
                                                                     "(the teleop preset, `--preset teleop`)"),
    f"absorbing-weight-4-idle-{HESITATION}-gp-1-states": ([*TELEOP, "--gradient-penalty", "1", "--set",
                                                          "agent.discriminator.inputs=states"],
                                                         f"weighted 4, idle {HESITATION}, gradient penalty 1 and the "
                                                         "state-only discriminator D(s, s')"),
    **{f"absorbing-weight-4-idle-{HESITATION}-disc-lr-{lr}": ([*TELEOP, "--set", f"agent.discriminator.lr={lr}"],
                                                            f"weighted 4, idle {HESITATION}, and the discriminator's "
                                                            f"learning rate {lr} (paper: 0.001)")
       for lr in (0.0003, 0.003)},
    f"absorbing-weight-4-idle-{HESITATION}-bc-{BC_START}": ([*TELEOP, "--set", f"agent.bc_pretrain_steps={BC_START}"],
                                                          f"weighted 4, idle {HESITATION}, and the actor cloned from "
                                                          f"the demonstrations for {BC_START} steps first; it explores "
                                                          "from the first env step instead of uniformly at random"),
    f"absorbing-weight-4-idle-{HESITATION}-bc-{BC_START}-td3bc": ([*TELEOP, "--set", f"agent.bc_pretrain_steps={BC_START}",
                                                                 "--set", "agent.td3.bc_weight=0.4"],
                                                                f"weighted 4, idle {HESITATION}, cloned for {BC_START} "
                                                                "steps first, and TD3+BC's actor loss (cloning weight "
                                                                "0.4), to keep the cloned policy through the first "
                                                                "actor updates"),
}
#: Variants whose plateau is diagnosed by default (``--diagnose``).
DIAGNOSE = [f"absorbing-weight-4-idle-{HESITATION}", *(f"absorbing-weight-4-idle-{slow}" for slow in SLOW_APPROACH)]
#: Held-out layouts of the diagnosis.
HELD_OUT = 100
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


def run_seeds(work: Path) -> set[int]:
    """The seeds of the run directories under ``work`` (``<variant>-s<seed>``)."""
    tails = (p.name.rsplit("-s", 1)[1] for p in work.glob("*-s*") if p.is_dir())
    return {int(t) for t in tails if t.isdigit()}


def recorded_seeds() -> set[int]:
    """The seeds of the recorded runs (``benchmarks/results/records/decay/``)."""
    return {row["settings"]["seed"] for row in RECORDS.rows().values() if "seed" in row["settings"]}


def finished(run_dir: Path, steps: int) -> bool:
    from dac_ros.run_dir import Run

    evals = Run(run_dir).evaluations()
    return bool(evals) and evals[-1]["env_steps"] >= steps


def command(args: argparse.Namespace, session: Path, variant: str, seed: int, run_dir: Path,
            steps: int) -> list[str]:
    """``dac_train`` for ``variant`` and ``seed`` into ``run_dir`` up to ``steps`` (resumed if it has a checkpoint)."""
    if (run_dir / "checkpoints" / "latest.pt").exists():
        return [sys.executable, "-m", "dac_ros.train_cli", "--resume", str(run_dir), "--steps", str(steps),
                "--no-progress"]
    return [sys.executable, "-m", "dac_ros.train_cli", "--task", TASK, "--demo-source", str(session),
            "--demos", str(args.demos), "--algo", "dac", "--seed", str(seed), "--steps", str(steps),
            "--eval-every", str(args.eval_every), "--dense-eval-until", "0",
            "--eval-episodes", str(args.eval_episodes), "--checkpoint-every", "1000",
            "--run-dir", str(run_dir), "--no-progress", *VARIANTS[variant][0]]


def train_all(args: argparse.Namespace, session: Path) -> None:
    """Every variant's runs, then the diagnosed variants' runs again to ``--diagnose-at`` env steps (the
    plateau's policy, kept as its own checkpoint under ``diagnose/``)."""
    for names, folder, steps in ((args.variants, args.work, args.steps),
                                 (args.diagnose, args.work / "diagnose", args.diagnose_at)):
        run_all([(f"{v}-s{s}", command(args, session, v, s, folder / f"{v}-s{s}", steps), folder / f"{v}-s{s}.log")
                 for v in names for s in args.seeds if not finished(folder / f"{v}-s{s}", steps)], args.jobs)


#: The recording the section's tables describe: the first one, on which every variant ran. Its files are gone;
#: its records, made before recordings were told apart, carry no identity and are read as this one's.
MAIN_RECORDING = "recorded-at-1c97496"
RECORDS = RunRecords("decay", upgrade=lambda settings: {"recording": MAIN_RECORDING, **settings})


def recording_id(session: Path) -> str | None:
    """The recording here, named by its content (``sha256-`` and 10 hex digits of the hash of its demonstrations'
    observations and actions); None when there is none here."""
    import hashlib

    if not has_recording(session):
        return None
    digest = hashlib.sha256()
    for episode in local_demonstrations(session):
        digest.update(np.ascontiguousarray(episode.observations, np.float32).tobytes())
        digest.update(np.ascontiguousarray(episode.actions, np.float32).tobytes())
    return f"sha256-{digest.hexdigest()[:10]}"


def has_recording(session: Path) -> bool:
    return (session / "done").exists() or any(session.glob("*/metadata.yaml"))


@functools.lru_cache(maxsize=None)   # read once for its identity and its statistics
def local_demonstrations(session: Path) -> list:
    from dac_ros.tasks import load_demonstrations

    return load_demonstrations(TASK, session)


def record_name(name: str, recording: str) -> str:
    """The main recording's records keep their names; another recording's carry its identity."""
    return name if recording == MAIN_RECORDING else f"{name}-{recording}"


def run_settings(args: argparse.Namespace, variant: str, seed: int, recording: str) -> dict[str, Any]:
    """What defines a run's result: a record made with other settings (or demonstrations) is not this run."""
    return {"task": TASK, "variant": variant, "flags": VARIANTS[variant][0], "seed": seed, "steps": args.steps,
            "demos": args.demos, "eval_every": args.eval_every, "eval_episodes": args.eval_episodes,
            "recording": recording}


def run_summary(args: argparse.Namespace, variant: str, seed: int, carried: dict[str, Carried],
                recording: str) -> dict[str, Any] | None:
    """A run's summary on ``recording``: from its directory here (and recorded) when that is the recording
    here, or from its record (noted in ``carried``). A run here replaces its record unless the record got
    further (the run started again elsewhere)."""
    name, settings = f"{variant}-s{seed}", run_settings(args, variant, seed, recording)
    here = summarise(args.work / name) if recording == args.local_recording else None
    earlier = RECORDS.load(record_name(name, recording), settings)
    if earlier is not None and (here is None or earlier.summary["last_step"] > here["last_step"]):
        carried[name] = earlier
        return earlier.summary
    if here is not None:
        RECORDS.save(record_name(name, recording), settings, here)
    return here


def diagnoses(args: argparse.Namespace, carried: dict[str, Carried]) -> dict[str, dict[int, dict[str, Any]]]:
    """The failure profile of every diagnosis run there is (scored once, kept in its run directory and
    recorded), or recorded."""
    import json

    out: dict[str, dict[int, dict[str, Any]]] = {}
    for v in VARIANTS:   # whichever variants this command diagnosed
        for seed in args.seeds:
            run = args.work / "diagnose" / f"{v}-s{seed}"
            name = f"diagnose-{v}-s{seed}"
            settings = {**run_settings(args, v, seed, args.main_recording), "steps": args.diagnose_at,
                        "held_out": HELD_OUT}
            if args.local_recording != args.main_recording or not finished(run, args.diagnose_at):
                earlier = RECORDS.load(record_name(name, args.main_recording), settings)
                if earlier is not None:
                    carried[name] = earlier
                    out.setdefault(v, {})[seed] = earlier.summary
                continue
            kept = run / "failures.json"
            if not kept.exists():
                kept.write_text(json.dumps(failure_profile(run / "checkpoints" / "latest.pt", HELD_OUT)) + "\n")
            out.setdefault(v, {})[seed] = json.loads(kept.read_text())
            RECORDS.save(record_name(name, args.main_recording), settings, out[v][seed])
    return out


def recording_facts(args: argparse.Namespace, session: Path, recording: str) -> tuple[dict[str, Any], Carried | None]:
    """``recording``'s note and action profile: from the recording here (and recorded) when it is that one, or
    from its record (returned with it)."""
    settings = {"task": TASK, "demos": args.demos, "operator": "novice", "recording": recording}
    if recording != args.local_recording:
        earlier = RECORDS.load(record_name("recording", recording), settings)
        if earlier is None:
            raise SystemExit(f"bench_decay: recording {recording} is not in {session} and has no record; run it "
                             "without --report-only to record one")
        return earlier.summary, earlier
    from dac_ros.core.absorbing import IDLE_ACTION
    from dac_ros.tasks import make_env

    demos = local_demonstrations(session)
    lengths = [len(d) for d in demos]
    largest = [np.abs(d.actions).max(axis=1) for d in demos]
    idle = sum(int((a <= IDLE_ACTION).sum()) for a in largest)
    hesitant = sum(int(((a > IDLE_ACTION) & (a <= HESITATION)).sum()) for a in largest)
    note = (f"Demonstrations: {len(demos)} episodes by the synthetic operator (novice), {sum(lengths)} steps, "
            f"length median {np.median(lengths):.0f} (range {min(lengths)}-{max(lengths)}), {idle} of them "
            f"idle (zero action, dropped from the expert buffer) and {hesitant} more with no action component "
            f"above {HESITATION} (hesitations: the operator's small corrections and the slow ends of its moves).")
    facts = {"note": note, "profile": action_profile(demos, make_env(TASK).unwrapped.layout)}
    RECORDS.save(record_name("recording", recording), settings, facts)
    return facts, None


#: The absorbing-reward curve keeps one episode per this many env steps (the plot's resolution).
ABSORBING_EVERY = 250


def thinned(points: list[tuple[int, float]]) -> list[tuple[int, float]]:
    """The first point of every ABSORBING_EVERY env steps, and the last one."""
    kept = [p for i, p in enumerate(points) if i == 0 or p[0] // ABSORBING_EVERY > points[i - 1][0] // ABSORBING_EVERY]
    return kept + points[-1:] if points and kept[-1] != points[-1] else kept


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
    absorbing = thinned([(r["env_steps"], r["absorbing_reward"]) for r in metrics
                         if r.get("kind") == "episode" and "absorbing_reward" in r])
    after = [v for s, v in zip(steps, success) if reach is not None and s >= reach]
    updated = [r for r in evals if r.get("policy_version", 0) > 0]
    return {"steps": steps, "success": success, "lowest_after_90": min(after) if after else None,
            "first_updated": (updated[0]["env_steps"], updated[0]["success_rate"]) if updated else None,
            "absorbing_final": absorbing[-1][1] if absorbing else None, "lengths": [r["mean_length"] for r in evals], "reach_90": reach,
            "best": best, "final": success[-1], "at_3x": at_3x, "absorbing": absorbing,
            "last_step": steps[-1]}


#: Distance bins (metres from the tool point to the target block) of the demonstrations' profile.
DISTANCE_BINS = (0.0, 0.05, 0.07, 0.10, 0.15, 0.20, float("inf"))
#: A failed episode stalled when its tool point moved less than this over its last STALL_STEPS steps.
STALL_M, STALL_STEPS = 0.005, 10
#: A stalled tool point within this of the workspace box's floor (its lowest allowed height) is on the floor.
FLOOR_M = 0.002


def action_profile(demos: list, layout: Any) -> list[list[str]]:
    """Per distance-to-target bin: the demonstration steps there, their median largest action component,
    and the shares a zero-action and a 0.05 / 0.2 idle threshold would drop."""
    distance = np.concatenate([np.linalg.norm(layout.metres(d.observations, "target_pos"), axis=1) for d in demos])
    largest = np.concatenate([np.abs(d.actions).max(axis=1) for d in demos])
    rows = []
    for low, high in zip(DISTANCE_BINS, DISTANCE_BINS[1:]):
        a = largest[(distance >= low) & (distance < high)]
        if len(a):
            rows.append([f"{low:.2f}-{high:.2f}" if np.isfinite(high) else f"{low:.2f} and more", str(len(a)),
                         f"{np.median(a):.2f}", f"{np.mean(a == 0):.2f}", f"{np.mean(a <= 0.05):.2f}",
                         f"{np.mean(a <= 0.2):.2f}"])
    return rows


def failure_profile(checkpoint: Path, episodes: int) -> dict[str, Any]:
    """How the policy at ``checkpoint`` fails on ``episodes`` held-out layouts: an episode that ends without
    success *stalled* when its tool point moved less than STALL_M over its last STALL_STEPS steps; the
    distance to the target where it stopped, and the policy's largest action component there."""
    from dac_ros.run_dir import load_checkpoint
    from dac_ros.selection import load_agent
    from dac_ros.tasks import HELD_OUT_SEED, make_env

    agent = load_agent(load_checkpoint(checkpoint))
    env = make_env(TASK)
    sim = env.unwrapped
    floor = float(sim.config.workspace_low[2])
    success, stalled, on_floor, stall_distance, stall_action = 0, 0, 0, [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=HELD_OUT_SEED + i)
        tools, actions, done, info = [sim.tool_position], [], False, {}
        while not done:
            action = agent.act(obs, explore=False)
            obs, _, terminated, truncated, info = env.step(action)
            tools.append(sim.tool_position)
            actions.append(np.abs(action).max())
            done = terminated or truncated
        if info.get("success"):
            success += 1
        elif np.linalg.norm(tools[-1] - tools[-1 - STALL_STEPS]) < STALL_M:
            stalled += 1
            on_floor += bool(tools[-1][2] <= floor + FLOOR_M)
            stall_distance.append(float(np.linalg.norm(sim.block_positions[info["target"]] - tools[-1])))
            stall_action.append(float(np.mean(actions[-STALL_STEPS:])))
    env.close()
    return {"episodes": episodes, "success": success, "stalled": stalled, "on_floor": on_floor,
            "stall_distance_median": float(np.median(stall_distance)) if stall_distance else None,
            "stall_action_median": float(np.median(stall_action)) if stall_action else None}


def holds(s: dict[str, Any]) -> bool:
    return s["at_3x"] is not None and s["at_3x"] >= s["best"] - 0.05 and s["final"] >= s["best"] - 0.05


def stall_findings(failures: dict[str, dict[int, dict[str, Any]]]) -> str:
    """What the diagnosis table says, in words, from its numbers."""
    rows = [f for v, by_seed in failures.items() if v in DIAGNOSE for f in by_seed.values()]
    if not rows:
        return ""
    failed = sum(f["episodes"] - f["success"] for f in rows)
    stalled = sum(f["stalled"] for f in rows)
    floor = sum(f["on_floor"] for f in rows)
    where = [f["stall_distance_median"] for f in rows if f["stall_distance_median"] is not None]
    return (f"Most failures on the plateau are stalls: {stalled} of the {failed} failed episodes of these "
            f"{len(rows)} runs end with the tool point still, {100 * min(where):.1f}-{100 * max(where):.1f} cm "
            f"(medians) from the target. {floor} of the stalls press the tool point onto the floor of the "
            "workspace box short of the block, with the vertical action at -1 and next to no horizontal motion: "
            "the policy descends before it closes the horizontal gap, into heights the operator never visits "
            "(it ends above the block). The others hover with next to zero action, as the operator does: its "
            "episodes end with pauses a few centimetres above the block before the last descent (the zero shares "
            "of the table above). Dropping the slower steps of the final approach as idle (idle 0.1, 0.2) leaves "
            "both kinds, and the env steps to 90 % where they were (the first table): the policy leaves the "
            "stalls only as exploration and the discriminator's updates move it off them, some thousand env "
            "steps later." + state_only_findings(failures))


def state_only_findings(failures: dict[str, dict[int, dict[str, Any]]]) -> str:
    """The state-only discriminator's stalls against D(s, a)'s, same seeds, from the diagnosis table."""
    base, states = f"absorbing-weight-4-idle-{HESITATION}", f"absorbing-weight-4-idle-{HESITATION}-states"
    seeds = sorted(set(failures.get(base, {})) & set(failures.get(states, {})))
    if not seeds:
        return ""

    def totals(variant: str) -> tuple[int, int, int]:
        fs = [failures[variant][s] for s in seeds]
        return (sum(f["episodes"] - f["success"] for f in fs), sum(f["stalled"] for f in fs),
                sum(f["on_floor"] for f in fs))

    (bf, bs, bfl), (sf, ss, sfl) = totals(base), totals(states)
    return (f" The state-only discriminator D(s, s') sees a downward command at the floor as what it is, a step "
            f"that goes nowhere; on seeds {', '.join(map(str, seeds))} at the same env steps its policy failed "
            f"{sf} episodes, {ss} of them stalls and {sfl} on the floor, against {bf}, {bs} and {bfl} with D(s, a): "
            f"{sf / bf:.2f}x the failures, but its stalls are still {sfl / max(ss, 1):.0%} on the floor (D(s, a): "
            f"{bfl / max(bs, 1):.0%}), and its env steps to 90 % (the first table) stay within the spread between "
            "seeds.")


#: The steps-to-90 % goal for teleoperated demonstrations, and the slack an evaluation is late by: it runs at
#: the first episode end after its multiple of ``--eval-every``, at most one 50-step episode later.
SPEED_GOAL, EPISODE_SLACK = 4000, 50


def by_goal(reached: list[int | None]) -> int:
    """How many of the seeds' env steps to 90 % came by the evaluation due at ``SPEED_GOAL``."""
    return sum(x is not None and x <= SPEED_GOAL + EPISODE_SLACK for x in reached)


def speed_note(runs: dict[str, dict[int, dict[str, Any]]]) -> str:
    """Which variants reach 90 % soonest: per variant, the median and the slowest seed's env steps to 90 % and
    how many seeds were there by the ``SPEED_GOAL`` evaluation."""
    rows, every, spans = [], [], []
    for variant, by_seed in runs.items():
        reached = [r["reach_90"] for r in by_seed.values()]
        if len(reached) < 3:
            continue
        hits = sorted(x for x in reached if x is not None)
        on_time = by_goal(reached)
        slowest = "never" if len(hits) < len(reached) else str(hits[-1])
        rows.append((float(np.median(hits)) if hits else float("inf"), [
            variant, str(len(reached)), f"{np.median(hits):.0f}" if hits else "never", slowest,
            f"{on_time} of {len(reached)}"]))
        if on_time == len(reached):
            every.append(variant)
        if len(hits) == len(reached):
            spans.append(hits[-1] - hits[0])
    if not rows:
        return ""
    rows.sort(key=lambda r: r[0])
    medians = [m for m, _ in rows if m != float("inf")]
    spread = (f" The variants' medians span {medians[0]:.0f}-{medians[-1]:.0f} env steps; within one variant its "
              f"seeds span {np.median(spans):.0f} (the median over variants of the slowest seed's minus the "
              "fastest's)." if spans and medians else "")
    return ("\n\n### Steps to 90 %, fastest first\n\nThe variants with three seeds or more, from the first table. "
            f"*by {SPEED_GOAL}*: the seeds at 90 % by the evaluation due at {SPEED_GOAL} env steps (it runs at the "
            f"first episode end after it, up to {EPISODE_SLACK} env steps later).\n\n"
            + markdown_table(["variant", "seeds", "env steps to 90 % (median)", "slowest seed", f"by {SPEED_GOAL}"],
                             [r for _, r in rows])
            + "\n\n" + (f"Every seed by {SPEED_GOAL}: {', '.join(every)}." if every else
                        f"No variant has every seed at 90 % by {SPEED_GOAL} env steps.") + spread + "\n")


def other_recordings_note(by_recording: dict[str, dict[str, dict[int, dict[str, Any]]]], notes: dict[str, str],
                          main: str) -> str:
    """The variants run on another recording than the tables': per variant, its seeds' env steps to 90 % on
    each recording it ran on (the tables' first), and the revisions its runs were measured at (from their
    records: a change of numerics, however small, gives a seed another run)."""
    others = [rec for rec in by_recording if rec != main and any(by_recording[rec].values())]
    if not others:
        return ""
    rows, counts, records = [], [], RECORDS.rows()
    for variant in VARIANTS:
        ran = [rec for rec in (main, *others) if by_recording[rec].get(variant)]
        if ran in ([], [main]):   # the tables have them
            continue
        tally = []
        for rec in ran:
            by_seed = by_recording[rec][variant]
            reached = [by_seed[s]["reach_90"] for s in sorted(by_seed)]
            on_time = by_goal(reached)
            tally.append(f"{on_time} of {len(reached)} on {rec}")
            rows.append([variant, rec + (" (the tables')" if rec == main else ""), ", ".join(map(str, sorted(by_seed))),
                         ", ".join("never" if x is None else str(x) for x in reached),
                         f"{np.median([np.inf if x is None else x for x in reached]):.0f}",
                         f"{on_time} of {len(reached)}", f"{sum(holds(by_seed[s]) for s in by_seed)} of {len(by_seed)}",
                         ", ".join(sorted({records[name]["revision"] for name in
                                           (record_name(f"{variant}-s{s}", rec) for s in by_seed) if name in records}))
                         or "-"])
        counts.append(f"{variant}: {', '.join(tally)}")
    described = " ".join(f"Recording {rec}: {notes[rec].removeprefix('Demonstrations: ')}" for rec in others)
    return ("\n### The same variants on another recording\n\nThe synthetic operator is seeded, its timing in "
            "realtime is not: each recording of its 20 episodes differs a little from the last. The variants run "
            "on another recording, every seed on each, with their seeds on the tables' where they ran there too "
            "(runs on a recording other than the tables' appear here only). *revisions*: where the runs were "
            "measured; a seed's run changes with the code's numerics, however slightly they change. "
            f"{described}\n\n"
            + markdown_table(["variant", "recording", "seeds", "env steps to 90 %", "median", f"by {SPEED_GOAL}",
                              "holds", "revisions"], rows)
            + f"\n\nSeeds at 90 % by {SPEED_GOAL}, per recording: " + "; ".join(counts) + ".\n")


def cloned_start_note(runs: dict[str, dict[int, dict[str, Any]]]) -> str:
    """What cloning the actor first did, in words, from the runs of the two cloned-start variants."""
    base, cloned = f"absorbing-weight-4-idle-{HESITATION}", f"absorbing-weight-4-idle-{HESITATION}-bc-{BC_START}"
    regularised = f"{cloned}-td3bc"
    if not all(runs.get(v) for v in (base, cloned, regularised)):
        return ""

    seeds = sorted(runs[cloned])

    def listed(variant: str, pick) -> str:  # noqa: ANN001 - a function of one run's summary
        return ", ".join(pick(runs[variant][s]) if s in runs[variant] else "-" for s in seeds)

    start = lambda r: f"{r['success'][0]:.2f}"  # noqa: E731
    first = lambda r: "-" if r["first_updated"] is None else f"{r['first_updated'][1]:.2f}"  # noqa: E731
    reach = lambda r: "never" if r["reach_90"] is None else str(r["reach_90"])  # noqa: E731
    return ("\n\nA cloned start. With the actor cloned from the demonstrations first (`agent.bc_pretrain_steps="
            f"{BC_START}`), the policy succeeds {listed(cloned, start)} of the time before any env step (seeds "
            f"{', '.join(map(str, seeds))}), and it explores from there. At the first evaluation "
            f"after the actor's first TD3 updates it is down to {listed(cloned, first)}: the first actor steps, "
            "taken on a critic that has had only the warm-up's 1000 updates, undo the cloning. TD3+BC's loss "
            f"(`agent.td3.bc_weight=0.4`) keeps more of it ({listed(regularised, first)}). Neither reaches 90 % "
            f"sooner: env steps to 90 % {listed(cloned, reach)} cloned, {listed(regularised, reach)} with TD3+BC, "
            f"against {listed(base, reach)} from the random start (the same seeds). A policy that succeeds "
            f"{min(r['success'][0] for r in runs[cloned].values()):.0%} of the time from the first step still "
            "waits as long on the critic and the discriminator: the plateau is their learning, not the policy's "
            "data.")


def slow_approach_note(args: argparse.Namespace, profile: list[list[str]],
                       failures: dict[str, dict[int, dict[str, Any]]]) -> str:
    """The sample-efficiency diagnosis: the demonstrations' speed by distance to the target, and how the
    policy fails on the plateau before 90 %."""
    rows = []
    for variant, by_seed in failures.items():
        for seed, f in sorted(by_seed.items()):
            fails = f["episodes"] - f["success"]
            dist = "-" if f["stall_distance_median"] is None else f"{100 * f['stall_distance_median']:.1f} cm"
            act = "-" if f["stall_action_median"] is None else f"{f['stall_action_median']:.2f}"
            rows.append([variant, str(seed), f"{f['success'] / f['episodes']:.2f}", f"{f['stalled']} of {fails}",
                         str(f["on_floor"]), dist, act])
    text = ("\n### Why teleoperated demonstrations need more env steps: the slow final approach\n\n"
            "The demonstrations' largest action component by the tool point's distance to the target block "
            "(the task succeeds within 5 cm; *zero*, *<= 0.05*, *<= 0.2*: the shares of those steps an idle "
            "threshold of 0, 0.05 and 0.2 drops from the expert buffer):\n\n"
            + markdown_table(["distance to target (m)", "steps", "median largest action", "zero", "<= 0.05",
                              "<= 0.2"], profile))
    if rows:
        text += (f"\n\nThe policy on the plateau before 90 %: each variant's run again to {args.diagnose_at} env "
                 f"steps (the same run: in-process training is deterministic), its noise-free policy on {HELD_OUT} "
                 f"held-out layouts. A failed episode *stalled* when its tool point moved less than "
                 f"{1000 * STALL_M:.0f} mm over its last {STALL_STEPS} steps; *where*: the median distance to the "
                 "target it stalled at; *on the floor*: stalled with the tool point at the workspace box's lowest "
                 f"height (within {1000 * FLOOR_M:.0f} mm), where a downward command moves nothing; *action*: the "
                 "median largest action component of its last steps.\n\n"
                 + markdown_table(["variant", "seed", f"success at {args.diagnose_at}", "failures that stalled",
                                   "on the floor", "where", "action"], rows)
                 + "\n\n" + stall_findings(failures))
    return text + "\n"


def report(args: argparse.Namespace, runs: dict[str, dict[int, dict[str, Any]]], demo_note: str,
           profile: list[list[str]], failures: dict[str, dict[int, dict[str, Any]]],
           carried: dict[str, Carried], other_recordings: str = "") -> None:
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
    body = (
        f"Command: `python benchmarks/bench_decay.py --steps {args.steps} --demos {args.demos} --report-only` "
        f"(this section, from every run there is). Runs: `python benchmarks/bench_decay.py --variants V --seeds S "
        f"--steps {args.steps} --demos {args.demos}` (one `dac_train` process per run, `--jobs` at a time, one "
        f"torch thread each; resumable; each variant's seeds are in its row). "
        + (carried_note(carried, "benchmarks/results/records/decay/") + " " if carried else "")
        + f"{demo_note} Every run: DAC, the paper's settings except the variant's, {args.steps} env steps, "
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
        + f"\n\n![success curves](plots/{PLOT.name})\n\n![absorbing reward](plots/{PLOT_ABSORBING.name})\n"
        + slow_approach_note(args, profile, failures) + cloned_start_note(runs) + speed_note(runs) + other_recordings)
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
    parser.add_argument("--diagnose", nargs="*", default=DIAGNOSE, choices=list(VARIANTS),
                        help="variants whose policy on the plateau is examined (how it fails)")
    parser.add_argument("--diagnose-at", type=int, default=3000, help="env steps of the plateau's policy")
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
    carried: dict[str, Carried] = {}
    args.local_recording = recording_id(session)
    # The section covers every run there is, here or recorded, whichever variants and seeds this command trained,
    # on every recording; its tables describe the recording with the most runs.
    args.seeds = sorted(set(args.seeds) | run_seeds(args.work) | recorded_seeds())
    recordings = sorted({row["settings"]["recording"] for row in RECORDS.rows().values() if "variant" in row["settings"]}
                        | ({args.local_recording} - {None}))
    by_recording = {rec: {v: {s: r for s in args.seeds if (r := run_summary(args, v, s, carried, rec)) is not None}
                          for v in VARIANTS} for rec in recordings}
    by_recording = {rec: runs for rec, runs in by_recording.items() if any(runs.values())}
    if not by_recording:
        raise SystemExit("bench_decay: no runs here and none recorded; run it without --report-only")
    main_recording = max(by_recording, key=lambda rec: (sum(map(len, by_recording[rec].values())), rec == MAIN_RECORDING))
    facts = {}
    for rec in by_recording:
        facts[rec], facts_carried = recording_facts(args, session, rec)
        if facts_carried is not None:   # the recording is not here: its statistics come from its record
            facts[rec]["note"] += (f" (The recording's statistics are carried from its record, revision "
                                   f"{facts_carried.revision}, {facts_carried.measured}.)")
    args.main_recording = main_recording
    report(args, by_recording[main_recording], facts[main_recording]["note"], facts[main_recording]["profile"],
           diagnoses(args, carried), carried,
           other_recordings_note(by_recording, {rec: f["note"] for rec, f in facts.items()}, main_recording))
    return 0


if __name__ == "__main__":
    sys.exit(main())
