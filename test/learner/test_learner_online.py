"""The online learner's logic, driven by in-process simulators (no ROS): it must learn exactly
as the in-process trainer does when it runs one simulator with no update lag."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dac_ros.core.agent import DACAgent
from dac_ros.core.config import AgentConfig, TD3Config, variant
from dac_ros.core.toy import PointReach, point_reach_demonstrations
from dac_ros.core.training import LoopConfig, TrainingLoop
from dac_ros.learner import Command, OnlineConfig, OnlineLearner, RejectedTransition, Reset
from dac_ros.liveness import Awaited, LivenessConfig
from dac_ros.transitions import StepCheck

POINT_REACH_STEPS = StepCheck(PointReach.obs_dim, PointReach.act_dim)   # sizes and values; no frame or bounds

LOOP = LoopConfig(total_steps=600, eval_every=200, dense_eval_every=100, dense_eval_until=300, eval_episodes=4,
                  eval_seed=1000, train_seed=7)


def small_agent(seed: int = 0, schedule: str = "episode") -> DACAgent:
    cfg = variant("dac", AgentConfig(start_steps=100, schedule=schedule,
                                     td3=TD3Config(actor_hidden=(32, 32), critic_hidden=(32, 32))))
    return DACAgent(PointReach.obs_dim, PointReach.act_dim, cfg, point_reach_demonstrations(5, seed=1), seed=seed)


class FakeSims:
    """Simulators as a ROS node would see them: resets answered, commands stepped, transitions returned."""

    def __init__(self, names):
        self.envs = {n: PointReach() for n in names}
        self.episode_ids = {n: 0 for n in names}
        self.obs = {}
        self.steps = {n: 0 for n in names}
        self.log: list[tuple] = []
        self.publishers = 1               # publishers on each transition topic, as the node counts them
        self.taken: list[np.ndarray] = []  # every (obs, action, next_obs) row the simulators produced

    def run(self, learner: OnlineLearner, max_updates_per_poll: int = 1000, order=None) -> None:
        queue = list(learner.start())
        guard = 0
        while not learner.finished:
            guard += 1
            assert guard < 100_000, "the learner never finished"
            if not queue:
                learner.run_updates(max_updates_per_poll)
                queue = learner.poll()
                assert queue or learner.finished or learner.agent.pending_updates > 0, "stalled"
                continue
            out = queue.pop(0)
            if isinstance(out, Reset):
                env = self.envs[out.sim]
                obs, _ = env.reset(seed=out.seed)
                self.episode_ids[out.sim] += 1
                self.steps[out.sim] = 0
                self.obs[out.sim] = obs
                self.log.append(("reset", out.sim, out.seed, out.evaluation))
                queue += learner.on_reset(out.sim, True, self.episode_ids[out.sim], obs)
            else:
                assert isinstance(out, Command)
                env = self.envs[out.sim]
                nxt, reward, terminated, truncated, _ = env.step(out.action)
                step = self.steps[out.sim]
                self.steps[out.sim] += 1
                prev, self.obs[out.sim] = self.obs[out.sim], nxt
                self.taken.append(np.concatenate([prev, out.action, nxt]).astype(np.float32))
                queue += learner.on_transition(out.sim, self.episode_ids[out.sim], step, prev, out.action, nxt,
                                               terminated, truncated, reward, publishers=self.publishers)


@pytest.mark.parametrize("schedule,chunk", [("episode", 1000), ("step", 1000), ("episode", 4), ("step", 3)])
def test_one_simulator_without_lag_learns_exactly_like_the_in_process_trainer(schedule, chunk):
    """Also when the updates run in small chunks, as the node runs them between callbacks."""
    reference_agent = small_agent(schedule=schedule)
    reference = TrainingLoop(reference_agent, PointReach(), PointReach(), LOOP).run()
    learner = OnlineLearner(small_agent(schedule=schedule), ["sim0"], POINT_REACH_STEPS,
                            OnlineConfig(loop=LOOP, max_update_lag=0))
    FakeSims(["sim0"]).run(learner, max_updates_per_poll=chunk)
    # Same data in the same order, same updates: the very same networks.
    assert learner.agent.td3_steps == reference_agent.td3_steps > 0
    probes = np.random.default_rng(0).uniform(-1, 1, size=(20, PointReach.obs_dim)).astype(np.float32)
    for probe in probes:
        np.testing.assert_array_equal(learner.agent.act(probe, explore=False), reference_agent.act(probe, explore=False))
    assert [r["env_steps"] for r in learner.evaluation.rows] == [r["env_steps"] for r in reference]
    for ours, theirs in zip(learner.evaluation.rows, reference):
        assert ours["success_rate"] == theirs["success_rate"]
        assert ours["mean_return"] == pytest.approx(theirs["mean_return"])


def test_several_simulators_share_one_buffer_and_respect_the_budget_and_seeds():
    agent = small_agent()
    learner = OnlineLearner(agent, ["a", "b", "c"], POINT_REACH_STEPS,
                            OnlineConfig(loop=LOOP, max_update_lag=50))
    sims = FakeSims(["a", "b", "c"])
    sims.run(learner)
    assert agent.env_steps == LOOP.total_steps
    assert len(agent.replay) >= LOOP.total_steps
    train_seeds = [seed for kind, _, seed, ev in sims.log if not ev]
    assert train_seeds == list(range(LOOP.train_seed, LOOP.train_seed + len(train_seeds)))
    used = {sim for _, sim, _, ev in sims.log if not ev}
    assert used == {"a", "b", "c"}
    evals = [r["env_steps"] for r in learner.evaluation.rows]
    assert evals[0] == 0 and evals[-1] == LOOP.total_steps and evals == sorted(evals)
    for kind, _, seed, ev in sims.log:
        if ev:
            assert LOOP.eval_seed <= seed < LOOP.eval_seed + LOOP.eval_episodes


def test_updates_wait_for_evaluation_episodes():
    agent = small_agent()
    learner = OnlineLearner(agent, ["a"], POINT_REACH_STEPS, OnlineConfig(loop=LOOP))
    outputs = learner.start()
    assert outputs == [Reset("a", LOOP.eval_seed, True)]      # a fresh agent is evaluated first
    env = PointReach()
    obs, _ = env.reset(seed=LOOP.eval_seed)
    [cmd] = learner.on_reset("a", True, 1, obs)
    assert not learner.updates_allowed()
    agent._owed = 5
    assert learner.run_updates(10) == {} and agent.pending_updates == 5


def test_online_an_unchanged_policy_is_not_evaluated_again_as_in_process():
    """Evaluations before the actor's first update are repeated rows, with no evaluation episode."""
    loop = replace(LOOP, total_steps=800, eval_every=100, dense_eval_every=0)
    cfg = small_agent().config
    cfg = replace(cfg, td3=replace(cfg.td3, actor_warmup_updates=300))   # the actor starts within the run

    def agent() -> DACAgent:
        return DACAgent(PointReach.obs_dim, PointReach.act_dim, cfg, point_reach_demonstrations(5, seed=1), seed=0)

    reference = TrainingLoop(agent(), PointReach(), PointReach(), loop).run()
    learner = OnlineLearner(agent(), ["sim0"], POINT_REACH_STEPS, OnlineConfig(loop=loop, max_update_lag=0))
    sims = FakeSims(["sim0"])
    sims.run(learner)
    keys = ("env_steps", "success_rate", "policy_version", "repeated")
    assert [tuple(r.get(k) for k in keys) for r in learner.evaluation.rows] == \
        [tuple(r.get(k) for k in keys) for r in reference]
    ran = sum(not r.get("repeated") for r in reference)
    assert 1 < ran < len(reference)
    assert sum(ev for _, _, _, ev in sims.log) == loop.eval_episodes * ran


def started_learner(max_update_lag: int = 100, **liveness):
    """A learner training on simulator "a" (no initial evaluation), its first command sent."""
    agent = small_agent()
    loop = LoopConfig(total_steps=600, eval_episodes=1, eval_seed=0, train_seed=0, dense_eval_every=0,
                      eval_every=10_000)
    learner = OnlineLearner(agent, ["a"], POINT_REACH_STEPS,
                            OnlineConfig(loop=loop, max_update_lag=max_update_lag,
                                         liveness=LivenessConfig(**liveness)))
    learner.evaluation.next_at = 10_000  # skip the initial evaluation: train at once
    learner.tick(0.0)
    [reset] = learner.start()
    assert not reset.evaluation
    env = PointReach()
    obs, _ = env.reset(seed=reset.seed)
    [cmd] = learner.on_reset("a", True, 3, obs)
    nxt, r, term, trunc, _ = env.step(cmd.action)
    args = dict(sim_name="a", episode_id=3, step=0, observation=obs, action=cmd.action, next_observation=nxt,
                terminated=term, truncated=trunc, reward=r)
    return learner, agent, cmd, args


@pytest.mark.parametrize("case, reason", [("length", "shape"), ("nan", "non_finite"), ("episode", "episode_id"),
                                          ("sim", "unknown_sim"), ("action", "action_range"),
                                          ("reward", "non_finite")])
def test_bad_transitions_are_rejected_and_never_stored(case, reason):
    learner, agent, _, args = started_learner()
    bad = {"length": dict(observation=np.zeros(3)), "nan": dict(next_observation=np.full(4, np.nan)),
           "episode": dict(episode_id=99, step=1), "sim": dict(sim_name="z"),
           "action": dict(action=np.array([3.0, 0.0])), "reward": dict(reward=float("inf"))}[case]
    with pytest.raises(RejectedTransition) as caught:
        learner.on_transition(**{**args, **bad})
    assert caught.value.reason == reason
    assert learner.rejected == {reason: 1}
    assert len(agent.replay) == 0 and agent.env_steps == 0
    learner.on_transition(**args)  # the good one is still accepted afterwards
    assert agent.env_steps == 1


@pytest.mark.parametrize("case, reason", [("gap", "step_order"), ("new_episode", "episode_id"),
                                          ("step_zero_again", "step_order"), ("elsewhere", "discontinuous"),
                                          ("other_action", "action_mismatch")])
def test_a_step_that_does_not_continue_the_episode_is_refused_and_never_aborts_it(case, reason):
    learner, agent, cmd, args = started_learner()
    learner.on_transition(**args)                     # step 0 accepted; the learner sent its next command
    second = learner.sims["a"].last_output
    good = {**args, "step": 1, "observation": args["next_observation"], "action": second.action,
            "next_observation": args["next_observation"] + 0.01}
    bad = {"gap": dict(step=2), "new_episode": dict(episode_id=0, step=0), "step_zero_again": dict(step=0),
           "elsewhere": dict(observation=good["observation"] + 0.5),
           "other_action": dict(action=np.clip(second.action + 0.3, -1, 1))}[case]
    with pytest.raises(RejectedTransition) as caught:
        learner.on_transition(**{**good, **bad})
    assert caught.value.reason == reason and learner.aborted == {}
    assert agent.env_steps == 1 and len(agent.replay) == 1
    learner.on_transition(**good)                     # the real step is still taken
    assert agent.env_steps == 2


def test_an_awaited_answer_times_out_once_per_period_and_counts_the_timeouts():
    wait = Awaited()
    assert wait.overdue(10.0, 1.0) is None and wait.since == 10.0    # the clock starts at the first check
    assert wait.overdue(11.0, 1.0) is None                           # exactly the timeout: not yet
    assert wait.overdue(11.5, 1.0) == 1.5 and wait.timeouts == 1
    assert wait.overdue(12.0, 1.0) is None                           # the wait started over at 11.5
    assert wait.overdue(12.6, 1.0) == pytest.approx(1.1) and wait.timeouts == 2
    assert Awaited(5.0).overdue(5.5, 1.0) is None                   # asked at 5.0, checked at 5.5


def tick_through(learner: OnlineLearner, start: float, end: float, every: float = 0.1) -> list:
    """Ticks at ``start + every``, ``start + 2 every``, ... up to ``end``, as a node ticks while it listens
    (a sparser tick would read as the learner being busy); their outputs."""
    outputs, t = [], start
    while t < end - 1e-9:
        t = min(t + every, end)
        outputs += learner.tick(t)
    return outputs


def test_a_restarted_simulator_is_recovered_by_the_timeouts():
    learner, agent, cmd, args = started_learner(step_timeout=1.0, step_retries=1, peer_timeout=100.0)
    learner.on_transition(**args)
    episodes = agent.episodes
    # The new simulator answers the re-sent command with its own episode: refused, then the episode aborted.
    tick_through(learner, 0.0, 1.5)
    with pytest.raises(RejectedTransition):
        learner.on_transition(**{**args, "episode_id": 0})
    outputs = tick_through(learner, 1.5, 2.6)
    assert [type(o).__name__ for o in outputs] == ["Warning", "Reset"] and learner.aborted == {"no_step": 1}
    assert agent.env_steps == 1 and agent.episodes == episodes + 1   # its steps kept, the episode cut


def test_a_lost_command_is_sent_again_then_the_episode_aborted():
    learner, agent, cmd, _ = started_learner(step_timeout=1.0, step_retries=2, peer_timeout=100.0)
    assert tick_through(learner, 0.0, 1.0) == []                     # within the timeout: nothing
    for start, end in ((1.0, 1.1), (1.1, 2.2)):
        warning, again = tick_through(learner, start, end)
        assert "no transition for step 0" in warning.text
        assert isinstance(again, Command) and np.array_equal(again.action, cmd.action)
    outputs = tick_through(learner, 2.2, 3.3)                        # retries used up
    assert [type(o).__name__ for o in outputs] == ["Warning", "Reset"] and learner.aborted == {"no_step": 1}


def test_time_the_learner_spent_busy_between_ticks_is_not_the_simulators_silence():
    """A checkpoint written between two ticks: the transition that arrived meanwhile is still queued behind
    the next tick, which must not send the command again (the simulator would step twice)."""
    learner, agent, cmd, args = started_learner(step_timeout=1.0, step_retries=2, peer_timeout=5.0)
    assert tick_through(learner, 0.0, 0.8) == []
    assert learner.tick(8.0) == []                                   # 7.2 s busy: no re-send, not gone
    learner.on_transition(**args)                                    # the queued transition, taken
    assert agent.env_steps == 1 and learner.aborted == {}
    # Listening again: the next command's wait counts from here.
    assert tick_through(learner, 8.0, 9.0) == []
    warning, again = tick_through(learner, 9.0, 9.2)
    assert "no transition for step 1" in warning.text and isinstance(again, Command)


def test_an_unanswered_reset_is_asked_again_and_a_silent_simulator_ends_the_run():
    from dac_ros.liveness import PeerGone

    agent = small_agent()
    learner = OnlineLearner(agent, ["a"], POINT_REACH_STEPS,
                            OnlineConfig(loop=LOOP, liveness=LivenessConfig(reply_timeout=2.0, peer_timeout=10.0)))
    learner.tick(0.0)
    [first] = learner.start()
    assert tick_through(learner, 0.0, 2.0) == []
    warning, again = tick_through(learner, 2.0, 2.5)
    assert "no answer from reset_episode" in warning.text and again == first
    with pytest.raises(PeerGone, match="sent nothing for 10 s"):
        tick_through(learner, 2.5, 11.0)


def test_a_simulator_waits_while_updates_are_owed_and_goes_on_once_they_ran():
    learner, agent, cmd, args = started_learner(max_update_lag=2)
    agent._owed = agent._owed_td3 = 5.0                 # more updates owed than the lag allows
    assert learner.on_transition(**args) == []          # the step is taken, the next command held back
    assert agent.env_steps == 1
    polls = 0
    while agent.pending_updates > 2:                    # held while above the lag, however long it takes
        assert learner.poll() == []
        learner.run_updates(1)
        polls += 1
    [released] = learner.poll()                         # at the lag: the simulator gets its command
    assert isinstance(released, Command) and polls > 1 and agent.td3_steps == 3


def test_the_agent_grows_its_expert_buffer_with_more_demonstrations():
    cfg = variant("dac", AgentConfig(subsampling=1, td3=TD3Config(actor_hidden=(8,), critic_hidden=(8,))))
    agent = DACAgent(PointReach.obs_dim, PointReach.act_dim, cfg, point_reach_demonstrations(3, seed=1), seed=0)
    before = len(agent.expert)
    extra = point_reach_demonstrations(2, seed=9)
    agent.add_expert_episodes(extra)
    added = sum(len(e) + int(e.terminated) for e in extra)  # each termination adds its absorbing transition
    assert len(agent.expert) == before + added
    batch = agent.expert.sample(64)
    assert batch.obs.shape == (64, PointReach.obs_dim + 1)


# ---------------------------------------------------------------- a second publisher on a transition topic

def test_with_a_second_publisher_on_the_topic_steps_are_held_until_the_next_one_continues_them():
    learner, agent, cmd, args = started_learner()
    learner.on_transition(**args, publishers=2)
    assert agent.env_steps == 0 and len(agent.replay) == 0 and learner.steps_taken == 1   # held, not stored
    second = learner.sims["a"].last_output
    nxt = args["next_observation"] + 0.01
    learner.on_transition(**{**args, "step": 1, "observation": args["next_observation"], "action": second.action,
                             "next_observation": nxt}, publishers=2)
    assert agent.env_steps == 1 and len(agent.replay) == 1        # step 0 stored; step 1 held
    stored = agent.replay.all().obs_act[0, :PointReach.obs_dim]
    np.testing.assert_allclose(stored.numpy()[:len(args["observation"])], args["observation"], rtol=1e-6)
    third = learner.sims["a"].last_output
    learner.on_transition(**{**args, "step": 2, "observation": nxt, "action": third.action,
                             "next_observation": nxt + 0.01}, publishers=1)
    assert agent.env_steps == 3                                   # one publisher again: stored at once


@pytest.mark.parametrize("forged_first", [True, False])
def test_two_different_steps_for_one_place_drop_the_held_step_and_abort_the_episode(forged_first):
    learner, agent, cmd, args = started_learner()
    forged = {**args, "next_observation": args["next_observation"] + 1e-4}
    first, second = (forged, args) if forged_first else (args, forged)
    learner.on_transition(**first, publishers=2)
    outputs = learner.on_transition(**second, publishers=2)
    assert [type(o).__name__ for o in outputs] == ["Warning", "Reset"]
    assert "another node publishes on a/transition" in outputs[0].text
    assert learner.aborted == {"conflict": 1} and learner.rejected == {"conflict": 1}
    assert agent.env_steps == 0 and len(agent.replay) == 0        # neither copy was learned from


def test_a_step_numbered_like_the_held_one_but_from_elsewhere_is_only_out_of_order():
    learner, agent, cmd, args = started_learner()
    learner.on_transition(**args, publishers=2)
    for other in ({"observation": args["observation"] + 0.5}, {"action": np.clip(cmd.action + 0.3, -1, 1)}):
        with pytest.raises(RejectedTransition) as caught:
            learner.on_transition(**{**args, **other, "next_observation": args["next_observation"] + 1e-3},
                                  publishers=2)
        assert caught.value.reason == "step_order"
    assert learner.aborted == {} and learner.sims["a"].held is not None   # no conflict: nothing aborted


def test_an_exact_copy_of_the_held_step_is_refused_and_the_step_kept():
    learner, agent, cmd, args = started_learner()
    learner.on_transition(**args, publishers=2)
    with pytest.raises(RejectedTransition) as caught:
        learner.on_transition(**args, publishers=2)
    assert caught.value.reason == "duplicate" and learner.aborted == {}
    assert learner.sims["a"].held is not None


def test_a_held_last_step_is_stored_at_the_next_reset_or_dropped_on_a_conflicting_copy():
    for conflict in (False, True):
        learner, agent, cmd, args = started_learner()
        outputs = learner.on_transition(**{**args, "terminated": True}, publishers=2)
        assert [type(o).__name__ for o in outputs] == ["Reset"] and agent.env_steps == 0
        if conflict:
            [warning] = learner.on_transition(**{**args, "terminated": True, "reward": args["reward"] + 1.0},
                                              publishers=2)
            assert "the step is dropped" in warning.text
        env = PointReach()
        obs, _ = env.reset(seed=outputs[0].seed)
        learner.on_reset("a", True, 4, obs)
        assert agent.env_steps == (0 if conflict else 1)
        assert len(agent.replay) == (0 if conflict else 2)       # the step and its absorbing transition
        assert agent.episodes == (0 if conflict else 1)          # an episode left without steps is none


def test_a_whole_run_with_a_second_publisher_stores_only_the_simulators_steps_and_finishes():
    agent = small_agent()
    learner = OnlineLearner(agent, ["a", "b"], POINT_REACH_STEPS,
                            OnlineConfig(loop=LOOP, max_update_lag=50))
    sims = FakeSims(["a", "b"])
    sims.publishers = 2
    sims.run(learner)
    assert LOOP.total_steps - 2 <= agent.env_steps <= LOOP.total_steps   # at most a held step each is left
    batch = agent.replay.all()
    real = agent.replay.all().obs[:, -1] == 0                              # rows that are no absorbing transition
    assert int(real.sum()) == agent.env_steps                                # each step stored once
    taken = {row.tobytes() for row in sims.taken}
    d = PointReach.obs_dim
    for obs, act, nxt in zip(batch.obs[real], batch.act[real], batch.next_obs[real]):
        row = np.concatenate([obs[:d].numpy(), act.numpy(), nxt[:d].numpy()]).astype(np.float32)
        assert row.tobytes() in taken


class ExpertAfter(DACAgent):
    """A learning agent whose noise-free policy turns expert (straight to the goal) once it has taken
    ``expert_from`` env steps: evaluations before that fail, those after succeed."""

    expert_from = 300

    @property
    def policy_version(self):   # its policy is not the actor's: say it may change at every step
        return self.env_steps

    def act(self, obs, explore):
        if explore or self.env_steps < self.expert_from:
            return super().act(obs, explore)
        return np.clip(np.asarray(obs[2:]) / PointReach().step_size, -1, 1).astype(np.float32)


def expert_after_agent() -> ExpertAfter:
    reference = small_agent()
    return ExpertAfter(PointReach.obs_dim, PointReach.act_dim, reference.config,
                       point_reach_demonstrations(5, seed=1), seed=0)


def test_training_stops_once_the_success_target_held_for_patience_evaluations_in_process_and_online():
    loop = replace(LOOP, total_steps=3000, stop_at_success=0.9, stop_patience=3)
    in_process = expert_after_agent()
    reference = TrainingLoop(in_process, PointReach(), PointReach(), loop).run()
    successes = [r["success_rate"] for r in reference]
    first = successes.index(1.0)
    assert reference[first]["env_steps"] >= ExpertAfter.expert_from and 0.0 not in successes[first:]
    assert len(reference) == first + 3                     # the third success in a row was the last evaluation
    assert in_process.env_steps == reference[-1]["env_steps"] < loop.total_steps   # nothing trained after it

    online = expert_after_agent()
    learner = OnlineLearner(online, ["sim0"], POINT_REACH_STEPS, OnlineConfig(loop=loop, max_update_lag=0))
    FakeSims(["sim0"]).run(learner)
    assert learner.stopped_early and learner.finished
    assert [(r["env_steps"], r["success_rate"]) for r in learner.evaluation.rows] == \
        [(r["env_steps"], r["success_rate"]) for r in reference]
    assert online.env_steps == in_process.env_steps


def test_a_run_that_stopped_early_does_not_train_again_on_resume():
    loop = replace(LOOP, total_steps=3000, stop_at_success=0.9, stop_patience=2)
    held = [{"env_steps": 100, "success_rate": 0.9}, {"env_steps": 200, "success_rate": 1.0}]
    agent = small_agent()
    agent.env_steps = 200                                   # as resumed from the checkpoint after those
    assert TrainingLoop(agent, PointReach(), PointReach(), loop, earlier_evaluations=held).run() == []
    assert agent.env_steps == 200
    resumed = small_agent()
    resumed.env_steps = 200
    learner = OnlineLearner(resumed, ["sim0"], POINT_REACH_STEPS, OnlineConfig(loop=loop))
    learner.restore_evaluations(held)
    assert learner.start() == [] and learner.finished
    # Not held: one lucky evaluation, then a worse one.
    learner = OnlineLearner(small_agent(), ["sim0"], POINT_REACH_STEPS, OnlineConfig(loop=loop))
    learner.restore_evaluations([held[1], {"env_steps": 300, "success_rate": 0.5}])
    assert not learner.finished and len(learner.start()) == 1


def test_with_stop_confirm_the_policy_that_reached_the_target_is_confirmed_at_once_in_process_and_online():
    loop = replace(LOOP, total_steps=3000, stop_at_success=0.9, stop_patience=3, stop_confirm=True,
                   eval_give_up=True)
    in_process = expert_after_agent()
    reference = TrainingLoop(in_process, PointReach(), PointReach(), loop).run()
    last = reference[-3:]
    assert [r.get("confirms", 0) for r in last] == [0, 1, 2] and all(r["success_rate"] == 1.0 for r in last)
    assert len({(r["env_steps"], r["policy_version"]) for r in last}) == 1       # one policy, no training between
    assert in_process.env_steps == last[0]["env_steps"] >= ExpertAfter.expert_from
    failing = [r for r in reference if r["success_rate"] < loop.stop_at_success]
    assert failing and all(r["cut_after"] == 1 for r in failing)      # 3 of 4 at best after one failure: gave up
    in_a_row_agent = expert_after_agent()
    TrainingLoop(in_a_row_agent, PointReach(), PointReach(), replace(loop, stop_confirm=False)).run()
    assert in_process.env_steps < in_a_row_agent.env_steps                  # it stopped sooner

    online = expert_after_agent()
    learner = OnlineLearner(online, ["sim0"], POINT_REACH_STEPS, OnlineConfig(loop=loop, max_update_lag=0))
    sims = FakeSims(["sim0"])
    sims.run(learner)
    assert learner.stopped_early and online.env_steps == in_process.env_steps
    keys = ("env_steps", "success_rate", "cut_after", "confirms", "policy_version")
    assert [tuple(r.get(k) for k in keys) for r in learner.evaluation.rows] == \
        [tuple(r.get(k) for k in keys) for r in reference]
    eval_seeds = [seed for kind, _, seed, evaluation in sims.log if kind == "reset" and evaluation]
    episodes = loop.eval_episodes
    assert eval_seeds[-3 * episodes:] == [loop.eval_seed + i for i in range(3 * episodes)]   # disjoint layouts


def test_a_confirming_evaluation_left_owed_by_a_checkpoint_runs_first_on_resume():
    loop = replace(LOOP, total_steps=3000, stop_at_success=0.9, stop_patience=2, stop_confirm=True)
    resumed = small_agent()
    resumed.env_steps = 200
    learner = OnlineLearner(resumed, ["sim0"], POINT_REACH_STEPS, OnlineConfig(loop=loop))
    learner.restore_evaluations([{"env_steps": 100, "success_rate": 0.5}, {"env_steps": 200, "success_rate": 1.0}])
    assert learner.start() == [Reset("sim0", loop.eval_seed + loop.eval_episodes, evaluation=True)]


def test_with_several_simulators_an_evaluation_that_gave_up_waits_for_the_episodes_in_flight():
    loop = replace(LOOP, total_steps=3000, stop_at_success=0.9, stop_patience=3, stop_confirm=True,
                   eval_give_up=True)
    learner = OnlineLearner(expert_after_agent(), ["sim0", "sim1", "sim2"], POINT_REACH_STEPS,
                            OnlineConfig(loop=loop, max_update_lag=0))
    sims = FakeSims(["sim0", "sim1", "sim2"])
    sims.run(learner)
    rows = learner.evaluation.rows
    assert learner.stopped_early and [r.get("confirms", 0) for r in rows[-3:]] == [0, 1, 2]
    gave_up = [r for r in rows if "cut_after" in r]
    # Three started at once: each round that gave up counted the ones in flight too, and no more.
    assert gave_up and all(1 <= r["cut_after"] <= 3 and r["success_rate"] == 0.0 for r in gave_up)
    resets = [seed for kind, _, seed, evaluation in sims.log if kind == "reset" and evaluation]
    assert len(resets) == sum(r.get("cut_after", loop.eval_episodes) for r in rows if not r.get("repeated"))
