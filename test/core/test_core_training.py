"""The loop and the trainer CLI: a short run improves over its start; run directories resume."""
import json

import numpy as np
import torch

from dac_ros.core import AgentConfig, DACAgent, TD3Config, variant
from dac_ros.core.config import DiscriminatorConfig
from dac_ros.core.evaluation import evaluate
from dac_ros.core.toy import PointReach, point_reach_demonstrations
from dac_ros.core.training import (LoopConfig, TrainingLoop, confirmation_due, first_eval_seed, first_step_reaching,
                                  next_eval_step, target_held)
from dac_ros.train_cli import main


def test_short_dac_training_improves_over_the_start():
    demos = point_reach_demonstrations(10, seed=0)
    # A 1.5k-step budget leaves no room for the default 1000-update actor warm-up.
    cfg = variant("dac", AgentConfig(subsampling=1, start_steps=300,
                                     td3=TD3Config(actor_hidden=(64, 64), critic_hidden=(64, 64), actor_warmup_updates=0),
                                     discriminator=DiscriminatorConfig(hidden=(32, 32))))
    agent = DACAgent(PointReach.obs_dim, PointReach.act_dim, cfg, demos, seed=0)

    def distance() -> float:  # mean final distance to the goal over fixed episodes
        env, out = PointReach(), []
        for i in range(20):
            obs, _ = env.reset(seed=500 + i)
            done = False
            while not done:
                obs, _, term, trunc, _ = env.step(agent.act(obs, explore=False))
                done = term or trunc
            out.append(np.linalg.norm(obs[2:]))
        return float(np.mean(out))

    before = distance()
    TrainingLoop(agent, PointReach(), PointReach(),
                 LoopConfig(total_steps=1500, eval_every=1500, dense_eval_until=0, eval_episodes=5)).run()
    after = distance()
    assert after < 0.6 * before, (before, after)


def test_eval_schedule_is_dense_early():
    cfg = LoopConfig(eval_every=1000, dense_eval_every=250, dense_eval_until=1000)
    assert [next_eval_step(s, cfg) for s in (0, 249, 250, 999, 1000, 1500)] == [250, 250, 500, 1000, 2000, 2000]
    assert first_step_reaching([{"env_steps": 5, "s": 0.5}, {"env_steps": 9, "s": 0.95}], "s", 0.9) == 9


def test_the_success_target_holds_only_for_patience_evaluations_in_a_row():
    cfg = LoopConfig(stop_at_success=0.9, stop_patience=3)
    rows = lambda *rates: [{"success_rate": r} for r in rates]  # noqa: E731
    assert target_held(rows(0.2, 0.9, 0.95, 1.0), cfg)
    assert not target_held(rows(1.0), cfg)                          # one lucky evaluation
    assert not target_held(rows(1.0, 1.0), cfg)
    assert not target_held(rows(1.0, 1.0, 0.89), cfg)               # the latest fell short
    assert not target_held(rows(1.0, 0.8, 1.0, 1.0), cfg)           # not in a row
    assert not target_held(rows(1.0, 1.0, 1.0), LoopConfig(stop_at_success=0.0))   # 0: never stops early
    assert target_held(rows(0.5, 1.0), LoopConfig(stop_at_success=1.0, stop_patience=1))


class Unversioned(DACAgent):
    """The same agent without a policy version: every evaluation runs."""
    policy_version = None


class CountingResets(PointReach):
    resets = 0

    def reset(self, *args, **kwargs):
        CountingResets.resets += 1
        return super().reset(*args, **kwargs)


def test_an_evaluation_of_a_policy_that_has_not_changed_is_repeated_and_finds_what_running_it_finds():
    """Before the actor's first update every evaluation would find what the first one found: it is
    repeated (marked so) and runs no episode; from the first actor step on, each one runs. The
    curve is the very one of a run that evaluates every time."""
    cfg = variant("dac", AgentConfig(start_steps=100, td3=TD3Config(actor_hidden=(32, 32), critic_hidden=(32, 32),
                                                                    actor_warmup_updates=300)))
    loop = LoopConfig(total_steps=800, eval_every=100, dense_eval_until=0, eval_episodes=3)
    demos = point_reach_demonstrations(5, seed=1)
    curves = {}
    for kind in (DACAgent, Unversioned):
        CountingResets.resets = 0
        rows = TrainingLoop(kind(PointReach.obs_dim, PointReach.act_dim, cfg, demos, seed=0), PointReach(),
                            CountingResets(), loop).run()
        curves[kind] = rows, CountingResets.resets
    rows, resets = curves[DACAgent]
    every, every_resets = curves[Unversioned]
    repeated = [bool(r.get("repeated")) for r in rows]
    assert repeated[0] is False and any(repeated) and not all(repeated[1:])
    for before, row in zip(rows, rows[1:]):
        assert row.get("repeated", False) == (row["policy_version"] == before["policy_version"])
    assert rows[-1]["policy_version"] > 0
    assert resets == loop.eval_episodes * repeated.count(False)
    assert every_resets == loop.eval_episodes * len(every) > resets and not any(r.get("repeated") for r in every)
    assert [(r["env_steps"], r["success_rate"], r["mean_return"], r["mean_length"]) for r in rows] == \
        [(r["env_steps"], r["success_rate"], r["mean_return"], r["mean_length"]) for r in every]


def test_a_repeated_evaluation_is_not_another_one_in_a_row_for_the_early_stop():
    cfg = LoopConfig(stop_at_success=0.9, stop_patience=2)
    assert not target_held([{"success_rate": 1.0}, {"success_rate": 1.0, "repeated": True}], cfg)
    assert target_held([{"success_rate": 1.0}, {"success_rate": 1.0, "repeated": True}, {"success_rate": 0.95}], cfg)


class OneStepEpisodes:
    """Episodes of one step whose success is fixed by the reset seed (``outcomes[seed]``)."""

    def __init__(self, outcomes):
        self.outcomes, self.seeds = outcomes, []

    def reset(self, seed):
        self.seeds.append(seed)
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        success = self.outcomes[self.seeds[-1]]
        return np.zeros(2, dtype=np.float32), float(success), True, False, {"success": success}


def test_an_evaluation_gives_up_once_it_cannot_reach_the_target_and_its_verdict_never_changes():
    rng = np.random.default_rng(0)
    policy = lambda obs: np.zeros(1)  # noqa: E731
    for trial in range(300):
        episodes, target = int(rng.integers(1, 40)), float(rng.choice([0.5, 0.8, 0.9, 1.0]))
        outcomes = list(rng.random(episodes) < rng.random())
        full = evaluate(OneStepEpisodes(outcomes), policy, episodes, seed=0)
        env = OneStepEpisodes(outcomes)
        cut = evaluate(env, policy, episodes, seed=0, give_up_below=target)
        assert (cut.success_rate >= target) == (full.success_rate >= target), (outcomes, target)
        assert cut.success_rate <= full.success_rate
        if cut.cut_after is None:
            assert cut.success_rate == full.success_rate and len(env.seeds) == episodes
        else:   # it stopped at the first episode after which the target was out of reach
            ran = cut.cut_after
            assert len(env.seeds) == ran < episodes and cut.as_dict()["cut_after"] == ran
            assert (sum(outcomes[:ran]) + episodes - ran) / episodes < target
            assert (sum(outcomes[:ran - 1]) + episodes - ran + 1) / episodes >= target
    still = evaluate(OneStepEpisodes([False] * 30), policy, 30, seed=0, give_up_below=0.9)
    assert still.cut_after == 4 and still.success_rate == 0.0     # 26 left after 4 failures: 0.87 at best
    assert "cut_after" not in evaluate(OneStepEpisodes([True] * 30), policy, 30, 0, give_up_below=0.9).as_dict()


def test_a_confirming_evaluation_is_due_after_one_that_reached_the_target_until_it_held():
    cfg = LoopConfig(stop_at_success=0.9, stop_patience=3, stop_confirm=True, eval_seed=100, eval_episodes=30)
    rows = lambda *rates: [{"success_rate": r} for r in rates]  # noqa: E731
    assert confirmation_due(rows(0.5), cfg) == 0
    assert confirmation_due(rows(0.5, 0.95), cfg) == 1
    assert confirmation_due(rows(0.95, 1.0), cfg) == 2
    assert confirmation_due(rows(0.95, 1.0, 0.9), cfg) == 0          # held: the run stops
    assert confirmation_due(rows(1.0, 0.8), cfg) == 0                # it fell short: train on
    assert confirmation_due(rows(0.95) + [{"success_rate": 1.0, "repeated": True}], cfg) == 1   # not another one
    assert confirmation_due(rows(0.95), LoopConfig(stop_at_success=0.9)) == 0        # stop_confirm off
    assert confirmation_due(rows(1.0), LoopConfig(stop_confirm=True)) == 0           # no target
    assert [first_eval_seed(k, cfg) for k in range(3)] == [100, 130, 160]           # disjoint layouts


def test_evaluation_counts_success_and_return():
    env = PointReach()
    toward_goal = lambda obs: np.clip(obs[2:] / env.step_size, -1, 1)  # noqa: E731
    result = evaluate(env, toward_goal, episodes=5, seed=0)
    assert result.success_rate == 1.0 and result.mean_return == 1.0
    assert result.normalized_return(0.0, 1.0) == 1.0


def test_trainer_writes_a_run_directory_and_resumes(tmp_path):
    run = tmp_path / "run"
    common = ["--task", "point-reach", "--hidden", "32,32", "--disc-hidden", "16,16", "--start-steps", "50",
              "--eval-episodes", "3", "--eval-every", "100", "--dense-eval-until", "0", "--no-progress"]
    assert main([*common, "--steps", "120", "--run-dir", str(run), "--demos", "3"]) == 0
    config = json.loads((run / "config.json").read_text())
    assert config["algo"] == "dac" and config["demos"]["subsampling"] == 1
    assert (run / "curve.png").stat().st_size > 0
    state = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)  # no code executed on load
    assert state["counters"]["env_steps"] == 120
    assert main(["--resume", str(run), "--steps", "200", "--no-progress"]) == 0
    state = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)
    assert state["counters"]["env_steps"] == 200
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert {"eval", "episode"} <= {r["kind"] for r in rows}
    assert max(r["env_steps"] for r in rows if r["kind"] == "eval") == 200


def test_trainer_runs_behavioural_cloning(tmp_path):
    run = tmp_path / "bc"
    assert main(["--task", "point-reach", "--algo", "bc", "--steps", "50", "--hidden", "16,16", "--demos", "3",
                 "--eval-every", "25", "--dense-eval-until", "0", "--eval-episodes", "2", "--run-dir", str(run),
                 "--no-progress"]) == 0
    assert torch.load(run / "checkpoints" / "latest.pt", weights_only=True)["kind"] == "bc"


def test_best_checkpoint_follows_the_best_evaluation(tmp_path):
    from dac_ros.run_dir import Run

    run = Run(tmp_path / "run")
    agent = DACAgent(PointReach.obs_dim, PointReach.act_dim, variant("td3"), seed=0)
    best = run.checkpoints / "best.pt"
    assert run.record_evaluation(agent, {"env_steps": 0, "success_rate": 0.2})
    first = best.stat().st_mtime_ns
    assert not run.record_evaluation(agent, {"env_steps": 10, "success_rate": 0.1})   # worse: kept
    assert not run.record_evaluation(agent, {"env_steps": 20, "success_rate": 0.2})   # a tie: the earlier stays
    assert best.stat().st_mtime_ns == first
    agent.env_steps = 30
    assert run.record_evaluation(agent, {"env_steps": 30, "success_rate": 0.5})
    state = torch.load(best, weights_only=True)
    assert state["counters"]["env_steps"] == 30 and "replay" not in state
    assert [r["env_steps"] for r in run.evaluations()] == [0, 10, 20, 30]


def test_trainer_flags_reach_the_agent_config():
    from dac_ros.train_cli import build_parser, resolve_settings

    td3 = resolve_settings(build_parser().parse_args(["--task", "point-reach"]))["agent"]["td3"]
    assert td3["gamma"] == 0.99 and td3["critic_layer_norm"] is False   # the paper's settings by default
    loop = resolve_settings(build_parser().parse_args(["--task", "point-reach"]))["loop"]
    assert loop["stop_at_success"] == 0.0    # trains for --steps unless asked to stop early
    assert (loop["stop_confirm"], loop["eval_give_up"]) == (False, False)
    loop = resolve_settings(build_parser().parse_args(["--task", "point-reach", "--stop-at-success", "0.9",
                                                       "--stop-patience", "4", "--stop-confirm",
                                                       "--eval-give-up"]))["loop"]
    assert (loop["stop_at_success"], loop["stop_patience"], loop["stop_confirm"], loop["eval_give_up"]) == \
        (0.9, 4, True, True)
    args = build_parser().parse_args(["--task", "point-reach", "--gamma", "0.95", "--critic-layer-norm"])
    td3 = resolve_settings(args)["agent"]["td3"]
    assert td3["gamma"] == 0.95 and td3["critic_layer_norm"] is True


def test_a_preset_sets_the_trainers_defaults_and_the_flags_still_apply():
    from dac_ros.core.absorbing import IDLE_ACTION
    from dac_ros.train_cli import parse_args, resolve_settings

    def agent(*flags):
        return resolve_settings(parse_args(["--task", "point-reach", *flags]))["agent"]

    paper, teleop = agent(), agent("--preset", "teleop")
    assert (paper["expert_absorbing_weight"], paper["idle_action"], paper["discriminator"]["gradient_penalty"],
            paper["td3"]["exploration_noise"]) == (1.0, IDLE_ACTION, 10.0, 0.1)
    assert (teleop["expert_absorbing_weight"], teleop["idle_action"], teleop["discriminator"]["gradient_penalty"],
            teleop["td3"]["exploration_noise"]) == (4.0, 0.05, 1.0, 0.2)
    assert {k: v for k, v in teleop["td3"].items() if k != "exploration_noise"} == \
        {k: v for k, v in paper["td3"].items() if k != "exploration_noise"}     # nothing else changes
    mixed = agent("--preset", "teleop", "--gradient-penalty", "5", "--set", "agent.td3.exploration_noise=0.3")
    assert mixed["discriminator"]["gradient_penalty"] == 5.0 and mixed["td3"]["exploration_noise"] == 0.3
    assert mixed["expert_absorbing_weight"] == 4.0
    assert resolve_settings(parse_args(["--task", "point-reach", "--preset", "teleop"]))["preset"] == "teleop"


def test_any_agent_setting_can_be_set_by_its_learner_parameter_name(tmp_path, capsys):
    from dac_ros.train_cli import build_parser, resolve_settings

    def agent(*flags):
        return resolve_settings(build_parser().parse_args(["--task", "point-reach", *flags]))["agent"]

    a = agent("--set", "agent.td3.actor_warmup_updates=250", "--set", "agent.td3.actor_hidden=[64, 32]",
              "--set", "agent.device=cpu", "--gamma", "0.9", "--set", "agent.td3.gamma=0.97")
    assert a["td3"]["actor_warmup_updates"] == 250 and tuple(a["td3"]["actor_hidden"]) == (64, 32)
    assert a["td3"]["critic_hidden"] == agent()["td3"]["critic_hidden"]     # the rest as without --set
    assert a["td3"]["gamma"] == 0.97                                        # --set comes after the flags
    assert a["device"] == "cpu"
    for bad, says in [("agent.td3.actor_warmup=3", "expected agent.NAME=VALUE"),
                      ("agent.reward=gail", "expected agent.NAME=VALUE"),        # --algo picks the reward
                      ("agent.td3.actor_warmup_updates=-1", "must be >= 0"),
                      ("agent.td3.actor_warmup_updates=abc", "must be of type int")]:
        assert main(["--task", "point-reach", "--set", bad, "--run-dir", str(tmp_path / "r"), "--no-progress"]) == 1
        err = capsys.readouterr().err.strip()
        assert says in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "r").exists()


def test_an_impossible_success_target_is_one_line_and_exit_1(tmp_path, capsys):
    assert main(["--task", "point-reach", "--stop-at-success", "1.5", "--run-dir", str(tmp_path / "r"),
                 "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert "stop_at_success" in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "r").exists()
