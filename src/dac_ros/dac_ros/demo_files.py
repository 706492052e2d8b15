"""Expert demonstration files (``.npz``) as core :class:`~dac_ros.core.episodes.Episode` objects.

A file holds ``N`` trajectories laid end to end (``benchmarks/mujoco_experts.py export``
writes them), as plain arrays only:

* ``observations``, ``actions``, ``next_observations``: ``(T_total, dim)`` numbers;
* ``lengths``: ``(N,)`` integers >= 1 summing to ``T_total``;
* ``terminated``: ``(N,)`` booleans, the trajectory ended in a true terminal state;
* ``truncated`` (optional, informative): ``(N,)`` booleans, it ended on a time limit;
* ``rewards`` (optional): ``(T_total,)`` environment rewards.

Every trajectory that did not terminate is read as truncated (a time limit, or cut
short): it gets no absorbing state. One that both terminated and hit the time limit
on its last step terminated. The file is opened with ``allow_pickle=False``, so loading
one runs no code; a file holding pickled objects is refused. Next to it, a ``.json``
provenance file records the expert's and a random policy's return (the 1 and the 0 of
the paper's normalised score), read by :func:`read_provenance`.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from dac_ros.core.episodes import Episode

STEP_ARRAYS = ("observations", "actions", "next_observations")
TRAJECTORY_ARRAYS = ("lengths", "terminated")


def select_trajectories(available: int, count: int, seed: int | None) -> list[int]:
    """Indices of the ``count`` trajectories to use out of ``available``: the first ones
    without a seed, else ``count`` distinct ones drawn with ``numpy.random.default_rng(seed)``
    (in increasing order)."""
    if not 1 <= count <= available:
        raise ValueError(f"asked for {count} trajectories, the file has {available}")
    if seed is None:
        return list(range(count))
    return sorted(int(i) for i in np.random.default_rng(seed).choice(available, size=count, replace=False))


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise ValueError(f"{path}: no such demonstration file")
    try:
        if not zipfile.is_zipfile(path):
            raise ValueError(f"{path}: not an .npz demonstration file (not a zip archive)")
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except ValueError as exc:
        if str(exc).startswith(str(path)):
            raise
        if "allow_pickle" in str(exc):
            raise ValueError(f"{path}: holds pickled objects; only plain arrays are read") from None
        raise ValueError(f"{path}: not a readable .npz demonstration file ({exc})") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ValueError(f"{path}: not a readable .npz demonstration file ({exc})") from None
    if not arrays:
        raise ValueError(f"{path}: not a readable .npz demonstration file (no arrays)")
    return arrays


def _flags(path: Path, arrays: dict[str, np.ndarray], key: str, count: int) -> None:
    a = arrays[key]
    ok = a.shape == (count,) and (a.dtype == np.bool_ or (np.issubdtype(a.dtype, np.integer)
                                                          and np.isin(a, (0, 1)).all()))
    if not ok:
        raise ValueError(f"{path}: '{key}' must be {count} booleans, got shape {a.shape} ({a.dtype})")


def _check(path: Path, arrays: dict[str, np.ndarray]) -> None:
    missing = [k for k in (*STEP_ARRAYS, *TRAJECTORY_ARRAYS) if k not in arrays]
    if missing:
        raise ValueError(f"{path}: lacks the arrays {missing}")
    lengths = arrays["lengths"]
    if lengths.ndim != 1 or len(lengths) == 0 or not np.issubdtype(lengths.dtype, np.integer) or lengths.min() < 1:
        raise ValueError(f"{path}: 'lengths' must be a non-empty 1-d array of integers >= 1")
    total = int(lengths.sum())
    for key in STEP_ARRAYS:
        a = arrays[key]
        if a.ndim != 2 or a.shape[0] != total or not np.issubdtype(a.dtype, np.number):
            raise ValueError(f"{path}: '{key}' has shape {a.shape} ({a.dtype}), expected ({total}, dim) numbers "
                             f"(the lengths sum to {total})")
    if arrays["next_observations"].shape != arrays["observations"].shape:
        raise ValueError(f"{path}: 'next_observations' {arrays['next_observations'].shape} differs from "
                         f"'observations' {arrays['observations'].shape}")
    for key in ("terminated", "truncated"):
        if key in arrays:
            _flags(path, arrays, key, len(lengths))
    if "rewards" in arrays and (arrays["rewards"].shape != (total,)
                                or not np.issubdtype(arrays["rewards"].dtype, np.number)):
        raise ValueError(f"{path}: 'rewards' has shape {arrays['rewards'].shape}, expected ({total},)")
    for key in (*STEP_ARRAYS, "rewards"):
        if key in arrays and not np.all(np.isfinite(arrays[key])):
            raise ValueError(f"{path}: '{key}' holds non-finite values")


def load_npz_demonstrations(path: str | Path, count: int | None = None, seed: int | None = None) -> list[Episode]:
    """The demonstrations of an ``.npz`` file as episodes.

    Args:
        path: the file.
        count: how many trajectories (default: all).
        seed: which ones (see :func:`select_trajectories`): ``None`` takes the first ``count``.
    Raises:
        ValueError: one line naming the file, if it is missing, unreadable, holds pickled
            objects, or its arrays disagree.
    """
    path = Path(path)
    arrays = _read_arrays(path)
    _check(path, arrays)
    lengths = arrays["lengths"].astype(np.int64)
    ends = np.cumsum(lengths)
    starts = ends - lengths
    chosen = select_trajectories(len(lengths), len(lengths) if count is None else count, seed)
    episodes = []
    for i in chosen:
        rows = slice(int(starts[i]), int(ends[i]))
        terminated = bool(arrays["terminated"][i])
        episodes.append(Episode(
            observations=arrays["observations"][rows], actions=arrays["actions"][rows],
            next_observations=arrays["next_observations"][rows], terminated=terminated,
            truncated=not terminated, rewards=arrays["rewards"][rows] if "rewards" in arrays else None,
            metadata={"trajectory": i, "source": path.name}))
    return episodes


def write_npz_demonstrations(path: str | Path, episodes: list[Episode], **extra: np.ndarray) -> Path:
    """Write ``episodes`` as a demonstration file that :func:`load_npz_demonstrations` reads back
    (and any other tool with numpy alone): the arrays above, ``rewards`` when every episode has
    them, and ``extra`` per-trajectory arrays (``(N,)``, e.g. success, a bag's name). Returns the path."""
    if not episodes:
        raise ValueError("no episodes to write")
    extra = {k: np.asarray(v) for k, v in extra.items()}
    for key, array in extra.items():
        if key in (*STEP_ARRAYS, *TRAJECTORY_ARRAYS, "truncated", "rewards") or array.shape[:1] != (len(episodes),):
            raise ValueError(f"extra array {key!r}: a name of its own and one value per episode, got {array.shape}")
    arrays: dict[str, np.ndarray] = {
        key: np.concatenate([getattr(e, key) for e in episodes]) for key in STEP_ARRAYS}
    arrays["lengths"] = np.array([len(e) for e in episodes], dtype=np.int64)
    arrays["terminated"] = np.array([e.terminated for e in episodes], dtype=bool)
    arrays["truncated"] = np.array([e.truncated for e in episodes], dtype=bool)
    if all(e.rewards is not None for e in episodes):
        arrays["rewards"] = np.concatenate([e.rewards for e in episodes])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays, **extra)
    return path


def read_provenance(path: str | Path) -> dict[str, Any]:
    """The ``.json`` provenance next to a demonstration file (``path`` is either), checked to
    hold ``expert_return_mean`` and ``random_return_mean`` (one-line ``ValueError`` otherwise)."""
    target = Path(path).with_suffix(".json")
    try:
        provenance = json.loads(target.read_text())
    except FileNotFoundError:
        raise ValueError(f"{target}: no provenance file next to the demonstrations") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{target}: not a readable provenance file ({exc})") from None
    for key in ("expert_return_mean", "random_return_mean"):
        if not isinstance(provenance.get(key), (int, float)):
            raise ValueError(f"{target}: lacks the number '{key}'")
    if provenance["expert_return_mean"] == provenance["random_return_mean"]:
        raise ValueError(f"{target}: expert and random return are equal; no score can be normalised")
    return provenance


def normalized_score(mean_return: float, provenance: dict[str, Any]) -> float:
    """The paper's score: 0 = the random policy's return, 1 = the expert's."""
    random, expert = provenance["random_return_mean"], provenance["expert_return_mean"]
    return (mean_return - random) / (expert - random)
