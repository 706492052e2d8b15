"""``make demo``: record demonstrations over ROS, train DAC over ROS, evaluate, report.

    make demo                                   # Kuka-Reach, 20 demonstrations, 10000 env steps, seed 0
    make demo DEMO_ARGS="--demos 5 --steps 1500 --out runs/tiny"

Stages, each a set of the project's nodes started with ``ros2run`` (their logs
are in ``<out>/logs``):

1. **record**: ``kuka_sim`` (realtime), ``synthetic_teleop`` (a simulated
   6-DOF operator publishing ``controller_pose`` / ``controller_clutch``) and
   ``demo_recorder`` (one bag per episode under ``<out>/demos/<session>``);
2. **train**: ``kuka_sim`` (lockstep) and ``dac_learner`` (mode train, the
   bags as demonstrations); the learner evaluates without noise as it goes and
   exits at the step budget, or sooner once ``--stop-patience`` evaluations in a
   row (3, of ``--eval-episodes`` layouts each) reach ``--stop-at-success``
   (0.95): with ``--stop-rule confirm`` (the default) one policy on 3 disjoint
   sets of layouts, evaluated back to back, an evaluation giving up once it can
   no longer reach the target; leaving ``<out>/run`` (config, metrics,
   checkpoints, learning curve);
3. **report**: the checkpoint to deploy, ``checkpoints/best.pt`` (the agent at
   its best evaluation) or ``latest.pt``, whichever does better on validation
   layouts (``dac_ros.selection``: the learner's own evaluations chose
   ``best.pt``, so they would flatter it), evaluated in-process on held-out
   layouts, a rollout GIF of it rendered with the same simulator library, and
   ``<out>/report.md`` (and its figures in ``<out>/report.json``).

Ctrl-C stops every process (SIGINT, then SIGKILL after a grace period) and
exits 130. Nothing here is specific to the demo: it is the path a user takes
with their own operator, minus the VR controller.
"""
from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from node_processes import ROOT, ros2run, stop


#: The evaluation success that ends training early (``--stop-at-success``).
STOP_AT_SUCCESS = 0.95
#: synthetic_teleop settings of each operator. ``novice`` is the node's default (slow moves,
#: a detour toward a wrong block in 15% of episodes, a pause in 25% of moves); ``practised``
#: moves faster, without detours and rarely pauses.
OPERATORS = {
    "practised": ("speed_range:=[0.2, 0.3]", "detour_probability:=0.0", "hesitation_probability:=0.05"),
    "novice": (),
}


class Processes:
    """The nodes started so far; :meth:`stop_all` ends every one that still runs."""

    def __init__(self, logs: Path):
        self.logs = logs
        self.running: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, package: str, executable: str, *params: str) -> subprocess.Popen:
        args = ["--ros-args"]
        for p in params:
            args += ["-p", p]
        proc = ros2run(package, executable, *args, log=self.logs / f"{name}.log", new_session=True)
        self.running.append((name, proc))
        return proc

    def stop(self, proc: subprocess.Popen) -> int:
        self.running = [(n, p) for n, p in self.running if p is not proc]
        return stop(proc, timeout=15.0)

    def stop_all(self) -> None:
        for _, proc in reversed(list(self.running)):
            self.stop(proc)

    def check_alive(self) -> None:
        for name, proc in self.running:
            if proc.poll() is not None and proc.returncode != 0:
                tail = (self.logs / f"{name}.log").read_text(errors="replace")[-2000:]
                raise RuntimeError(f"{name} exited with {proc.returncode}; its log ends:\n{tail}")


def say(message: str) -> None:
    print(f"[demo {time.strftime('%H:%M:%S')}] {message}", flush=True)


def record(procs: Processes, args: argparse.Namespace, demos_dir: Path) -> Path:
    """Stage 1: synthetic-teleop episodes into ``demos_dir/<session>`` until ``args.demos`` are successful."""
    from dac_ros.bags import BagError, find_bags
    from dac_ros.tasks import demo_seed

    session = demos_dir / "synthetic"
    procs.start("record_sim", "dac_kuka_sim", "kuka_sim", "mode:=realtime", f"task:={args.task}",
                f"seed:={args.seed}")
    procs.start("synthetic_teleop", "dac_ros", "synthetic_teleop", f"task:={args.task}", f"seed:={args.seed}",
                *OPERATORS[args.operator])
    recorder = procs.start("demo_recorder", "dac_ros", "demo_recorder", f"output_dir:={demos_dir}",
                           "session:=synthetic", f"task:={args.task}", f"num_episodes:={args.demos}",
                           "successful_only:=true", "exit_when_done:=true", f"reset_seed:={demo_seed(args.seed)}")
    allowed = 60 + 30 * args.demos     # room for an unsuccessful episode now and then
    deadline = time.monotonic() + allowed
    shown = -1
    while recorder.poll() is None:
        if time.monotonic() > deadline:
            raise RuntimeError(f"recording did not finish in {allowed} s; see {procs.logs}")
        procs.check_alive()
        try:
            done = len(find_bags([session]))
        except BagError:  # no episode finished yet
            done = 0
        if done != shown:
            say(f"record: {done} episodes saved in {session} (stops at {args.demos} successful)")
            shown = done
        time.sleep(1.0)
    if recorder.returncode != 0:
        raise RuntimeError(f"demo_recorder exited with {recorder.returncode}; see {procs.logs / 'demo_recorder.log'}")
    procs.stop_all()
    return session


def train(procs: Processes, args: argparse.Namespace, session: Path, run_dir: Path) -> None:
    """Stage 2: DAC over ROS against a lockstep simulator until the step budget."""
    from dac_ros.core.training import LoopConfig, episodes_note
    from dac_ros.run_dir import Run

    confirm = "true" if args.stop_rule == "confirm" else "false"   # the rule's two learner settings
    procs.start("train_sim", "dac_kuka_sim", "kuka_sim", "mode:=lockstep", f"task:={args.task}",
                f"seed:={args.seed}")
    learner = procs.start("dac_learner", "dac_ros", "dac_learner", "mode:=train", f"task:={args.task}",
                          f"demos:=['{session}']", f"seed:={args.seed}", f"total_steps:={args.steps}",
                          f"run_dir:={run_dir}", f"eval_episodes:={args.eval_episodes}",
                          f"eval_every:={args.eval_every}", f"dense_eval_every:={args.eval_every}",
                          f"dense_eval_until:={args.steps}", f"checkpoint_every:={args.eval_every}",
                          f"preset:={args.preset}",
                          f"stop_at_success:={float(args.stop_at_success)}", f"stop_patience:={args.stop_patience}",
                          f"stop_confirm:={confirm}", f"eval_give_up:={confirm}",
                          f"threads:={args.threads}")
    run = Run(run_dir)
    seen = 0

    loop = LoopConfig(eval_episodes=args.eval_episodes)

    def show_new_evaluations() -> int:
        evals = run.evaluations()
        for r in evals[seen:]:
            say(f"train: {r['env_steps']:>6} env steps  evaluation success {r['success_rate']:.2f} "
                f"({episodes_note(r, loop)}, mean length {r['mean_length']:.1f})")
        return len(evals)

    while learner.poll() is None:
        procs.check_alive()
        seen = show_new_evaluations()
        time.sleep(1.0)
    show_new_evaluations()
    if learner.returncode != 0:
        raise RuntimeError(f"dac_learner exited with {learner.returncode}; see {procs.logs / 'dac_learner.log'}")
    procs.stop_all()


def choose(args: argparse.Namespace, run_dir: Path):
    """Stage 3a: ``best.pt`` or ``latest.pt``, whichever does better on validation layouts."""
    from dac_ros.run_dir import Run
    from dac_ros.selection import choose_checkpoint
    from dac_ros.tasks import make_env

    return choose_checkpoint(Run(run_dir), lambda: make_env(args.task), args.validation_episodes)


def held_out_evaluation(agent, task: str, episodes: int, seed: int) -> dict:
    """Success of ``agent``'s noise-free policy on ``episodes`` layouts never used in training
    or in the learner's evaluations (those chose the checkpoint, so they would flatter it)."""
    from dac_ros.selection import score
    from dac_ros.tasks import make_env

    return {"episodes": episodes, **score(agent, lambda: make_env(task), episodes, seed)}


def rollout_gif(agent, task: str, path: Path, episodes: int, seed: int) -> dict:
    """Render ``episodes`` noise-free episodes of ``agent``'s policy into one GIF."""
    import gymnasium as gym
    from PIL import Image

    import dac_kuka_sim  # noqa: F401  (registers the tasks)

    env = gym.make(f"dac_kuka_sim/{task}", render_mode="rgb_array")
    frames, successes = [], 0
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        frames.append(env.render())
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, explore=False))
            frames.append(env.render())
            done = terminated or truncated
        successes += bool(info.get("success", False))
        frames += [frames[-1]] * 5  # hold the last frame a moment
    env.close()
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=100, loop=0)
    return {"episodes": episodes, "successes": successes, "frames": len(frames)}


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main() -> int:
    from dac_ros.core.config import PRESET_HELP, PRESETS
    from dac_ros.core.training import LoopConfig

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--task", default="KukaReach-v0", help="KukaReach-v0 or KukaPushNext-v0")
    parser.add_argument("--demos", type=int, default=20, help="demonstrations to record")
    parser.add_argument("--operator", choices=sorted(OPERATORS), default="novice",
                        help="the synthetic operator's skill (see OPERATORS)")
    parser.add_argument("--steps", type=int, default=10000, help="environment-step budget of the training")
    parser.add_argument("--seed", type=int, default=0, help="seed of the operator, the layouts and the learner")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="teleop",
                        help="the learner's agent settings (its preset parameter): " + "; ".join(
                            f"{k}: {v}" for k, v in PRESET_HELP.items()))
    parser.add_argument("--eval-every", type=int, default=500, help="environment steps between evaluations")
    loop_fields = LoopConfig.__dataclass_fields__
    parser.add_argument("--stop-at-success", type=float, default=STOP_AT_SUCCESS,
                        help=loop_fields["stop_at_success"].metadata["help"] + "; the learner's stop_at_success "
                             "(0.95, not 0.9: a policy that only just passes 0.9 can come out below it on the "
                             "held-out layouts; benchmarks/REPORT.md, the early stop)")
    parser.add_argument("--stop-patience", type=int, default=LoopConfig.stop_patience,
                        help=loop_fields["stop_patience"].metadata["help"])
    parser.add_argument("--stop-rule", choices=("confirm", "in-a-row"), default="confirm",
                        help="confirm: an evaluation that reaches --stop-at-success is confirmed at once on fresh "
                             "layouts, and one that can no longer reach it gives up (the learner's stop_confirm "
                             "and eval_give_up); in-a-row: --stop-patience evaluations --eval-every steps apart")
    parser.add_argument("--threads", type=int, default=0,
                        help="the learner's torch CPU threads (0: one per core; its updates run while the "
                             "simulator waits)")
    parser.add_argument("--eval-episodes", type=int, default=30, help="noise-free episodes per evaluation")
    parser.add_argument("--validation-episodes", type=int, default=50,
                        help="validation episodes that choose the checkpoint to deploy (best.pt or latest.pt)")
    parser.add_argument("--test-episodes", type=int, default=50,
                        help="held-out episodes on which the deployed checkpoint is evaluated at the end")
    parser.add_argument("--gif-episodes", type=int, default=3, help="episodes in the rollout GIF")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "demo",
                        help="output directory (bags, run, logs, GIF, report); must not hold a previous demo")
    args = parser.parse_args()
    from dac_ros.tasks import HELD_OUT_SEED, SHOW_SEED
    out = args.out.resolve()
    if (out / "report.md").exists() or (out / "demos").exists():
        parser.error(f"{out} holds a previous demo; remove it or pass --out")
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    procs = Processes(logs)
    signal.signal(signal.SIGTERM, _interrupt)
    times: dict[str, float] = {}
    start = time.monotonic()
    try:
        say(f"recording {args.demos} {args.task} demonstrations (simulator, synthetic teleop, recorder)")
        session = record(procs, args, out / "demos")
        times["record"] = time.monotonic() - start
        say(f"training DAC over ROS for {args.steps} env steps (simulator in lockstep, dac_learner)")
        run_dir = out / "run"
        train(procs, args, session, run_dir)
        times["train"] = time.monotonic() - start - times["record"]
        say(f"choosing between the best evaluation's checkpoint and the last on {args.validation_episodes} "
            "validation layouts")
        chosen, candidates = choose(args, run_dir)
        for candidate in candidates:
            say(f"validate: {candidate.line()}")
        checkpoint, agent = chosen.path, chosen.agent
        say(f"evaluating {chosen.name} on {args.test_episodes} held-out layouts")
        test = held_out_evaluation(agent, args.task, args.test_episodes, seed=HELD_OUT_SEED)
        say("rendering a rollout of it")
        gif = out / "rollout.gif"
        shown = rollout_gif(agent, args.task, gif, args.gif_episodes, seed=SHOW_SEED)
        times["report"] = time.monotonic() - start - times["record"] - times["train"]
    except KeyboardInterrupt:
        say("interrupted: stopping every process")
        procs.stop_all()
        return 130
    except Exception as exc:  # a node failed: stop the others, say where the logs are
        procs.stop_all()
        say(f"FAILED: {exc}")
        return 1
    finally:
        procs.stop_all()

    from dac_ros.core.training import early_stop_note, target_held
    from dac_ros.run_dir import Run

    run = Run(run_dir)
    evals = run.evaluations()
    last, best = evals[-1], max(evals, key=lambda r: r["success_rate"])
    loop = LoopConfig(**run.settings()["loop"])     # what the learner ran with
    stopped = early_stop_note(loop) if target_held(evals, loop) else ""
    total = time.monotonic() - start
    report = "\n".join([
        f"# dac-ros demo: {args.task}",
        "",
        f"- success of the deployed policy (`{chosen.name}`, {chosen.steps} {chosen.unit}) on "
        f"{test['episodes']} held-out episodes: **{test['success_rate']:.2f}** "
        f"(mean length {test['mean_length']:.1f} steps)",
        f"- chosen on {args.validation_episodes} validation episodes: "
        + "; ".join(c.line() for c in candidates),
        f"- evaluations during training ({args.eval_episodes} noise-free episodes over ROS): best "
        f"{best['success_rate']:.2f} at {best['env_steps']} env steps, last {last['success_rate']:.2f} at "
        f"{last['env_steps']} (of {args.steps}" + (f"; {stopped})" if stopped else ")"),
        f"- wall time: {total:.0f} s (record {times['record']:.0f} s, train {times['train']:.0f} s, "
        f"report {times['report']:.0f} s)",
        f"- demonstrations: {args.demos} synthetic-teleop episodes ({args.operator} operator) in `{session}`",
        f"- deploy `{checkpoint}`: `ros2run dac_ros dac_learner --ros-args -p mode:=deploy "
        f"-p checkpoint:={checkpoint}`",
        f"- learning curve: `{run_dir / 'curve.png'}`",
        f"- rollout GIF: `{gif}` ({shown['successes']}/{shown['episodes']} episodes successful)",
        f"- node logs: `{logs}`",
        "",
    ])
    (out / "report.md").write_text(report)
    (out / "report.json").write_text(json.dumps({
        "task": args.task, "seed": args.seed, "demos": args.demos, "operator": args.operator,
        "deployed": chosen.name, "deployed_steps": chosen.steps, "held_out": test,
        "validation": {c.name: c.validation["success_rate"] for c in candidates},
        "best": best["success_rate"], "last": last["success_rate"], "last_env_steps": last["env_steps"],
        "budget": args.steps, "stopped_early": bool(stopped), "wall_s": {"total": total, **times}}, indent=1) + "\n")
    print("\n" + report, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
