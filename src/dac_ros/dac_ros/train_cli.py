"""``dac_train``: train DAC (or a variant, TD3 or BC) in-process, without ROS transport.

    ros2 run dac_ros dac_train                      # Kuka-Reach, 20 scripted demos, DAC, runs/<timestamp>
    ros2 run dac_ros dac_train --algo gail --seed 1 --steps 30000
    ros2 run dac_ros dac_train --task Pendulum-v1 --algo td3
    ros2 run dac_ros dac_train --demo-source bags/ --preset teleop   # from people's demonstrations
    ros2 run dac_ros dac_train --resume runs/20250101-120000-KukaReach-v0-dac-s0 --steps 40000

A run directory holds ``config.json`` (the resolved settings), ``metrics.jsonl``
(one JSON object per training episode and per evaluation), ``curve.png`` (the
evaluation curve), and ``checkpoints/latest.pt`` (agent, optimisers, buffers,
counters; tensors and plain containers only, loadable with
``torch.load(..., weights_only=True)``). SIGINT (Ctrl-C) and SIGTERM save a checkpoint
and exit 0 (a second signal while it is written is ignored); a resume continues the metrics from that
checkpoint. Bad flags, files or folders: one line on stderr, exit 1
(``DAC_ROS_DEBUG=1`` for the traceback).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

from dac_ros.core.device import THREADS_HELP, cpu_threads
from dac_ros.exits import USER_ERRORS, StopRequest, report
from dac_ros.run_dir import Run, next_checkpoint_step
from dac_ros.tasks import KUKA_PREFIX, TOY_TASK, env_dims, load_demonstrations, make_env, train_seed


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived: stop at this step, keep the work."""


def build_parser(preset_name: str = "paper") -> argparse.ArgumentParser:
    """The flags, their defaults the agent's settings under ``preset_name`` (the paper's by default)."""
    from dac_ros.core.config import PRESET_HELP, PRESETS, VARIANT_HELP, AgentConfig, preset
    from dac_ros.core.training import LoopConfig

    agent = preset(preset_name)  # the flags' defaults are the agent's
    td3, disc = agent.td3, agent.discriminator
    p = argparse.ArgumentParser(prog="dac_train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    task = p.add_argument_group("task and demonstrations")
    task.add_argument("--task", default="KukaReach-v0",
                      help="KukaReach-v0 / KukaPushNext-v0 (dac_kuka_sim), 'point-reach' (a toy task), "
                           "or any gymnasium id (e.g. Pendulum-v1, Hopper-v5; actions rescaled to [-1, 1])")
    task.add_argument("--env-kwargs", default="{}", help="JSON object of keyword arguments for the environment")
    task.add_argument("--demos", type=int, default=20, help="number of demonstration episodes")
    task.add_argument("--demo-source", default="scripted",
                      help="'scripted' (the task's scripted expert); recorded bags (a bag, a session directory "
                           "or a glob; successful episodes of --task); or a .pt file of episodes saved with "
                           "torch.save (a list of dicts with observations/actions/next_observations/"
                           "terminated/truncated)")
    task.add_argument("--demo-noise", type=float, default=0.1,
                      help="std of the Gaussian action noise of the scripted expert (noisy demonstrations)")
    task.add_argument("--demo-seed", type=int, default=None, help="seed of the demonstrations (default: --seed)")
    task.add_argument("--subsampling", type=int, default=None,
                      help="keep every N-th expert step (default: 1 for the Kuka and toy tasks, as the paper "
                           "did for Kuka; 20 otherwise, the paper's MuJoCo setting)")
    task.add_argument("--keep-idle", action="store_true",
                      help="keep demonstration steps with a zero action (teleoperation pauses; dropped by default)")
    task.add_argument("--idle-action", type=float, default=agent.idle_action,
                      help=AgentConfig.__dataclass_fields__["idle_action"].metadata["help"])

    algo = p.add_argument_group("algorithm")
    algo.add_argument("--algo", default="dac", choices=sorted(VARIANT_HELP),
                      help="; ".join(f"{k}: {v}" for k, v in VARIANT_HELP.items()))
    algo.add_argument("--seed", type=int, default=0, help="seed of the agent and the training episodes")
    algo.add_argument("--preset", default=preset_name, choices=sorted(PRESETS),
                      help="named agent settings for a kind of demonstrations, as defaults: the flags and --set "
                           "still apply on top; " + "; ".join(f"{k}: {v}" for k, v in PRESET_HELP.items()))
    algo.add_argument("--absorbing-weight", type=float, default=agent.expert_absorbing_weight,
                      help=AgentConfig.__dataclass_fields__["expert_absorbing_weight"].metadata["help"])
    algo.add_argument("--critic-layer-norm", action="store_true",
                      help="layer normalisation before every hidden ReLU of the critics (bounds Q's "
                           "extrapolation; off in the paper)")
    algo.add_argument("--gamma", type=float, default=td3.gamma,
                      help=f"discount factor (paper: {td3.gamma}; Kuka-PushNext learns with 0.95, see the benchmark report)")
    algo.add_argument("--normalize-obs", action="store_true",
                      help="standardise observations with the expert's statistics")
    algo.add_argument("--schedule", choices=["episode", "step"], default=agent.schedule,
                      help="updates after each episode (paper) or per environment step")
    algo.add_argument("--updates-per-step", type=float, default=agent.updates_per_step, help="updates per env step (--schedule step)")
    algo.add_argument("--start-steps", type=int, default=agent.start_steps, help="random-action warm-up steps")
    algo.add_argument("--disc-lr", type=float, default=disc.lr, help="discriminator learning rate")
    algo.add_argument("--disc-hidden", default=",".join(map(str, disc.hidden)), help="discriminator hidden sizes, comma separated")
    algo.add_argument("--gradient-penalty", type=float, default=disc.gradient_penalty,
                      help="gradient-penalty weight lambda")
    algo.add_argument("--hidden", default=",".join(map(str, td3.actor_hidden)), help="actor and critic hidden sizes, comma separated")
    algo.add_argument("--set", action="append", default=[], metavar="agent.NAME=VALUE",
                      help="any agent setting by its dac_learner parameter name, its value as JSON (or a bare "
                           "string): e.g. --set agent.td3.actor_warmup_updates=250 --set agent.td3.actor_hidden="
                           "[256,256]; the README's dac_learner table lists every one. Applied after the flags "
                           "above; repeatable")

    run = p.add_argument_group("run")
    run.add_argument("--steps", type=int, default=None,
                     help="environment steps to train for (BC: gradient steps); default 20000, or the "
                          "resumed run's")
    run.add_argument("--eval-every", type=int, default=1000, help="env steps between evaluations")
    run.add_argument("--dense-eval-every", type=int, default=250, help="env steps between early evaluations")
    run.add_argument("--dense-eval-until", type=int, default=5000, help="evaluate densely until this step")
    run.add_argument("--eval-episodes", type=int, default=50, help="episodes per evaluation (no exploration)")
    loop_help = LoopConfig.__dataclass_fields__
    run.add_argument("--stop-at-success", type=float, default=LoopConfig.stop_at_success,
                     help=loop_help["stop_at_success"].metadata["help"])
    run.add_argument("--stop-patience", type=int, default=LoopConfig.stop_patience,
                     help=loop_help["stop_patience"].metadata["help"])
    run.add_argument("--stop-confirm", action="store_true", help=loop_help["stop_confirm"].metadata["help"])
    run.add_argument("--eval-give-up", action="store_true", help=loop_help["eval_give_up"].metadata["help"])
    run.add_argument("--run-dir", default=None, help="run directory (default runs/<timestamp>-<task>-<algo>-s<seed>)")
    run.add_argument("--resume", default=None, metavar="RUN_DIR",
                     help="continue the run in RUN_DIR from its latest checkpoint (its settings are kept)")
    run.add_argument("--checkpoint-every", type=int, default=5000, help="env steps between checkpoints")
    run.add_argument("--threads", type=int, default=1, help=THREADS_HELP)
    run.add_argument("--device", default=agent.device, help=AgentConfig.__dataclass_fields__["device"].metadata["help"]
                     + " (DAC and its variants; bc runs on the CPU)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line, read with the defaults of the ``--preset`` it names."""
    from dac_ros.core.config import PRESETS

    first = argparse.ArgumentParser(add_help=False)
    first.add_argument("--preset", default="paper")
    name = first.parse_known_args(argv)[0].preset
    return build_parser(name if name in PRESETS else "paper").parse_args(argv)   # a bad name: the usage error


def resolve_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The run's settings as plain JSON (what config.json stores)."""
    from dac_ros.core.config import VARIANTS, BCConfig, preset, variant
    from dac_ros.core.training import LoopConfig
    from dac_ros.ros_params import dataclass_from_params

    hidden = tuple(int(h) for h in args.hidden.split(","))
    subsampling = args.subsampling
    if subsampling is None:
        subsampling = 1 if (args.task.startswith(KUKA_PREFIX) or args.task == TOY_TASK) else 20
    settings: dict[str, Any] = {
        "task": args.task, "env_kwargs": json.loads(args.env_kwargs), "algo": args.algo, "seed": args.seed,
        "demos": {"count": args.demos, "source": args.demo_source, "noise": args.demo_noise,
                  "seed": args.seed if args.demo_seed is None else args.demo_seed, "subsampling": subsampling},
        "loop": LoopConfig(total_steps=20_000 if args.steps is None else args.steps, eval_every=args.eval_every,
                           dense_eval_every=args.dense_eval_every, dense_eval_until=args.dense_eval_until,
                           eval_episodes=args.eval_episodes, train_seed=train_seed(args.seed),
                           stop_at_success=args.stop_at_success, stop_patience=args.stop_patience,
                           stop_confirm=args.stop_confirm, eval_give_up=args.eval_give_up).__dict__,
        "checkpoint_every": args.checkpoint_every, "preset": args.preset,
    }
    if args.algo == "bc":
        if args.set:
            raise ValueError(f"--set {args.set[0]}: bc has no agent settings")
        if args.preset != "paper":
            raise ValueError(f"--preset {args.preset}: bc has no agent settings")
        settings["bc"] = BCConfig(hidden=hidden, normalize_observations=args.normalize_obs).__dict__
    else:
        assert args.algo in VARIANTS
        base = preset(args.preset)
        base = dataclasses.replace(
            base, subsampling=subsampling, normalize_observations=args.normalize_obs,
            keep_idle_expert_steps=args.keep_idle, idle_action=args.idle_action,
            expert_absorbing_weight=args.absorbing_weight, start_steps=args.start_steps, schedule=args.schedule,
            updates_per_step=args.updates_per_step, device=args.device,
            td3=dataclasses.replace(base.td3, actor_hidden=hidden, critic_hidden=hidden,
                                    critic_layer_norm=args.critic_layer_norm or base.td3.critic_layer_norm,
                                    gamma=args.gamma),
            discriminator=dataclasses.replace(base.discriminator,
                                              hidden=tuple(int(h) for h in args.disc_hidden.split(",")),
                                              lr=args.disc_lr, gradient_penalty=args.gradient_penalty))
        base = dataclass_from_params(base, "agent", agent_overrides(args.set))
        settings["agent"] = variant(args.algo, base).to_dict()
    return settings


def agent_overrides(items: list[str]) -> dict[str, Any]:
    """``--set agent.NAME=VALUE`` items as ``{name: value}``, each checked as the node checks its parameter;
    raises ValueError naming a bad one."""
    from dac_ros.core.config import VARIANT_FIELDS, AgentConfig
    from dac_ros.ros_params import checked, dataclass_params

    known = {p.name: p for p in dataclass_params("agent", AgentConfig(), skip=VARIANT_FIELDS)}
    values: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in known:
            raise ValueError(f"--set {item}: expected agent.NAME=VALUE with NAME one of the dac_learner agent "
                             f"parameters ({', '.join(sorted(known))}); --algo sets the reward and absorbing states")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text   # a bare string: --set agent.device=cpu
        values[name] = checked(known[name], value)
    return values


# ------------------------------------------------------------------- the run
def default_run_dir(settings: dict[str, Any]) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{stamp}-{settings['task']}-{settings['algo']}-s{settings['seed']}"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``dac_train``; returns the exit status (0 after a signal, once the checkpoint is saved)."""
    stop = StopRequest(interrupt=Interrupted).install()
    try:
        return _main(argv, stop)
    finally:
        stop.uninstall()


def _main(argv: list[str] | None, stop: StopRequest) -> int:
    args = parse_args(argv)
    state: dict[str, Any] = {}
    try:
        return _train(args, state, stop)
    except Interrupted:
        agent, run = state.get("agent"), state.get("run")
        if agent is None or run is None:
            print(f"\ndac_train: {stop.signal} before training started; nothing to save", file=sys.stderr)
            return 0
        path = run.save(agent)
        try:
            run.plot(state.get("title", ""))
        except Exception:  # noqa: BLE001 - the checkpoint matters, the picture does not
            pass
        print(f"\ndac_train: {stop.signal}; checkpoint of {agent.env_steps} env steps saved to {path}",
              file=sys.stderr)
        return 0
    except USER_ERRORS as error:
        return report("dac_train", error)


def _train(args: argparse.Namespace, state: dict[str, Any], stop: StopRequest) -> int:
    import torch

    from dac_ros.core.agent import DACAgent
    from dac_ros.core.bc import BCAgent
    from dac_ros.core.config import AgentConfig, BCConfig
    from dac_ros.core.training import LoopConfig, TrainingLoop, early_stop_note, target_held, train_bc
    from dac_ros.settings import problems, tuple_fields

    torch.set_num_threads(cpu_threads(args.threads))
    if args.resume:
        run, checkpoint = Run.open(args.resume, resume=True)
        settings = run.settings()
        if args.steps is not None:
            settings["loop"]["total_steps"] = args.steps
        if "agent" in settings:
            settings["agent"]["device"] = args.device   # where it runs now, not where it ran before
    else:
        settings, checkpoint = resolve_settings(args), None
        run = Run(Path(args.run_dir) if args.run_dir else default_run_dir(settings))
        if run.latest.exists():
            raise FileExistsError(f"{run.path}: holds a run already; continue it with --resume {run.path}")
    loop_cfg = LoopConfig(**settings["loop"])
    agent_cfg = AgentConfig.from_dict(settings["agent"]) if "agent" in settings else None
    bad = problems(loop_cfg) + (problems(agent_cfg) if agent_cfg is not None else [])
    if agent_cfg is not None and not bad:
        from dac_ros.core.device import resolve_device

        try:
            resolve_device(agent_cfg.device)   # before anything is loaded: this machine has the device
        except ValueError as error:
            bad.append(str(error))
    if settings["algo"] == "bc" and args.device != "cpu":
        bad.append(f"--device {args.device}: bc runs on the CPU")
    if settings["checkpoint_every"] <= 0:
        bad.append(f"checkpoint_every = {settings['checkpoint_every']}: must be > 0")
    if bad:
        raise ValueError("bad settings: " + "; ".join(bad))
    title = f"{settings['task']} {settings['algo']} seed {settings['seed']}"

    env_kwargs = settings["env_kwargs"]
    eval_env = make_env(settings["task"], env_kwargs)
    demos_cfg = settings["demos"]
    obs_dim, act_dim = env_dims(eval_env)
    algo = settings["algo"]
    needs_demos = algo != "td3" and checkpoint is None
    demos = load_demonstrations(settings["task"], demos_cfg["source"], demos_cfg["count"], demos_cfg["noise"],
                                demos_cfg["seed"], env_kwargs) if needs_demos else None
    if needs_demos and not demos:
        raise ValueError(f"no demonstrations of {settings['task']} in {demos_cfg['source']}")
    if demos:
        lengths = [len(d) for d in demos]
        success = sum(bool(d.metadata.get("success", d.terminated)) for d in demos)
        print(f"dac_train: {len(demos)} demonstrations, {sum(lengths)} steps (mean length "
              f"{sum(lengths) / len(lengths):.1f}), {success} successful", file=sys.stderr)

    if algo == "bc":
        agent = BCAgent.from_state_dict(checkpoint) if checkpoint is not None else BCAgent(
            obs_dim, act_dim, BCConfig(**tuple_fields(settings["bc"])), demos,
            subsampling=demos_cfg["subsampling"], seed=settings["seed"])
    elif checkpoint is not None:
        agent = DACAgent.from_state_dict(checkpoint, device=args.device)
        agent.end_episode()  # an episode in progress at the checkpoint is not continued
    else:
        agent = DACAgent(obs_dim, act_dim, agent_cfg, demos, settings["seed"])
    if checkpoint is None:  # everything is in place: only now does the run directory appear
        run, _ = Run.open(run.path, settings, resume=False)
    else:
        run.write_settings(settings)
    state.update(run=run, agent=agent, title=title)
    print(f"dac_train: run directory {run.path}" + (f" (resumed at {agent.env_steps if algo != 'bc' else agent.steps}"
          " steps)" if checkpoint is not None else ""), file=sys.stderr)

    progress = _progress_bar(loop_cfg.total_steps, disabled=args.no_progress)
    evaluations = run.evaluations()
    last_eval: dict[str, Any] = dict(evaluations[-1]) if evaluations else {}

    def on_eval(row: dict[str, Any]) -> None:
        last_eval.update(row)
        run.record_evaluation(agent, row)
        progress.set_postfix(success=f"{row['success_rate']:.2f}", ret=f"{row['mean_return']:.1f}")

    def on_progress(n: int) -> None:
        progress.update(n - progress.n)
        if stop.signal is not None:   # the handler's own raise was swallowed (a __del__, a library's except)
            raise Interrupted(stop.signal)

    if algo == "bc":
        progress.update(agent.steps)
        new_rows = train_bc(agent, eval_env, loop_cfg, on_eval=on_eval, on_progress=on_progress,
                            earlier_evaluations=evaluations)
    else:
        env = make_env(settings["task"], env_kwargs)
        progress.update(agent.env_steps)
        next_checkpoint = [next_checkpoint_step(agent.env_steps, settings["checkpoint_every"])]

        def on_episode(row: dict[str, Any]) -> None:
            run.log("episode", row)
            if "logit_spread" in row:
                progress.set_postfix(success=f"{last_eval.get('success_rate', 0):.2f}",
                                     spread=f"{row['logit_spread']:.2f}", q=f"{row.get('q', 0):.1f}")

        def on_boundary() -> None:
            if agent.env_steps >= next_checkpoint[0]:
                run.save(agent)
                run.plot(title)
                next_checkpoint[0] = next_checkpoint_step(agent.env_steps, settings["checkpoint_every"])

        new_rows = TrainingLoop(agent, env, eval_env, loop_cfg, on_episode=on_episode, on_eval=on_eval,
                                on_progress=on_progress, on_boundary=on_boundary,
                                earlier_evaluations=evaluations).run()
    progress.close()
    path = run.save(agent)
    run.plot(title)
    final = f"success {last_eval['success_rate']:.2f}, return {last_eval['mean_return']:.2f}" if last_eval else ""
    if target_held(evaluations + new_rows, loop_cfg):
        final += f" ({early_stop_note(loop_cfg)})"
    print(f"dac_train: done; {final}; checkpoint {path}", file=sys.stderr)
    return 0


def _progress_bar(total: int, disabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="step", dynamic_ncols=True, disable=disabled, desc="env steps")


if __name__ == "__main__":
    sys.exit(main())
