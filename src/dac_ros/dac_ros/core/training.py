"""The in-process training loop: environment stepping, the agent's schedule, evaluation.

No file I/O, no ROS: results leave through callbacks (the trainer CLI writes them
to a run directory). The environment is any gymnasium environment whose actions
are in ``[-1, 1]`` (wrap others with ``gymnasium.wrappers.RescaleAction``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from dac_ros.core.agent import DACAgent
from dac_ros.core.bc import BCAgent
from dac_ros.core.evaluation import evaluate, repeat_if_unchanged, version_field
from dac_ros.settings import documented, non_negative, positive, unit_interval

Callback = Callable[[dict[str, Any]], None]


@dataclass
class LoopConfig:
    """How long to train and how to evaluate."""

    total_steps: int = documented(20_000, "environment steps to train for (BC: gradient steps)", non_negative)
    eval_every: int = documented(1_000, "environment steps between evaluations", positive)
    dense_eval_every: int = documented(250, "environment steps between evaluations before dense_eval_until (0: none)", non_negative)
    dense_eval_until: int = documented(5_000, "evaluate every dense_eval_every steps until this step", non_negative)
    eval_episodes: int = documented(50, "evaluation episodes, no exploration noise (paper: 10)", positive)
    eval_seed: int = documented(1_000_000, "evaluation episode i resets with seed eval_seed + i (same starts each time)")
    train_seed: int = documented(0, "training episode k resets with seed train_seed + k")
    stop_at_success: float = documented(
        0.0, "stop before total_steps once stop_patience evaluations in a row reach this success rate "
             "(0: never stop early)", unit_interval)
    stop_patience: int = documented(3, "evaluations in a row that must reach stop_at_success (one lucky "
                                       "evaluation does not stop the run)", positive)
    stop_confirm: bool = documented(
        False, "an evaluation that reaches stop_at_success is followed at once, with no training in between, "
               "by the next of the stop_patience evaluations: the same policy on fresh layouts (seeds "
               "eval_seed + k * eval_episodes + i for the k-th in a row), so the run stops at the first policy "
               "that held the target on stop_patience disjoint sets of layouts; false: each comes eval_every "
               "env steps later, on the same layouts")
    eval_give_up: bool = documented(
        False, "end an evaluation as soon as it can no longer reach stop_at_success (its row's cut_after: the "
               "episodes run; its success rate counts the others as failures, a lower bound); no stop decision "
               "changes, the evaluations of a policy far from the target cost a few episodes")


def target_held(evaluations: list[dict[str, Any]], cfg: LoopConfig) -> bool:
    """The last ``cfg.stop_patience`` evaluations all reached ``cfg.stop_at_success`` (never when it is 0).
    A repeated row (:func:`repeat_if_unchanged`: the same policy as the row before) is not another one."""
    recent = [row for row in evaluations if not row.get("repeated")][-cfg.stop_patience:]
    return (cfg.stop_at_success > 0 and len(recent) == cfg.stop_patience
            and all(row["success_rate"] >= cfg.stop_at_success for row in recent))


def confirmation_due(evaluations: list[dict[str, Any]], cfg: LoopConfig) -> int:
    """With ``cfg.stop_confirm``: how many evaluations in a row (repeated rows aside) reached the target
    while it has not held yet, i.e. the ``k`` of the confirming evaluation due at once; 0: none is due."""
    if not cfg.stop_confirm or target_held(evaluations, cfg):
        return 0
    recent = [row for row in evaluations if not row.get("repeated")]
    k = 0
    while k < len(recent) and recent[-1 - k]["success_rate"] >= cfg.stop_at_success > 0:
        k += 1
    return k


def first_eval_seed(k: int, cfg: LoopConfig) -> int:
    """The seed of episode 0 of the ``k``-th confirming evaluation (0: an ordinary one)."""
    return cfg.eval_seed + k * cfg.eval_episodes


def give_up_below(cfg: LoopConfig) -> float | None:
    """The success rate an evaluation gives up below (``eval_give_up``), or None: it never does."""
    return cfg.stop_at_success if cfg.eval_give_up and cfg.stop_at_success > 0 else None


def next_eval_step(steps: int, cfg: LoopConfig) -> int:
    """The first evaluation point strictly after ``steps``."""
    if steps < cfg.dense_eval_until and cfg.dense_eval_every > 0:
        candidate = (steps // cfg.dense_eval_every + 1) * cfg.dense_eval_every
        if candidate <= cfg.dense_eval_until:
            return candidate
    return (steps // cfg.eval_every + 1) * cfg.eval_every


def early_stop_note(cfg: LoopConfig) -> str:
    """What a run that stopped early says about it."""
    where = " of one policy on disjoint layouts" if cfg.stop_confirm else ""
    return (f"stopped early: {cfg.stop_patience} evaluations in a row{where} at success >= "
            f"{cfg.stop_at_success:g}")


class TrainingLoop:
    """Trains a :class:`DACAgent` on ``env`` and evaluates it on ``eval_env``.

    Callbacks (all optional) receive one flat dict each:
    ``on_episode`` after every training episode (its return, success, length and the
    update statistics), ``on_eval`` after every evaluation, ``on_progress`` with the
    environment step count after every step, ``on_boundary`` (no argument) between
    episodes, once the episode's updates and any evaluation are done: the point where a
    checkpoint resumes exactly as if training had never stopped.
    """

    def __init__(self, agent: DACAgent, env: Any, eval_env: Any, cfg: LoopConfig,
                 on_episode: Callback | None = None, on_eval: Callback | None = None,
                 on_progress: Callable[[int], None] | None = None,
                 on_boundary: Callable[[], None] | None = None,
                 earlier_evaluations: list[dict[str, Any]] | None = None):
        """``earlier_evaluations``: a resumed run's, so that the early stop counts them."""
        self.agent, self.env, self.eval_env, self.cfg = agent, env, eval_env, cfg
        self.on_episode, self.on_eval, self.on_progress = on_episode, on_eval, on_progress
        self.on_boundary = on_boundary
        self.earlier = list(earlier_evaluations or [])
        self.evaluations: list[dict[str, Any]] = []

    @property
    def stopped_early(self) -> bool:
        """The success target held (``stop_at_success``): training is over before ``total_steps``."""
        return target_held(self.earlier + self.evaluations, self.cfg)

    def evaluate(self) -> dict[str, Any]:
        """One evaluation: run, or repeated when the policy has not changed (never the last one); then,
        with ``stop_confirm``, its confirming evaluations (before the last one, none)."""
        agent = self.agent
        policy_version = getattr(agent, "policy_version", None)
        final = agent.env_steps >= self.cfg.total_steps
        row = None if final else repeat_if_unchanged(self.earlier + self.evaluations, policy_version,
                                                     agent.env_steps, agent.episodes)

        def record(row: dict[str, Any]) -> list[dict[str, Any]]:
            self.evaluations.append(row)
            if self.on_eval:
                self.on_eval(row)
            return self.earlier + self.evaluations

        return evaluate_and_confirm(
            lambda k: {"env_steps": agent.env_steps, "episodes": agent.episodes,
                       **policy_evaluation(self.eval_env, agent, self.cfg, k), **version_field(policy_version),
                       **confirming(k)},
            record, self.cfg, final, first=row)

    def run(self) -> list[dict[str, Any]]:
        """Train until ``total_steps`` environment steps (counting those of a resumed agent), or until
        the success target held (``stop_at_success``, checked after every evaluation)."""
        agent, cfg = self.agent, self.cfg
        if agent.env_steps == 0:
            self.evaluate()
        next_eval = next_eval_step(agent.env_steps, cfg)
        while agent.env_steps < cfg.total_steps and not self.stopped_early:
            obs, info = self.env.reset(seed=cfg.train_seed + agent.episodes)
            total, length, done = 0.0, 0, False
            stats: dict[str, float] = {}
            while not done:
                action = agent.act(obs, explore=True)
                next_obs, reward, terminated, truncated, info = self.env.step(action)
                agent.observe(obs, action, next_obs, terminated, truncated, reward=float(reward))
                obs, total, length = next_obs, total + float(reward), length + 1
                done = terminated or truncated or agent.env_steps >= cfg.total_steps
                if self.on_progress:
                    self.on_progress(agent.env_steps)
                if agent.config.schedule == "step":
                    stats = agent.update() or stats
            if not (terminated or truncated):  # cut by the step budget: close the episode for the schedule
                agent.end_episode()
            stats = agent.update() or stats
            if self.on_episode:
                self.on_episode({"env_steps": agent.env_steps, "episodes": agent.episodes, "return": total,
                                 "length": length, "success": float(bool(info.get("success", False))),
                                 **stats})
            if agent.env_steps >= next_eval or agent.env_steps >= cfg.total_steps:
                self.evaluate()
                next_eval = next_eval_step(agent.env_steps, cfg)
            if self.on_boundary:
                self.on_boundary()
        return self.evaluations


def train_bc(agent: BCAgent, eval_env: Any, cfg: LoopConfig, on_eval: Callback | None = None,
             on_progress: Callable[[int], None] | None = None,
             earlier_evaluations: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Behavioural cloning: ``cfg.total_steps`` gradient steps, evaluated on the same schedule
    (read as gradient steps), stopping early as :class:`TrainingLoop` does; it never interacts
    with the environment while training."""
    earlier = list(earlier_evaluations or [])
    rows: list[dict[str, Any]] = []

    def record(row: dict[str, Any]) -> list[dict[str, Any]]:
        rows.append(row)
        if on_eval:
            on_eval(row)
        return earlier + rows

    def do_eval(stats: dict[str, float]) -> None:
        evaluate_and_confirm(lambda k: {"env_steps": 0, "bc_steps": agent.steps,
                                        **policy_evaluation(eval_env, agent, cfg, k), **stats, **confirming(k)},
                             record, cfg, final=agent.steps >= cfg.total_steps)

    if agent.steps == 0:
        do_eval({})
    while agent.steps < cfg.total_steps and not target_held(earlier + rows, cfg):
        target = min(next_eval_step(agent.steps, cfg), cfg.total_steps)
        stats = agent.update(target - agent.steps)
        if on_progress:
            on_progress(agent.steps)
        do_eval(stats)
    return rows


def policy_evaluation(env: Any, agent: Any, cfg: LoopConfig, k: int = 0) -> dict[str, Any]:
    """``agent``'s noise-free policy on the ``k``-th evaluation's layouts (:func:`first_eval_seed`), giving
    up as ``cfg.eval_give_up`` says: the keys of ``EvalResult.as_dict``."""
    return evaluate(env, lambda o: agent.act(o, explore=False), cfg.eval_episodes, first_eval_seed(k, cfg),
                    give_up_below(cfg)).as_dict()


def evaluate_and_confirm(run: Callable[[int], dict[str, Any]], record: Callable[[dict[str, Any]], list[dict[str, Any]]],
                         cfg: LoopConfig, final: bool, first: dict[str, Any] | None = None) -> dict[str, Any]:
    """An evaluation, ``first`` or else ``run(0)``, then (with ``stop_confirm``, unless ``final``) the
    confirming ones due after it, ``run(k)``, at once. ``record`` keeps a row and returns every row so far.
    Returns the last row."""
    row = run(0) if first is None else first
    while True:
        so_far = record(row)
        k = 0 if final else confirmation_due(so_far, cfg)
        if not k:
            return row
        row = run(k)


def episodes_run(row: dict[str, Any], cfg: LoopConfig) -> int:
    """The episodes an evaluation row ran: none when repeated, ``cut_after`` when it gave up."""
    return 0 if row.get("repeated") else int(row.get("cut_after", cfg.eval_episodes))


def confirming(k: int) -> dict[str, int]:
    """The ``confirms`` entry of a confirming evaluation's row (the ``k``-th in a row; none for 0)."""
    return {"confirms": k} if k else {}


def episodes_note(row: dict[str, Any], cfg: LoopConfig) -> str:
    """How many episodes an evaluation row stands for, in words (``cut_after``, ``confirms``)."""
    note = (f"gave up after {row['cut_after']} of {cfg.eval_episodes} episodes" if "cut_after" in row
            else f"{cfg.eval_episodes} episodes")
    return note + (f", confirmation {row['confirms']} on fresh layouts" if row.get("confirms") else "")


def first_step_reaching(evaluations: list[dict[str, Any]], key: str, threshold: float) -> int | None:
    """The first ``env_steps`` whose ``key`` is at least ``threshold`` (``None`` if never)."""
    for row in evaluations:
        if row[key] >= threshold:
            return int(row["env_steps"])
    return None

