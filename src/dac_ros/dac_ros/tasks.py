"""Tasks, their demonstrations and their seeds: the one place the trainer, the learner node
and the benchmarks get them from. Plain library code: errors are ordinary exceptions
(``ValueError``, ``FileNotFoundError``), which the command-line tools and nodes turn
into one line and a non-zero exit.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

KUKA_PREFIX = "Kuka"
TOY_TASK = "point-reach"

# ------------------------------------------------------------------ seed streams
# Every environment reset the project asks for belongs to one stream, and no two streams
# share a seed, so no evaluation ever replays a layout a learner trained on or a
# demonstration showed. The fixed streams are the same for every run seed, so runs of
# different seeds are scored on the same layouts; the per-seed ones take one block per seed.

#: Training episodes of run seed ``s``: ``train_seed(s) + k``. At most this many
#: training episodes per run keep two seeds' streams apart.
TRAIN_SEED_STRIDE = 100_003
#: Evaluations during training (the curves, ``best.pt``): ``EVAL_SEED + i``.
EVAL_SEED = 1_000_000
#: Rollouts drawn for a GIF: ``SHOW_SEED + i``.
SHOW_SEED = 2_000_000
#: The held-out test of the checkpoint a user deploys: ``HELD_OUT_SEED + i``.
HELD_OUT_SEED = 3_000_000
#: Checkpoint selection, kept apart from the held-out test: ``VALIDATION_SEED + i``.
VALIDATION_SEED = 4_000_000
#: Demonstrations recorded for run seed ``s``: ``demo_seed(s) + k``.
DEMO_SEED = 10_000_000
#: Demonstrations per seed that stay inside the seed's block.
DEMO_SEED_STRIDE = 10_000
#: The fixed and demonstration streams live in ``[EVAL_SEED, RESERVED_END)``.
RESERVED_END = 100_000_000
#: Training streams of seeds that would reach into the reserved blocks start here instead:
#: past every 32-bit seed, where the scripted experts' hashed episode seeds
#: (``dac_kuka_sim.experts.episode_seeds``, 32 bits) never land.
SHIFTED_TRAIN_BASE = 2 ** 32
_UNSHIFTED_SEEDS = (EVAL_SEED - TRAIN_SEED_STRIDE) // TRAIN_SEED_STRIDE + 1  # seeds 0-9


def _check_seed(seed: int) -> int:
    if int(seed) != seed or seed < 0:
        raise ValueError(f"a run seed is a non-negative integer, got {seed!r}")
    return int(seed)


def train_seed(seed: int) -> int:
    """The first training-episode reset seed of a run with agent seed ``seed``.

    ``seed * TRAIN_SEED_STRIDE``, below :data:`EVAL_SEED` for seeds 0-9, and from
    :data:`SHIFTED_TRAIN_BASE` on for larger seeds.
    """
    seed = _check_seed(seed)
    return seed * TRAIN_SEED_STRIDE + (0 if seed < _UNSHIFTED_SEEDS else SHIFTED_TRAIN_BASE)


def demo_seed(seed: int) -> int:
    """The first reset seed of the demonstrations recorded for run seed ``seed`` (below 9000)."""
    seed = _check_seed(seed)
    limit = (RESERVED_END - DEMO_SEED) // DEMO_SEED_STRIDE
    if seed >= limit:
        raise ValueError(f"demonstration seeds go up to {limit - 1}, got {seed}")
    return DEMO_SEED + seed * DEMO_SEED_STRIDE


def make_env(task: str, env_kwargs: dict[str, Any] | None = None) -> Any:
    """An environment of ``task`` whose actions are in ``[-1, 1]``: a Kuka task (dac_kuka_sim),
    the toy ``point-reach``, or any gymnasium id (actions rescaled)."""
    env_kwargs = dict(env_kwargs or {})
    if task == TOY_TASK:
        from dac_ros.core.toy import PointReach

        return PointReach(**env_kwargs)
    import gymnasium as gym

    if task.startswith(KUKA_PREFIX):
        try:
            import dac_kuka_sim  # noqa: F401  (registers the tasks)
        except ImportError as exc:
            raise ValueError(f"task {task} needs the dac_kuka_sim package ({exc})") from None
        task = f"dac_kuka_sim/{task}"
    try:
        env = gym.make(task, **env_kwargs)
    except gym.error.Error as exc:
        raise ValueError(f"unknown task {task!r}: {exc}") from None
    low, high = env.action_space.low, env.action_space.high
    if (low != -1).any() or (high != 1).any():
        env = gym.wrappers.RescaleAction(env, -1.0, 1.0)
    return env


def env_dims(env: Any) -> tuple[int, int]:
    """(observation size, action size) of a gymnasium environment or the toy task."""
    if hasattr(env, "observation_space"):
        return int(env.observation_space.shape[0]), int(env.action_space.shape[0])
    return int(env.obs_dim), int(env.act_dim)


def load_demonstrations(task: str, source: str | Sequence[str], count: int | None = None,
                        noise: float | None = None, seed: int = 0,
                        env_kwargs: dict[str, Any] | None = None) -> list:
    """Demonstrations of ``task`` as core :class:`~dac_ros.core.episodes.Episode` objects.

    ``source``: ``"scripted"`` (the task's scripted expert, ``count`` episodes with action
    noise ``noise``, seeded); a ``.pt`` file (a list of episode dicts, loaded with
    ``weights_only``); an ``.npz`` demonstration file; or recorded bags (a bag, a session
    directory, a glob, or a list of them: the successful complete episodes of ``task``).
    ``count`` keeps the first ``count`` (all when ``None``).
    """
    from dac_ros.core.episodes import Episode

    env_kwargs = dict(env_kwargs or {})
    kwargs = {} if noise is None else {"noise": noise}
    if isinstance(source, str) and source == "scripted":
        if count is None:
            raise ValueError("scripted demonstrations need a count")
        if task == TOY_TASK:
            from dac_ros.core.toy import point_reach_demonstrations

            return point_reach_demonstrations(count, seed=seed, **kwargs, **env_kwargs)
        if task.startswith(KUKA_PREFIX):
            from dac_kuka_sim.experts import collect_demonstrations

            return [Episode.from_dict(d) for d in collect_demonstrations(task, count, seed=seed, **kwargs,
                                                                         **env_kwargs)]
        raise ValueError(f"no scripted expert for {task}; give a demonstration file or bags")
    paths = [source] if isinstance(source, (str, Path)) else list(source)
    if len(paths) == 1 and str(paths[0]).endswith(".pt"):
        episodes = _load_pt(Path(paths[0]))
    elif len(paths) == 1 and str(paths[0]).endswith(".npz"):
        from dac_ros.demo_files import load_npz_demonstrations

        episodes = load_npz_demonstrations(paths[0], count)
    else:
        from dac_ros.bags import read_demonstrations as read_bags

        episodes = read_bags(paths, task)
    return episodes if count is None else episodes[:count]


def _load_pt(path: Path) -> list:
    import pickle

    import torch

    from dac_ros.core.episodes import Episode

    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such demonstration file")
    try:
        episodes = torch.load(path, weights_only=True)
        return [Episode.from_dict({k: (v.numpy() if hasattr(v, "numpy") else v) for k, v in d.items()})
                for d in episodes]
    except (pickle.UnpicklingError, RuntimeError, EOFError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: not a demonstration file of episode dicts "
                         f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
