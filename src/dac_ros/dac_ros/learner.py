"""The online learner's logic, free of ROS: N simulators, one agent, one replay buffer.

The ``dac_learner`` node feeds :class:`OnlineLearner` what arrives (reset
responses, transitions) and carries out what it returns (:class:`Reset` and
:class:`Command` requests); everything that decides anything lives here, so it
is tested without a ROS graph.

Schedule, matching the in-process trainer (``dac_ros.core.training``): training
episode ``k`` (counted over all simulators, in the order they start) resets with
seed ``train_seed + k``; when the agent's environment steps pass the next
evaluation point, every simulator finishes its training episode and then runs
evaluation episodes (no exploration noise, ``evaluation=True`` in the reset,
seeds ``eval_seed + i`` for ``i < eval_episodes``) until all are done (or, with
``eval_give_up``, until the success target is out of reach and those started are done);
training then resumes, unless ``stop_confirm`` asks for the same policy on fresh layouts
first (:func:`~dac_ros.core.training.confirmation_due`). Evaluation steps never enter the replay buffer and
count no environment steps. Updates are booked by the agent's own schedule
(after each episode, or per step) and run by the caller through
:meth:`OnlineLearner.run_updates`; while more than ``max_update_lag`` are
owed, simulators wait (the control loop never runs ahead of learning by more
than that).

Liveness (:mod:`dac_ros.liveness`): :meth:`OnlineLearner.tick` is called with the time
now and then: a simulator that owes a transition for ``step_timeout`` gets its command
again (a lost command). A transition is taken only if it continues the running episode
exactly (its id, the next step number, the last observation, the action commanded);
anything else is refused and counted, never acted on, so a flood of bad messages cannot
stall training. After ``step_retries`` unanswered re-sends (a lost transition, a
simulator that restarted or died) the episode is aborted (a training episode is cut
there, as by a time limit; an evaluation episode is run again with the same seed) and
the simulator reset; an unanswered reset
is asked again after ``reply_timeout``; a simulator silent for ``peer_timeout`` raises
:class:`~dac_ros.liveness.PeerGone`. Lockstep training never waits forever. The waits count
only time the learner was listening: a long gap between two ticks (a checkpoint written
in between) is not counted (:func:`~dac_ros.liveness.busy_gap`), since what arrived in it
is still queued behind the tick.

A second publisher on a simulator's transition topic (a stray node, a second simulator
started in the same namespace) can send a step that continues the episode exactly and
that no check can tell from the simulator's own. The caller says how many publishers the
topic had when a step arrived; with more than one, the step is *held*: it enters the
replay buffer only once the simulator's next step continues it (or, for an episode's
last step, once the next reset is answered). Two steps from the same place (episode,
step number, observation and action) with different outcomes are a conflict: the
held one is dropped and the episode aborted. With one publisher,
steps are stored at once, exactly as in-process.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any

import numpy as np

from dac_ros.core.config import PRESETS, VARIANTS, preset_values
from dac_ros.core.device import THREADS_HELP
from dac_ros.core.evaluation import EvalResult, cannot_reach, repeat_if_unchanged, version_field
from dac_ros.core.training import (LoopConfig, confirmation_due, confirming, first_eval_seed, give_up_below,
                                 next_eval_step, target_held)
from dac_ros.liveness import Awaited, LivenessConfig, PeerGone, busy_gap
from dac_ros.settings import documented, non_empty, non_negative, one_of, positive
from dac_ros.transitions import Rejected, StepCheck, as_vector, check_continues


@dataclass(frozen=True)
class Reset:
    """Ask simulator ``sim`` to start an episode."""

    sim: str
    seed: int
    evaluation: bool


@dataclass(frozen=True)
class Command:
    """Send ``action`` (act_dim,) in [-1, 1] to simulator ``sim``."""

    sim: str
    action: np.ndarray


@dataclass(frozen=True)
class Warning:  # noqa: A001 - a log line for the node, not Python's warnings
    """Something the user should hear about (the node logs it, throttled per ``key``)."""

    key: str
    text: str
    throttle: bool = True      # False: always logged (an aborted episode)


Output = Reset | Command | Warning


@dataclass
class OnlineConfig:
    """Settings of an online run (the node's parameters map onto these)."""

    loop: LoopConfig = field(default_factory=LoopConfig)
    max_update_lag: int = 100
    """Simulators wait while more than this many updates are owed (0: strictly alternate like in-process)."""
    max_steps_per_episode: int = 10_000
    """A sanity bound: a training episode longer than this is a simulator without a time limit."""
    liveness: LivenessConfig = field(default_factory=LivenessConfig)


class Phase(Enum):
    IDLE = "idle"              # between episodes
    RESETTING = "resetting"    # a reset was requested, no answer yet
    RUNNING = "running"        # a command was sent, its transition is awaited
    WAITING = "waiting"        # holding its next command while updates catch up


@dataclass
class _Sim:
    name: str
    phase: Phase = Phase.IDLE
    episode_id: int | None = None
    evaluation: bool = False
    obs: np.ndarray | None = None
    step: int = 0
    episode_return: float = 0.0
    seed: int = 0
    last_output: Reset | Command | None = None   # what it was last asked: re-sent on a timeout
    awaited: Awaited = field(default_factory=Awaited)   # its answer: since when, timeouts so far
    heard_at: float | None = None                # last answer or transition from it
    held: _Step | None = None                    # taken while others published on its topic: not stored yet


@dataclass(frozen=True)
class _Step:
    """One training step taken from a simulator, as it will be stored."""

    episode_id: int
    step: int
    obs: np.ndarray
    act: np.ndarray
    next_obs: np.ndarray
    terminated: bool
    truncated: bool
    reward: float
    cut: bool = False          # the learner ends the episode after it (step budget, max_steps_per_episode)

    def same_place(self, other: "_Step") -> bool:
        """Both claim to be the same step: its episode and number, taken from the same observation with
        the same action (a step that differs there is merely out of order, and refused as such)."""
        return ((self.episode_id, self.step) == (other.episode_id, other.step)
                and np.array_equal(self.obs, other.obs) and np.array_equal(self.act, other.act))

    def same_outcome(self, other: "_Step") -> bool:
        return (np.array_equal(self.next_obs, other.next_obs) and self.terminated == other.terminated
                and self.truncated == other.truncated and self.reward == other.reward)


#: How far a simulator's recorded action may be from the command (float32 round trips through m/s).
ACTION_TOLERANCE = 1e-4


class RejectedTransition(Rejected):
    """A transition that must not enter any buffer; the message says why."""


class EvaluationRounds:
    """When the learner evaluates and what each evaluation found: the in-process trainer's schedule
    (every ``eval_every`` env steps, denser early; a fresh agent first; with ``stop_confirm``, a
    confirming round at once after one that reached the target), ``eval_episodes`` episodes with
    seeds ``first_eval_seed(k) + i`` (fewer with ``eval_give_up``), one row per evaluation with the
    keys of ``EvalResult.as_dict``."""

    def __init__(self, loop: LoopConfig, env_steps: int):
        self.loop = loop
        self.next_at = next_eval_step(env_steps, loop) if env_steps > 0 else 0
        self.handed_out = 0                                   # episodes of the current round started
        self.results: list[tuple[bool, float, int]] = []      # (success, return, length)
        self.rows: list[dict[str, Any]] = []
        self.new_rows: list[dict[str, Any]] = []              # not yet taken by the caller
        self.final_done = False
        self.confirms = 0                                     # the k of the round due or running

    def restore(self, rows: list[dict[str, Any]]) -> None:
        """On resume: the run's earlier evaluations (a confirming round they left owed is due at once)."""
        self.rows = [dict(r) for r in rows]
        self.final_done = target_held(self.rows, self.loop)   # it stopped early
        self.confirms = confirmation_due(self.rows, self.loop)
        if self.confirms:
            self.next_at = 0

    def due(self, steps_taken: int, done_training: bool) -> bool:
        """An evaluation is due or running."""
        return not self.final_done and (steps_taken >= self.next_at or done_training)

    def next_seed(self) -> int | None:
        """The seed of the round's next episode (None: all are handed out, or it gave up)."""
        if self.handed_out >= self.loop.eval_episodes or self._hopeless:
            return None
        self.handed_out += 1
        return first_eval_seed(self.confirms, self.loop) + self.handed_out - 1

    def record(self, success: bool, episode_return: float, length: int) -> None:
        self.results.append((bool(success), float(episode_return), int(length)))

    @property
    def _hopeless(self) -> bool:
        target = give_up_below(self.loop)
        return target is not None and cannot_reach(sum(r[0] for r in self.results), len(self.results),
                                                   self.loop.eval_episodes, target)

    @property
    def complete(self) -> bool:
        """Every episode finished, or the round gave up and those handed out finished."""
        return len(self.results) >= self.loop.eval_episodes or (
            bool(self.results) and self._hopeless and len(self.results) == self.handed_out)

    def close(self, env_steps: int, episodes: int, final: bool, policy_version: int | None = None) -> dict[str, Any]:
        """Sum the round up into its row; the next round is scheduled from ``env_steps``."""
        successes, returns, lengths = zip(*self.results)
        result = EvalResult.of(list(successes), list(returns), list(lengths), self.loop.eval_episodes)
        row = {"env_steps": env_steps, "episodes": episodes, **result.as_dict(),
               **version_field(policy_version), **confirming(self.confirms)}
        return self._add(row, final)

    def repeat_if_unchanged(self, policy_version: int | None, env_steps: int, episodes: int, steps_taken: int) -> bool:
        """Before a round starts: the policy has not changed since the last evaluation
        (:func:`repeat_if_unchanged`), so its row is repeated and no episode runs. The next round
        is scheduled from ``steps_taken`` (held steps included), so it is not due at once. A
        confirming round always runs (the same policy, other layouts)."""
        row = None if self.handed_out or self.confirms else repeat_if_unchanged(self.rows, policy_version,
                                                                                 env_steps, episodes)
        if row is not None:
            self._add(row, False, steps_taken)
        return row is not None

    def _add(self, row: dict[str, Any], final: bool, scheduled_from: int | None = None) -> dict[str, Any]:
        self.rows.append(row)
        self.new_rows.append(row)
        self.results, self.handed_out = [], 0
        self.final_done = final or target_held(self.rows, self.loop)   # the last one: no other evaluation
        self.confirms = 0 if final else confirmation_due(self.rows, self.loop)
        self.next_at = 0 if self.confirms else next_eval_step(
            row["env_steps"] if scheduled_from is None else scheduled_from, self.loop)
        return row


class OnlineLearner:
    """Drives simulators for one agent (see the module docstring)."""

    def __init__(self, agent: Any, sims: list[str], check: StepCheck, config: OnlineConfig):
        """``check``: what every step must satisfy (its sizes are the learner's)."""
        if not sims or len(set(sims)) != len(sims):
            raise ValueError(f"need distinct simulator names, got {sims}")
        self.agent, self.cfg, self.check = agent, config, check
        self.sims = {name: _Sim(name) for name in sims}
        self.training_episodes_started = agent.episodes
        self.evaluation = EvaluationRounds(config.loop, agent.env_steps)
        self.finished = False
        self.rejected: Counter = Counter()   # transitions refused, by reason
        self.aborted: Counter = Counter()    # episodes aborted, by reason
        self.now: float | None = None        # the last time tick() was given

    def restore_evaluations(self, rows: list[dict[str, Any]]) -> None:
        """On resume: the run's earlier evaluations (for the status)."""
        self.evaluation.restore(rows)

    # ------------------------------------------------------------------ state

    @property
    def steps_taken(self) -> int:
        """Training steps taken: those stored in the agent and those held (see the module docstring)."""
        return self.agent.env_steps + sum(s.held is not None for s in self.sims.values())

    @property
    def done_training(self) -> bool:
        """The step budget is spent, or the success target held (``loop.stop_at_success``)."""
        return self.steps_taken >= self.cfg.loop.total_steps or self.stopped_early

    @property
    def stopped_early(self) -> bool:
        return target_held(self.evaluation.rows, self.cfg.loop)

    @property
    def _policy_version(self) -> int | None:
        return getattr(self.agent, "policy_version", None)

    @property
    def evaluation_due(self) -> bool:
        """An evaluation is due or running (training episodes finish, then evaluation episodes run)."""
        return self.evaluation.due(self.steps_taken, self.done_training)

    def _lagging(self) -> bool:
        return self.agent.pending_updates > self.cfg.max_update_lag

    def updates_allowed(self) -> bool:
        """Updates run except during evaluation episodes (the evaluated policy stays fixed)."""
        return not any(s.evaluation and s.phase in (Phase.RESETTING, Phase.RUNNING) for s in self.sims.values())

    # ------------------------------------------------------------------ decisions

    def start(self) -> list[Output]:
        """The first resets, one per simulator (or evaluation first, as in-process, for a fresh agent)."""
        return [out for sim in self.sims.values() for out in self._next_episode(sim)]

    def _next_episode(self, sim: _Sim) -> list[Output]:
        """What ``sim`` does once its episode is over: evaluate, train, or stop."""
        loop = self.cfg.loop
        sim.phase, sim.last_output = Phase.IDLE, None
        if self.finished:
            return []
        if self.evaluation_due:
            if self.agent.pending_updates > 0:
                return []  # evaluate the policy after its updates, as in-process; poll() starts it
            # The last evaluation always runs: the run's final figure, and its resets confirm the steps held
            # from the last training episodes.
            if not self.done_training and self.evaluation.repeat_if_unchanged(
                    self._policy_version, self.agent.env_steps, self.agent.episodes, self.steps_taken):
                return self._next_episode(sim)
            seed = self.evaluation.next_seed()
            if seed is not None:
                return self._reset(sim, seed, evaluation=True)
            return self._maybe_finish_evaluation()
        if self.done_training:
            self.finished = all(s.phase is Phase.IDLE for s in self.sims.values())
            return []
        seed = loop.train_seed + self.training_episodes_started
        self.training_episodes_started += 1
        return self._reset(sim, seed, evaluation=False)

    def _reset(self, sim: _Sim, seed: int, evaluation: bool) -> list[Output]:
        sim.phase, sim.evaluation, sim.episode_id, sim.obs = Phase.RESETTING, evaluation, None, None
        sim.step, sim.episode_return, sim.seed = 0, 0.0, int(seed)
        return [self._ask(sim, Reset(sim.name, int(seed), evaluation))]

    def _ask(self, sim: _Sim, output: Reset | Command) -> Reset | Command:
        sim.last_output, sim.awaited = output, Awaited(self.now)
        return output

    def _maybe_finish_evaluation(self) -> list[Output]:
        if not self.evaluation.complete or any(s.phase is not Phase.IDLE for s in self.sims.values()):
            return []
        self.evaluation.close(self.agent.env_steps, self.agent.episodes, final=self.done_training,
                              policy_version=self._policy_version)
        outputs: list[Output] = []
        for sim in self.sims.values():
            outputs += self._next_episode(sim)
        return outputs

    def poll(self) -> list[Output]:
        """Called after updates ran: release simulators that waited on the backlog."""
        outputs: list[Output] = []
        for sim in self.sims.values():
            if sim.phase is Phase.WAITING and not self._lagging():
                outputs += self._act(sim)
            elif sim.phase is Phase.IDLE and not self.finished and self.agent.pending_updates == 0:
                outputs += self._next_episode(sim)
        return outputs

    def on_reset(self, sim_name: str, success: bool, episode_id: int, observation: np.ndarray) -> list[Output]:
        """The reset requested for ``sim_name`` was answered."""
        sim = self.sims[sim_name]
        sim.heard_at = self.now
        if sim.phase is not Phase.RESETTING:
            return []
        self._release_held(sim)   # the episode's last step: nothing contradicted it in a round trip
        if not success:
            return self._reset(sim, sim.seed, sim.evaluation)  # ask again; the node logs why it failed
        try:
            obs = as_vector(observation, self.check.obs_dim, "initial observation")
            self.check.check_observation(obs, "initial observation")
        except Rejected as error:
            self.rejected[error.reason] += 1
            return [Warning("reset", f"{sim_name or '/'}: reset answer refused ({error}); asking again")] + \
                self._reset(sim, sim.seed, sim.evaluation)
        sim.phase, sim.episode_id, sim.obs = Phase.RUNNING, int(episode_id), obs
        return self._act(sim)

    def _abort(self, sim: _Sim, reason: str, text: str) -> list[Output]:
        """End ``sim``'s episode where it is (it cannot go on) and start another."""
        self.aborted[reason] += 1
        sim.held = None           # nothing continued it: it never enters the buffer
        warning = Warning(f"abort-{reason}", f"{sim.name or '/'}: {text}; episode {sim.episode_id} aborted after "
                                             f"{sim.step} steps, resetting the simulator", throttle=False)
        if sim.evaluation:  # not counted: the same evaluation episode runs again
            return [warning] + self._reset(sim, sim.seed, evaluation=True)
        if sim.step > 0 and not self.done_training:
            self.agent.end_episode()  # its steps so far stay, cut as by a time limit
        return [warning] + self._next_episode(sim)

    def on_transition(self, sim_name: str, episode_id: int, step: int, observation: Any, action: Any,
                      next_observation: Any, terminated: bool, truncated: bool, reward: float,
                      frame: str | None = None, publishers: int = 1) -> list[Output]:
        """One simulator step (``frame``: its header frame; ``publishers``: how many publishers its topic had
        when it arrived). Raises RejectedTransition for anything that must not be learned from; returns the
        outputs it leads to (the next command, a reset)."""
        sim = self.sims.get(sim_name)
        if sim is None:
            raise self._reject("unknown_sim", f"transition from unknown simulator {sim_name!r}")
        try:
            obs, act, next_obs = self.check(frame, observation, action, next_observation, reward)
        except Rejected as error:
            raise self._reject(error.reason, f"{sim_name or '/'}: {error}") from None
        sim.heard_at = self.now
        taken = _Step(int(episode_id), int(step), obs, act, next_obs, bool(terminated), bool(truncated), float(reward))
        if sim.held is not None and sim.held.same_place(taken):
            return self._second_claim(sim, taken)
        if sim.phase is not Phase.RUNNING:
            raise self._reject("unexpected", f"transition of episode {episode_id} on {sim_name!r}, which is not "
                                             f"running an episode")
        # Nothing that arrives aborts an episode (a flood of garbage must not stall training): a step that
        # does not continue the running episode exactly is refused, and the liveness timeouts recover
        # from whatever was lost (a command, a transition, a restarted simulator).
        try:
            check_continues(taken.episode_id, taken.step, obs, sim.episode_id, sim.step, sim.obs)
        except Rejected as error:
            raise self._reject(error.reason, f"{sim_name or '/'}: {error}") from None
        asked = sim.last_output.action if isinstance(sim.last_output, Command) else None
        if asked is not None and not np.allclose(act, asked, atol=ACTION_TOLERANCE):
            raise self._reject("action_mismatch", f"step {step} on {sim_name!r} applied {act.tolist()}, not the "
                                                  f"command {asked.tolist()}")
        self._release_held(sim)   # this step continues the held one: that one was the simulator's
        sim.step += 1
        sim.episode_return += float(reward)
        ended = bool(terminated or truncated)
        if not sim.evaluation:
            if self.done_training:
                # Another simulator used up the step budget: this episode is cut, its step unused.
                return self._next_episode(sim)
            cut = not ended and (self.steps_taken + 1 >= self.cfg.loop.total_steps
                                 or sim.step >= self.cfg.max_steps_per_episode)
            taken = replace(taken, cut=cut)
            if publishers > 1:
                sim.held = taken
            else:
                self._store(taken)
            ended = ended or cut
        sim.obs = next_obs
        if not ended:
            return self._act(sim)
        if sim.evaluation:
            self.evaluation.record(bool(terminated), sim.episode_return, sim.step)
        return self._next_episode(sim)

    def _release_held(self, sim: _Sim) -> None:
        """Store ``sim``'s held step, if any: it is confirmed."""
        if sim.held is not None:
            self._store(sim.held)
            sim.held = None

    def _store(self, step: _Step) -> None:
        self.agent.observe(step.obs, step.act, step.next_obs, step.terminated, step.truncated, reward=step.reward)
        if step.cut:
            self.agent.end_episode()   # cut by the budget (or a simulator without a time limit)

    def _second_claim(self, sim: _Sim, taken: _Step) -> list[Output]:
        """A second step for the place of the held one: a copy is dropped; a different outcome means one of
        the two is not the simulator's, and which cannot be told: the held step is dropped too."""
        held = sim.held
        assert held is not None
        if held.same_outcome(taken):
            raise self._reject("duplicate", f"step {taken.step} of episode {taken.episode_id} on {sim.name!r} "
                                            "arrived twice")
        self.rejected["conflict"] += 1
        text = (f"two different steps {taken.step} of episode {taken.episode_id}: another node publishes on "
                f"{sim.name or ''}/transition; the step is dropped")
        if sim.phase is Phase.RUNNING and sim.episode_id == held.episode_id:
            return self._abort(sim, "conflict", text)
        sim.held = None      # the episode's last step: the episode is over, cut before it
        self.agent.end_episode()
        return [Warning("conflict", text, throttle=False)]

    def counts(self) -> dict[str, int]:
        """What was refused and aborted so far, as ``rejected_<reason>`` and ``aborted_<reason>``."""
        return {**{f"rejected_{k}": v for k, v in self.rejected.items()},
                **{f"aborted_{k}": v for k, v in self.aborted.items()}}

    def _reject(self, reason: str, text: str) -> RejectedTransition:
        self.rejected[reason] += 1
        return RejectedTransition(reason, text)

    def tick(self, now: float) -> list[Output]:
        """Liveness: re-send what went unanswered, abort what cannot go on, notice a gone simulator.
        Time the learner spent busy since the last tick (:func:`busy_gap`) is nobody's silence."""
        live = self.cfg.liveness
        busy = busy_gap(self.now, now, live)
        self.now = now
        outputs: list[Output] = []
        for sim in self.sims.values():
            if sim.heard_at is None:
                sim.heard_at = now
            sim.heard_at += busy
            sim.awaited.postpone(busy)
            if live.peer_timeout > 0 and now - sim.heard_at > live.peer_timeout and not self.finished:
                raise PeerGone(f"simulator {sim.name or '/'} sent nothing for {now - sim.heard_at:.0f} s "
                               f"(peer_timeout {live.peer_timeout:g} s): is it running?")
            if sim.last_output is None:
                continue
            if sim.phase is Phase.RESETTING and (waited := sim.awaited.overdue(now, live.reply_timeout)):
                outputs.append(Warning("reset-timeout", f"{sim.name or '/'}: no answer from reset_episode in "
                                                        f"{waited:.1f} s; asking again"))
                outputs.append(self._ask(sim, sim.last_output))
            elif sim.phase is Phase.RUNNING and (waited := sim.awaited.overdue(now, live.step_timeout)):
                timeouts = sim.awaited.timeouts       # = the commands sent for this step so far
                if timeouts > live.step_retries:
                    outputs += self._abort(sim, "no_step", f"no transition for step {sim.step} after {timeouts} "
                                                           "commands")
                    continue
                outputs.append(Warning("step-timeout", f"{sim.name or '/'}: no transition for step {sim.step} of "
                                                       f"episode {sim.episode_id} in {waited:.1f} s; sending the "
                                                       f"command again ({timeouts}/{live.step_retries})"))
                outputs.append(sim.last_output)
        return outputs

    def _act(self, sim: _Sim) -> list[Output]:
        if not sim.evaluation and self._lagging():
            sim.phase = Phase.WAITING
            return []
        sim.phase = Phase.RUNNING
        assert sim.obs is not None
        action = self.agent.act(sim.obs, explore=not sim.evaluation)
        return [self._ask(sim, Command(sim.name, np.asarray(action, dtype=np.float32)))]

    def run_updates(self, max_updates: int) -> dict[str, float]:
        """Run up to ``max_updates`` of the owed updates; returns their statistics."""
        owed = self.agent.pending_updates
        if owed <= 0 or max_updates <= 0 or not self.updates_allowed():
            return {}
        return self.agent.update(min(owed, max_updates))


def _string_list(value: Any) -> str | None:
    return None if all(isinstance(v, str) for v in value) else "must be a list of strings"


@dataclass
class LearnerSettings:
    """The ``dac_learner`` node's own settings (its evaluation schedule is a LoopConfig, its
    waits a LivenessConfig, its agent an AgentConfig: the node's parameters are derived
    from all four)."""

    mode: str = documented("train", "train: learn online from demonstrations; deploy: run a checkpoint's policy.",
                           one_of("train", "deploy"))
    task: str = documented("KukaReach-v0", "Task name (KukaReach-v0 or KukaPushNext-v0); fixes the observation size.",
                           one_of("KukaReach-v0", "KukaPushNext-v0"))
    demos: tuple[str, ...] = documented(("",), "Demonstration bags: bag directories, session directories or globs "
                                               "(train).", _string_list)
    scripted_demos: int = documented(0, "Use this many scripted-expert demonstrations instead of bags (train).",
                                     non_negative)
    scripted_demo_noise: float = documented(0.1, "Std of the scripted expert's action noise (noisy demonstrations).",
                                            non_negative)
    live_demos: int = documented(0, "Train from demonstrations that arrive on the demonstrations topic (e.g. "
                                    "dac_bag play): wait for this many complete episodes before training starts.",
                                 non_negative)
    algo: str = documented("dac", "Algorithm variant (dac, gail, logd, ... as dac_train --algo; not bc).",
                           one_of(*VARIANTS))
    seed: int = documented(0, "Seed of the agent and of the training episodes.")
    preset: str = documented("paper", "Named agent settings for a kind of demonstrations, as the defaults of the "
                                      "agent.* parameters (those given still apply): paper = the paper's; teleop = "
                                      f"for demonstrations by people ({preset_values('teleop')}; see dac_train "
                                      "--preset).",
                             one_of(*PRESETS))
    run_dir: str = documented("runs/dac_learner", "Run directory (config, metrics, checkpoints, curve); resumed if "
                                                  "it holds a checkpoint.", non_empty)
    checkpoint_every: int = documented(1000, "Environment steps between checkpoints.", positive)
    checkpoint: str = documented("", "Deploy: checkpoint to load (default: <run_dir>/checkpoints/best.pt, the best "
                                     "evaluation's, else latest.pt).")
    sim_namespaces: tuple[str, ...] = documented(("",), "Namespaces of the simulators to drive (one replay buffer "
                                                        "for all).", non_empty)
    max_step: float = documented(0.03, "The simulators' max_step (m per unit action); must match them.", positive)
    control_hz: float = documented(10.0, "The simulators' control rate (Hz); must match them.", positive)
    max_update_lag: int = documented(100, "Simulators wait while more updates than this are owed.", non_negative)
    updates_per_tick: int = documented(4, "Gradient updates run per executor pass between callbacks.", positive)
    threads: int = documented(1, f"{THREADS_HELP} (of the updates; 0 is fastest when the learner has the machine "
                                 "to itself; keep 1 beside other busy processes).", non_negative)
    command_timeout: float = documented(0.5, "Deploy: zero displacement when no observation arrived for this long "
                                             "(s).", positive)
