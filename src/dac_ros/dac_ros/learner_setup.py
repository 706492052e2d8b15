"""What a ``dac_learner`` run starts from, free of ROS: its run directory, agent and demonstrations.

- :func:`open_training`: the run directory's one "resume or create" (:mod:`dac_ros.run_dir`,
  as ``dac_train`` uses it): a directory with a checkpoint is resumed, agent settings
  included; otherwise a new agent is made from the demonstrations (bags, the scripted
  expert, or none yet when they are to arrive live), and only then does the directory
  appear.
- :func:`open_deployment`: the agent of a checkpoint (``best.pt``, else ``latest.pt``).
- :class:`RunKeeper`: what a training run writes as it goes (evaluations, checkpoints, the curve);
  :func:`status_numbers`: what ``training_status`` says.
- :class:`LiveDemonstrations`: demonstration steps from a topic, checked, assembled into
  episodes and handed to the agent.

Errors are ordinary exceptions whose message says what to change; the node turns them
into its one-line exit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from dac_ros.core.config import PRESETS, VARIANT_FIELDS, AgentConfig, preset, variant
from dac_ros.core.training import LoopConfig
from dac_ros.learner import LearnerSettings, OnlineConfig, OnlineLearner
from dac_ros.liveness import LivenessConfig
from dac_ros.ros_params import Param, ParameterError, dataclass_from_params, dataclass_params
from dac_ros.run_dir import next_checkpoint_step
from dac_ros.settings import problems
from dac_ros.tasks import train_seed
from dac_ros.transitions import EpisodeAssembler, StepCheck, TransitionRules


def demonstrations(s: LearnerSettings) -> list:
    """The run's demonstrations from its settings (none when they are to arrive live)."""
    from dac_ros.tasks import load_demonstrations

    if s.scripted_demos > 0:  # the same scripted demonstrations as dac_train's
        return load_demonstrations(s.task, "scripted", s.scripted_demos, s.scripted_demo_noise, s.seed)
    paths = [d for d in s.demos if d]
    if s.live_demos > 0:
        if paths:
            raise ParameterError("parameters demos and live_demos: give one source of demonstrations")
        return []
    if not paths:
        raise ParameterError("train mode needs demonstrations: set demos (bags), scripted_demos or live_demos")
    demos = load_demonstrations(s.task, paths)
    if not demos:
        raise ValueError(f"no successful complete {s.task} episodes in {', '.join(paths)}")
    return demos


def open_training(plan: "LearnerPlan", say: Callable[[str], None]) -> tuple[Any, Any, OnlineLearner]:
    """(agent, run, learner) for training in the run directory: resumed from its latest checkpoint if it has one."""
    from dac_ros.core.agent import DACAgent
    from dac_ros.run_dir import Run

    s, check = plan.settings, plan.check
    run = Run(Path(s.run_dir).expanduser())
    if run.latest.exists():
        run, checkpoint = Run.open(run.path, resume=True)
        agent = DACAgent.from_state_dict(checkpoint, device=plan.agent.device)   # where it runs now
        agent.end_episode()  # the episode in progress at the checkpoint is not continued
        say(f"resuming {run.latest} at {agent.env_steps} env steps (agent settings from it)")
    else:
        demos = demonstrations(s)
        agent = DACAgent(check.obs_dim, check.act_dim, plan.agent, demos, seed=s.seed)
        run, _ = Run.open(run.path, resume=False)   # everything is in place: only now does the directory appear
        if demos:
            say(f"{len(demos)} demonstrations, {sum(len(d) for d in demos)} steps")
    run.write_settings(plan.record())
    learner = OnlineLearner(agent, plan.sims, check, plan.online)
    learner.restore_evaluations(run.evaluations())
    return agent, run, learner


def open_deployment(plan: "LearnerPlan") -> tuple[Any, Path]:
    """The agent to deploy (on the plan's ``agent.device``) and the checkpoint it came from."""
    from dac_ros.core.agent import DACAgent
    from dac_ros.run_dir import Run, load_checkpoint

    s = plan.settings
    run = Run(Path(s.run_dir).expanduser())
    path = Path(s.checkpoint) if s.checkpoint else (run.best if run.best.exists() else run.latest)
    return DACAgent.from_state_dict(load_checkpoint(path), device=plan.agent.device), path


class RunKeeper:
    """What a training run writes as it goes: each new evaluation into the metrics (``best.pt`` when it
    beats every earlier one), a checkpoint every ``checkpoint_every`` env steps, on a stop and at the
    end, each with the learning curve. Its methods return the lines to log."""

    def __init__(self, run: Any, agent: Any, learner: OnlineLearner, s: LearnerSettings):
        self.run, self.agent, self.learner, self.s = run, agent, learner, s
        self.last_stats: dict[str, float] = {}    # the latest updates' statistics (checkpoint rows, the status)
        self.next_checkpoint = next_checkpoint_step(agent.env_steps, s.checkpoint_every)

    def take_evaluations(self) -> list[str]:
        lines = []
        for row in self.learner.evaluation.new_rows:
            self.run.record_evaluation(self.agent, row)
            lines.append(f"evaluation at {row['env_steps']} env steps: success {row['success_rate']:.2f}, "
                         f"return {row['mean_return']:.2f}" + (" (policy unchanged: repeated)" if row.get("repeated") else ""))
        self.learner.evaluation.new_rows.clear()
        return lines

    def save_if_due(self) -> list[str]:
        return [self.save()] if self.agent.env_steps >= self.next_checkpoint else []

    def save(self) -> str:
        path = self.run.save(self.agent, {"path": str(self.run.latest), **self.last_stats})
        self.next_checkpoint = next_checkpoint_step(self.agent.env_steps, self.s.checkpoint_every)
        self.run.plot(f"{self.s.task} {self.s.algo} seed {self.s.seed} (dac_learner)")
        return f"checkpoint of {self.agent.env_steps} env steps: {path}"


def status_numbers(agent: Any, learner: OnlineLearner | None, last_stats: dict[str, float],
                   demo_rejected: dict[str, int]) -> tuple[dict[str, float], dict[str, float]]:
    """The ``training_status`` fields (env steps, gradient updates, the latest evaluation) and its named
    statistics (the latest updates' figures, what was refused and aborted), in either mode."""
    evaluations = learner.evaluation.rows if learner is not None else []
    fields = {"env_steps": int(agent.env_steps), "gradient_updates": int(agent.td3_steps),
              "eval_success_rate": float(evaluations[-1]["success_rate"]) if evaluations else math.nan,
              "eval_env_steps": int(evaluations[-1]["env_steps"]) if evaluations else 0}
    counts = learner.counts() if learner is not None else {}
    counts.update({f"rejected_demo_{k}": v for k, v in demo_rejected.items()})
    statistics = {k: float(v) for k, v in sorted({**last_stats, **counts}.items()) if isinstance(v, (int, float))}
    return fields, statistics


class LiveDemonstrations:
    """Demonstration steps from a topic, checked and assembled into episodes for ``agent``.

    Until ``wanted`` episodes have arrived they are held, then added at once, as loading files
    does (the agent has no expert buffer until then, and training waits for it); later ones
    are added one by one."""

    def __init__(self, check: StepCheck, wanted: int):
        self.assembler = EpisodeAssembler(check)
        self.wanted = int(wanted)
        self.waiting: list = []

    @property
    def rejected(self):
        return self.assembler.rejected

    def add(self, agent: Any, episode_id: int, step: int, obs: Any, action: Any, next_obs: Any, terminated: bool,
            truncated: bool, reward: float, frame: str | None) -> str | None:
        """One step; a line for the log when it completed an episode. Raises Rejected for a bad step."""
        episode = self.assembler.add(episode_id, step, obs, action, next_obs, terminated, truncated, reward,
                                     frame=frame)
        if episode is None:
            return None
        if agent.expert is None:
            self.waiting.append(episode)
            line = f"live demonstration {len(self.waiting)}/{self.wanted}: {len(episode)} steps"
            if len(self.waiting) >= self.wanted:
                agent.add_expert_episodes(self.waiting)
                self.waiting = []
            return line
        try:
            agent.add_expert_episodes([episode])
        except ValueError as error:   # nothing of it is left to learn from (subsampled away)
            return f"skipped a live demonstration of {len(episode)} steps: {error}"
        return f"added a live demonstration of {len(episode)} steps"


#: The agent's settings (``dac_ros.core.config.AgentConfig``) as ``agent.<field>``, ``agent.td3.<field>`` and
#: ``agent.discriminator.<field>``, with subsampling 1 (the paper's Kuka setting); the reward form, absorbing
#: states and the discriminator's kind come from ``algo``.
AGENT_DEFAULTS = AgentConfig(subsampling=1)
LOOP_DEFAULTS = LoopConfig()
#: The fields of LOOP_DEFAULTS that are no parameter (seeded); those of AGENT_DEFAULTS are VARIANT_FIELDS
#: (``algo`` picks them).
LOOP_FROM_SEED = ("train_seed",)


def learner_params(preset_name: str = "paper", skip: Sequence[str] = ()) -> list[Param]:
    """The dac_learner's parameters (``skip``: of its own settings, those to leave out), the agent's defaults
    those of preset ``preset_name``."""
    return (dataclass_params("", LearnerSettings(), skip=skip) + dataclass_params("", LOOP_DEFAULTS, skip=LOOP_FROM_SEED)
            + dataclass_params("", LivenessConfig()) + dataclass_params("", TransitionRules())
            + dataclass_params("agent", preset(preset_name, AGENT_DEFAULTS), skip=VARIANT_FIELDS))


@dataclass
class LearnerPlan:
    """Every setting of a ``dac_learner`` run, read from its parameter values and checked."""

    settings: LearnerSettings
    loop: LoopConfig
    liveness: LivenessConfig
    agent: AgentConfig
    check: StepCheck
    sims: list[str]

    @classmethod
    def from_values(cls, values: dict[str, Any]) -> "LearnerPlan":
        """From the node's parameter values (names as ``dataclass_params`` made them); raises
        ParameterError naming the first bad one."""
        from dac_kuka_sim.layout import ACTION_DIM, observation_layout

        s: LearnerSettings = dataclass_from_params(LearnerSettings(), "", values)
        loop = dataclass_from_params(LOOP_DEFAULTS, "", values)
        loop.train_seed = train_seed(s.seed)
        if s.preset not in PRESETS:
            raise ParameterError(f"parameter preset = {s.preset!r}: not one of {', '.join(PRESETS)}")
        agent = variant(s.algo, dataclass_from_params(preset(s.preset, AGENT_DEFAULTS), "agent", values))
        bad = problems(agent, "agent.")
        if bad:
            raise ParameterError(f"parameter {bad[0]}")
        from dac_ros.core.device import resolve_device

        try:
            resolve_device(agent.device)
        except ValueError as error:
            raise ParameterError(f"parameter agent.{error}") from None
        rules = dataclass_from_params(TransitionRules(), "", values)
        check = StepCheck.for_task(s.task, observation_layout(s.task).dim, ACTION_DIM, rules.frame_id)
        return cls(s, loop, dataclass_from_params(LivenessConfig(), "", values), agent, check,
                   [ns.rstrip("/") for ns in s.sim_namespaces])

    @property
    def online(self) -> OnlineConfig:
        return OnlineConfig(loop=self.loop, max_update_lag=self.settings.max_update_lag, liveness=self.liveness)

    def record(self) -> dict[str, Any]:
        """What the run directory's settings file says about this run."""
        return {"node": "dac_learner", "parameters": self.settings.__dict__, "loop": self.loop.__dict__,
                "agent": self.agent.to_dict()}
