"""GAIL, AIRL (PPO generators) and BC of the HumanCompatibleAI ``imitation`` library (1.0.1) on
the MuJoCo benchmark's demonstrations, for ``benchmarks/bench_mujoco.py --combine``.

    bash benchmarks/imitation/setup.sh                                   # once: .venv-imitation
    .venv-imitation/bin/python benchmarks/imitation/run_imitation.py --task Hopper-v5 --algo gail --seed 0
    .venv-imitation/bin/python benchmarks/imitation/run_imitation.py --status

Runs in its own virtual environment (``requirements.txt`` beside this file: ``imitation``
1.0.1 and the older gymnasium 0.29 / Stable-Baselines3 2.2 it pins) and imports nothing of
the project. Demonstrations: the same ``data/mujoco/<task>.npz`` file, read with numpy
(``allow_pickle=False``), the same ``--demos`` trajectories and the same subsampling as the
project's agents of that seed (:func:`select_trajectories` and :func:`subsampled_transitions`
follow ``dac_ros.demo_files`` and ``dac_ros.core.absorbing``; a test checks they agree):
every 20th step from a random offset per trajectory.

Kuka tasks (``KukaReach-v0``, ``KukaPushNext-v0``): the project's simulator package alone
(``src/dac_kuka_sim``, pybullet; no other project code) is imported, the demonstrations come
from ``--demo-file`` (``benchmarks/bench_peers.py export`` writes them, the same episodes the
project's learners load), the settings from ``--settings`` (a file in the library's tuned format;
the library ships none for these tasks, see ``benchmarks/imitation/kuka_*.json``), and every
evaluation also counts successes; a complete run is tested once more on ``--held-out-episodes``
layouts (reset seeds 3,000,000 + i, the project's held-out stream).

Tasks: gymnasium 0.29 has no ``-v5`` MuJoCo tasks, so ``Hopper-v5`` runs on ``Hopper-v4`` (and
so on): same observations, actions and time limit; v5 changed details (Hopper and Walker2d
no longer pay the healthy reward on the step that ends the episode; Walker2d's two feet have
the same friction). Scores are normalised with the v5 expert's and random policy's returns.

Hopper, Walker2d and Ant end episodes early (the agent falls), so ``imitation``'s adversarial
trainers must be built with ``allow_variable_horizon=True``. The library refuses variable
horizons by default for a reason the DAC paper makes its subject: without absorbing states,
the reward ``-log(1 - D)`` of GAIL is positive everywhere, a survival bonus that biases the
learner towards long episodes (and AIRL's reward of either sign towards long or short ones),
whatever the demonstrations show. The numbers here carry that bias, as did the paper's GAIL.

Settings: the library's tuned ones for the same task (``imitation/scripts/config/tuned_hps/
<algo>_seals_<task>_best_hp_eval.json``, tuned on the fixed-horizon ``seals`` versions): PPO
arguments, rollout batch (split over 8 environments), reward network and policy; the demo
batch size is capped at the number of demonstration transitions (4 trajectories subsampled
give about 200). Evaluation: ``--eval-episodes`` deterministic episodes on reset seeds
1,000,000 + i, every ``--eval-every`` env steps (BC: gradient steps); with ``--stop-at`` the
run ends at its first evaluation with at least that success rate, and with ``--stop-patience P``
at the first whose policy, evaluated again at once on the next P - 1 sets of layouts, reaches it
on every one (an interrupted confirmation is not resumed: training goes on).

Every run has its own directory ``runs/bench_mujoco/<task>/imitation-<algo>-s<seed>/`` (or ``--run-dir``):
``result.json`` (the evaluations, rewritten after each one; what ``--combine`` reads) and
``checkpoint.pt`` (policy, reward network and optimisers as plain tensors, written every
``--checkpoint-every`` env steps and on SIGINT / SIGTERM). Running the same command again
resumes it; the resumed run starts with an empty generator sample buffer and fresh random
streams, so it is not bit-identical to an uninterrupted one.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "runs" / "bench_mujoco"
DATA = ROOT / "data" / "mujoco"
ALGOS = ("gail", "airl", "bc")
TUNED_NAMES = {"Hopper": "hopper", "Walker2d": "walker", "HalfCheetah": "half_cheetah", "Ant": "ant"}
EVAL_SEED = 1_000_000
#: Options added after runs were made, at their defaults: left out of a run's settings, so those runs resume.
ADDED_LATER = {"stop_at": None, "stop_patience": 1}
HELD_OUT_SEED = 3_000_000
N_ENVS = 8
KUKA_TASKS = ("KukaReach-v0", "KukaPushNext-v0")


# ------------------------------------------------------------------ demonstrations (numpy only)
def select_trajectories(available: int, count: int, seed: int | None) -> list[int]:
    """The trajectories a run uses: the first ``count`` without a seed, else ``count`` distinct
    ones drawn with ``numpy.random.default_rng(seed)``, in increasing order."""
    if not 1 <= count <= available:
        raise ValueError(f"asked for {count} trajectories, the file has {available}")
    if seed is None:
        return list(range(count))
    return sorted(int(i) for i in np.random.default_rng(seed).choice(available, size=count, replace=False))


def load_arrays(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a demonstration file (plain arrays only: no pickled objects are loaded)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise SystemExit(f"run_imitation: {path}: not a readable demonstration file ({exc})") from None


def subsampled_transitions(arrays: dict[str, np.ndarray], count: int, seed: int,
                           rate: int) -> dict[str, np.ndarray]:
    """``obs``, ``acts``, ``next_obs``, ``dones`` of the chosen trajectories, every ``rate``-th
    step from an offset drawn per trajectory with ``numpy.random.default_rng([seed, 1])``."""
    lengths = arrays["lengths"].astype(np.int64)
    ends = np.cumsum(lengths)
    rng = np.random.default_rng([seed, 1])
    rows = []
    for i in select_trajectories(len(lengths), count, seed):
        offset = int(rng.integers(rate)) if rate > 1 else 0
        rows.append(np.arange(ends[i] - lengths[i], ends[i])[offset::rate])
    index = np.concatenate(rows)
    last = np.zeros(int(ends[-1]), dtype=bool)
    last[ends - 1] = True
    return {"obs": arrays["observations"][index].astype(np.float32),
            "acts": arrays["actions"][index].astype(np.float32),
            "next_obs": arrays["next_observations"][index].astype(np.float32), "dones": last[index]}


def gym_id(task: str) -> str:
    """The gymnasium 0.29 task for a benchmark task (``-v5`` -> ``-v4``; the Kuka tasks registered
    by importing the simulator package)."""
    if task in KUKA_TASKS:
        sys.path.insert(0, str(ROOT / "src" / "dac_kuka_sim"))
        import dac_kuka_sim  # noqa: F401  (registers dac_kuka_sim/<task>)

        return f"dac_kuka_sim/{task}"
    return task[:-3] + "-v4" if task.endswith("-v5") else task


def run_dir(runs: Path, task: str, algo: str, seed: int, tag: str = "") -> Path:
    return runs / task / f"imitation-{algo}{'-' + tag if tag else ''}-s{seed}"


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


# ------------------------------------------------------------------------ the library's settings
def _resolve(value: Any) -> Any:
    """A tuned-settings value with its ``{"py/type": "module.Class"}`` entries imported."""
    import importlib

    if isinstance(value, dict) and set(value) == {"py/type"}:
        module, _, name = value["py/type"].rpartition(".")
        if not module.split(".")[0] in ("imitation", "stable_baselines3", "torch"):
            raise SystemExit(f"run_imitation: unexpected class {value['py/type']} in the tuned settings")
        return getattr(importlib.import_module(module), name)
    if isinstance(value, dict):
        return {k: _resolve(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_resolve(v) for v in value]
    return value


def tuned_settings(algo: str, task: str, path: Path | None = None) -> tuple[Path, dict[str, Any]]:
    """The settings of ``path`` (the library's tuned format), else the library's own for ``task``."""
    import imitation

    if path is not None:
        return path, _resolve(json.loads(path.read_text()))

    name = TUNED_NAMES.get(task.split("-")[0])
    path = Path(imitation.__file__).parent / "scripts" / "config" / "tuned_hps" / f"{algo}_seals_{name}_best_hp_eval.json"
    if name is None or not path.exists():
        raise SystemExit(f"run_imitation: imitation ships no tuned {algo} settings for {task}")
    return path, _resolve(json.loads(path.read_text()))


def _policy_kwargs(policy: dict[str, Any]) -> dict[str, Any]:
    kwargs = dict(policy.get("policy_kwargs", {}))
    if isinstance(kwargs.get("net_arch"), list) and kwargs["net_arch"] and isinstance(kwargs["net_arch"][0], dict):
        kwargs["net_arch"] = kwargs["net_arch"][0]  # the pre-1.8 Stable-Baselines3 spelling
    return kwargs


# --------------------------------------------------------------------------------- the runs
class Stop(Exception):
    """SIGINT or SIGTERM arrived: checkpoint and exit."""


_SIGNAL: list[str] = []


def _on_signal(signum, frame) -> None:  # noqa: ANN001
    _SIGNAL.append(signal.Signals(signum).name)


def evaluate(env: Any, policy: Any, episodes: int, seed: int = EVAL_SEED) -> dict[str, Any]:
    """``episodes`` noise-free episodes on reset seeds ``seed + i``; ``success_rate`` where the task
    reports success (its ``info["success"]`` at the end)."""
    returns, lengths, successes = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, steps, done, info = 0.0, 0, False, {}
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total, steps, done = total + float(reward), steps + 1, terminated or truncated
        returns.append(total)
        lengths.append(steps)
        if "success" in info:
            successes.append(bool(info["success"]))
    row = {"mean_return": float(np.mean(returns)), "std_return": float(np.std(returns)),
           "mean_length": float(np.mean(lengths)), "returns": returns}
    if successes:
        row["success_rate"] = float(np.mean(successes))
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="Hopper-v5")
    parser.add_argument("--algo", choices=ALGOS, default="gail")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=10_000_000,
                        help="env steps (BC: gradient steps); the paper's GAIL needed about 10M with PPO")
    parser.add_argument("--demos", type=int, default=4, help="expert trajectories (paper: 4)")
    parser.add_argument("--subsampling", type=int, default=20, help="keep every N-th expert step (paper: 20)")
    parser.add_argument("--eval-every", type=int, default=100_000, help="env steps (BC: gradient steps)")
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--checkpoint-every", type=int, default=200_000, help="env steps (BC: gradient steps)")
    parser.add_argument("--data", type=Path, default=DATA, help="folder of <task>.npz")
    parser.add_argument("--demo-file", type=Path, default=None, help="the demonstrations (default: --data/<task>.npz)")
    parser.add_argument("--settings", type=Path, default=None,
                        help="settings in the library's tuned format (default: its tuned ones for the task)")
    parser.add_argument("--stop-at", type=float, default=None,
                        help="end the run at its first evaluation with at least this success rate (Kuka tasks)")
    parser.add_argument("--stop-patience", type=int, default=1,
                        help="with --stop-at: a policy that reaches it is evaluated again at once on the next "
                             "stop-patience - 1 sets of --eval-episodes layouts (the k-th on reset seeds 1,000,000 "
                             "+ k * eval-episodes + i, as dac_train's --stop-confirm), and the run ends when every "
                             "one reaches it")
    parser.add_argument("--tag", default="", help="names the run directory apart (e.g. the settings compared)")
    parser.add_argument("--held-out-episodes", type=int, default=100,
                        help="a complete Kuka run's final test, on reset seeds 3,000,000 + i")
    parser.add_argument("--runs", type=Path, default=RUNS, help="folder of the run directories")
    parser.add_argument("--run-dir", type=Path, default=None,
                        help="the run's directory (default: --runs/<task>/imitation-<algo>[-<tag>]-s<seed>)")
    parser.add_argument("--status", action="store_true", help="list the runs under --runs and exit")
    args = parser.parse_args()
    if args.status:
        return status(args.runs)
    os.environ.setdefault("TQDM_DISABLE", "1")
    import torch

    torch.set_num_threads(1)
    path = args.run_dir or run_dir(args.runs, args.task, args.algo, args.seed, args.tag)
    path.mkdir(parents=True, exist_ok=True)
    demo_file = args.demo_file or args.data / f"{args.task}.npz"
    if not demo_file.exists():
        raise SystemExit(f"run_imitation: no demonstration file {demo_file} "
                         f"(python benchmarks/mujoco_experts.py export --task {args.task})")
    demos = subsampled_transitions(load_arrays(demo_file), args.demos, args.seed, args.subsampling)
    if not len(demos["obs"]):
        raise SystemExit(f"run_imitation: no demonstration step is left of {args.demos} trajectories kept every "
                         f"{args.subsampling}th step")
    result_file = path / "result.json"
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
                if k not in ("status", "data", "runs", "run_dir", "steps")
                and not (k in ADDED_LATER and v == ADDED_LATER[k])}
    if result_file.exists():
        result = json.loads(result_file.read_text())
        if result["settings"] != settings:
            raise SystemExit(f"run_imitation: {path} was started with other settings {result['settings']}")
        result["steps"] = args.steps
        result["complete"] = finished(args, result)
        result["commands"].append(_command())
    else:
        result = {"task": args.task, "gym_id": gym_id(args.task), "algo": args.algo, "seed": args.seed,
                  "steps": args.steps, "settings": settings, "demo_file": str(demo_file),
                  "demo_transitions": int(len(demos["obs"])), "x_key": "bc_steps" if args.algo == "bc" else "env_steps",
                  "commands": [_command()],
                  "versions": _versions(), "revision": _revision(), "evaluations": [], "complete": False}
    # the wall seconds of earlier sessions, which each evaluation's "seconds" (the run's so far) adds to
    args.seconds_before = result["evaluations"][-1].get("seconds", 0.0) if result["evaluations"] else 0.0
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    trainer = (train_bc if args.algo == "bc" else train_adversarial)
    try:
        policy = trainer(args, demos, path, result)
    except Stop:
        print(f"{_SIGNAL[0]}: checkpoint saved in {path}", flush=True)
        return 0
    if args.task in KUKA_TASKS and result["complete"] and "held_out" not in result:
        import gymnasium as gym

        row = evaluate(gym.make(gym_id(args.task)), policy, args.held_out_episodes, HELD_OUT_SEED)
        result["held_out"] = {"episodes": args.held_out_episodes, "seed": HELD_OUT_SEED,
                              **{k: v for k, v in row.items() if k != "returns"}}
        _write_json(path / "result.json", result)
        print(f"held-out success {row['success_rate']:.2f} on {args.held_out_episodes} layouts", flush=True)
    return 0


def _command() -> str:
    return " ".join([".venv-imitation/bin/python benchmarks/imitation/run_imitation.py", *sys.argv[1:]])


def _versions() -> dict[str, str]:
    from importlib import metadata

    return {p: metadata.version(p) for p in ("imitation", "stable-baselines3", "gymnasium", "mujoco", "torch")}


def _revision() -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip() or "unknown"


def finished(args: argparse.Namespace, result: dict[str, Any]) -> bool:
    """Whether the run is done: its last evaluation is at ``--steps``, or its policy reached
    ``--stop-at`` on ``--stop-patience`` sets of layouts (the last row its last confirmation)."""
    if not result["evaluations"]:
        return False
    last = result["evaluations"][-1]
    return last[result["x_key"]] >= args.steps or (
        args.stop_at is not None and last.get("success_rate", 0.0) >= args.stop_at
        and last.get("confirms", 0) == args.stop_patience - 1)


def confirm(args: argparse.Namespace, result: dict[str, Any], evaluate_on: Callable[[int, int], None]) -> None:
    """After an evaluation that reached ``--stop-at``: the same policy on the next sets of layouts,
    ``evaluate_on(seed, k)`` each (recording its row with ``confirms`` k), until one falls short or it held."""
    k = 0
    while (args.stop_at is not None and k < args.stop_patience - 1
           and result["evaluations"][-1].get("success_rate", 0.0) >= args.stop_at):
        k += 1
        evaluate_on(EVAL_SEED + k * args.eval_episodes, k)


def _record(args: argparse.Namespace, path: Path, result: dict[str, Any], x: int, row: dict[str, Any],
            started: float, done_before: int) -> None:
    result["evaluations"].append({result["x_key"]: x, **row,
                                  "seconds": round(args.seconds_before + time.time() - started, 1)})
    result["complete"] = finished(args, result)
    _write_json(path / "result.json", result)
    rate = (x - done_before) / max(1e-9, time.time() - started)
    success = f", success {row['success_rate']:.2f}" if "success_rate" in row else ""
    print(f"{args.task} {args.algo} seed {args.seed}: {x:>9d} {result['x_key'].replace('_', ' ')}, return "
          f"{row['mean_return']:8.1f}{success} ({rate:.0f}/s this session)", flush=True)


def train_adversarial(args: argparse.Namespace, demos: dict[str, np.ndarray], path: Path,
                      result: dict[str, Any]) -> None:
    import gymnasium as gym
    import torch
    from imitation.algorithms.adversarial.airl import AIRL
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.data import types
    from imitation.data.wrappers import RolloutInfoWrapper
    from imitation.rewards.reward_nets import NormalizedRewardNet
    from imitation.util import logger as imit_logger
    from imitation.util import networks
    from imitation.util.util import make_vec_env
    from stable_baselines3 import PPO

    tuned_path, tuned = tuned_settings(args.algo, args.task, args.settings)
    result.setdefault("tuned_settings", str(tuned_path.name))
    rng = np.random.default_rng(args.seed)
    venv = make_vec_env(gym_id(args.task), rng=rng, n_envs=N_ENVS,
                        post_wrappers=[lambda env, _: RolloutInfoWrapper(env)])
    eval_env = gym.make(gym_id(args.task))
    if (np.abs(eval_env.action_space.low) != 1).any() or (np.abs(eval_env.action_space.high) != 1).any():
        raise SystemExit(f"run_imitation: {gym_id(args.task)}'s actions are not in [-1, 1] like the demonstrations'")
    rl = tuned["rl"]
    learner = PPO(env=venv, policy=tuned["policy"]["policy_cls"], policy_kwargs=_policy_kwargs(tuned["policy"]),
                  n_steps=rl["batch_size"] // N_ENVS, seed=args.seed, device="cpu", **rl["rl_kwargs"])
    reward = tuned["reward"]
    reward_net = reward["net_cls"](venv.observation_space, venv.action_space, **reward.get("net_kwargs", {}))
    if reward.get("normalize_output_layer") is not None:
        reward_net = NormalizedRewardNet(reward_net, reward["normalize_output_layer"])
    algo_kwargs = dict(tuned["algorithm_kwargs"])
    algo_kwargs["demo_batch_size"] = min(algo_kwargs["demo_batch_size"], len(demos["obs"]))
    algo_kwargs["gen_replay_buffer_capacity"] = max(algo_kwargs.get("gen_replay_buffer_capacity") or 0,
                                                    algo_kwargs["demo_batch_size"])
    result.setdefault("algorithm_kwargs", algo_kwargs)
    transitions = types.Transitions(obs=demos["obs"], acts=demos["acts"], next_obs=demos["next_obs"],
                                    dones=demos["dones"], infos=np.array([{}] * len(demos["obs"])))
    cls = GAIL if args.algo == "gail" else AIRL
    trainer = cls(demonstrations=transitions, venv=venv, gen_algo=learner, reward_net=reward_net,
                  allow_variable_horizon=True, log_dir=str(path / "log"),
                  custom_logger=imit_logger.configure(path / "log", ["csv"]), **algo_kwargs)
    checkpoint = path / "checkpoint.pt"
    if checkpoint.exists():
        state = torch.load(checkpoint, weights_only=True)
        learner.policy.load_state_dict(state["policy"])
        learner.policy.optimizer.load_state_dict(state["policy_optimizer"])
        reward_net.load_state_dict(state["reward_net"])
        trainer._disc_opt.load_state_dict(state["disc_optimizer"])
        learner.num_timesteps = int(state["env_steps"])
        print(f"resuming {path} at {learner.num_timesteps} env steps", flush=True)

    def save() -> None:
        tmp = checkpoint.with_suffix(".tmp")
        torch.save({"policy": learner.policy.state_dict(), "policy_optimizer": learner.policy.optimizer.state_dict(),
                    "reward_net": reward_net.state_dict(), "disc_optimizer": trainer._disc_opt.state_dict(),
                    "env_steps": learner.num_timesteps}, tmp)
        tmp.replace(checkpoint)

    started, done_before = time.time(), learner.num_timesteps
    if not result["evaluations"]:
        _record(args, path, result, 0, evaluate(eval_env, learner, args.eval_episodes), started, done_before)
    next_eval = (learner.num_timesteps // args.eval_every + 1) * args.eval_every
    next_checkpoint = (learner.num_timesteps // args.checkpoint_every + 1) * args.checkpoint_every
    try:
        while learner.num_timesteps < args.steps and not finished(args, result):
            trainer.train_gen(trainer.gen_train_timesteps)   # one round, as AdversarialTrainer.train runs it
            for _ in range(trainer.n_disc_updates_per_round):
                with networks.training(trainer.reward_train):   # training mode: the running norms update
                    trainer.train_disc()
            trainer.logger.dump(trainer._global_step)
            steps = learner.num_timesteps
            if steps >= next_eval or steps >= args.steps:
                _record(args, path, result, steps, evaluate(eval_env, learner, args.eval_episodes), started,
                        done_before)
                confirm(args, result, lambda seed, k: _record(
                    args, path, result, steps, {**evaluate(eval_env, learner, args.eval_episodes, seed), "confirms": k},
                    started, done_before))
                next_eval = (steps // args.eval_every + 1) * args.eval_every
            if steps >= next_checkpoint or result["complete"]:
                save()
                next_checkpoint = (steps // args.checkpoint_every + 1) * args.checkpoint_every
            if _SIGNAL:
                raise Stop
    except Stop:
        save()
        raise
    return learner


def train_bc(args: argparse.Namespace, demos: dict[str, np.ndarray], path: Path, result: dict[str, Any]) -> None:
    import gymnasium as gym
    import torch
    from imitation.algorithms import bc
    from imitation.data import types
    from imitation.util import logger as imit_logger

    tuned_path, tuned = tuned_settings("bc", args.task, args.settings)
    result.setdefault("tuned_settings", str(tuned_path.name))
    eval_env = gym.make(gym_id(args.task))
    torch.manual_seed(args.seed)
    settings, policy_spec = tuned["bc"], tuned["policy"]
    lr = settings["optimizer_kwargs"]["lr"]
    policy = policy_spec["policy_cls"](eval_env.observation_space, eval_env.action_space, lambda _: lr,
                                       **_policy_kwargs(policy_spec))
    transitions = types.Transitions(obs=demos["obs"], acts=demos["acts"], next_obs=demos["next_obs"],
                                    dones=demos["dones"], infos=np.array([{}] * len(demos["obs"])))
    trainer = bc.BC(observation_space=eval_env.observation_space, action_space=eval_env.action_space,
                    rng=np.random.default_rng(args.seed), policy=policy, demonstrations=transitions,
                    batch_size=min(settings["batch_size"], len(demos["obs"])),
                    optimizer_cls=settings["optimizer_cls"], optimizer_kwargs=settings["optimizer_kwargs"],
                    l2_weight=settings["l2_weight"], device="cpu",
                    custom_logger=imit_logger.configure(path / "log", ["csv"]))
    checkpoint = path / "checkpoint.pt"
    steps = 0
    if checkpoint.exists():
        state = torch.load(checkpoint, weights_only=True)
        trainer.policy.load_state_dict(state["policy"])
        trainer.optimizer.load_state_dict(state["optimizer"])
        steps = int(state["bc_steps"])

    def save() -> None:
        tmp = checkpoint.with_suffix(".tmp")
        torch.save({"policy": trainer.policy.state_dict(), "optimizer": trainer.optimizer.state_dict(),
                    "bc_steps": steps}, tmp)
        tmp.replace(checkpoint)

    started, done_before = time.time(), steps
    if not result["evaluations"]:
        _record(args, path, result, 0, evaluate(eval_env, trainer.policy, args.eval_episodes), started, 0)
    while steps < args.steps:
        chunk = min((steps // args.eval_every + 1) * args.eval_every, args.steps) - steps
        trainer.train(n_batches=chunk, progress_bar=False, log_interval=max(chunk, 1))
        steps += chunk
        save()
        _record(args, path, result, steps, evaluate(eval_env, trainer.policy, args.eval_episodes), started,
                done_before)
        if _SIGNAL:
            raise Stop
    return trainer.policy


def status(runs: Path) -> int:
    for result_file in sorted(runs.glob("*/imitation-*/result.json")):
        r = json.loads(result_file.read_text())
        last = r["evaluations"][-1] if r["evaluations"] else None
        done = "complete" if r.get("complete") else "partial"
        print(f"{result_file.parent.parent.name:<16} {result_file.parent.name:<22} {done:<8} "
              + (f"{last[r['x_key']]:>9d} / {r['steps']} {r['x_key'].replace('_', ' ')}, last return "
                 f"{last['mean_return']:.1f}" if last else "no evaluation"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
