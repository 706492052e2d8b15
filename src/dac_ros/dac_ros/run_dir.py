"""The run directory shared by the in-process trainer (``dac_train``) and the ROS learner (``dac_learner``).

    <run_dir>/config.json            the resolved settings
    <run_dir>/metrics.jsonl          one JSON object a line: evaluations, episodes, checkpoints
    <run_dir>/checkpoints/latest.pt  the agent, replay buffer included (written atomically;
                                     loads with torch.load(weights_only=True))
    <run_dir>/checkpoints/best.pt    the agent at its best evaluation so far (highest success
                                     rate, the earliest on ties; no replay buffer): the one to deploy
    <run_dir>/curve.png              the learning curve

:meth:`Run.open` is the one "resume or create": a directory with ``checkpoints/latest.pt``
is resumed, anything else is started afresh. A resume continues the metrics exactly
where the checkpoint was taken: rows logged after it (work that is redone) are cut
from ``metrics.jsonl``, so every evaluation appears once; the best-so-far comes back
from the evaluations and from ``best.pt`` itself.
"""
from __future__ import annotations

import json
import os
import pickle
import time
import zipfile
from pathlib import Path
from typing import Any

LATEST, BEST = "latest.pt", "best.pt"


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded; the message names the file."""


def load_checkpoint(path: Path | str) -> dict[str, Any]:
    """``torch.load(path, weights_only=True)`` (no pickled code ever runs), with one-line errors."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CheckpointError(f"{path}: refused, it holds objects other than tensors and plain containers "
                              f"({first[:160]})") from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: corrupt or truncated checkpoint ({str(exc).splitlines()[0][:160]})") from None
    if not isinstance(state, dict) or "format" not in state:
        raise CheckpointError(f"{path}: not a dac_ros checkpoint")
    return state


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class Run:
    """A run directory: settings, metrics, checkpoints, the learning curve."""

    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.checkpoints = self.path / "checkpoints"
        self.metrics = self.path / "metrics.jsonl"
        self._best_success: float | None = None  # best evaluation so far; read once

    # ---------------------------------------------------------------- resume or create
    @property
    def latest(self) -> Path:
        return self.checkpoints / LATEST

    @property
    def best(self) -> Path:
        return self.checkpoints / BEST

    @classmethod
    def open(cls, path: Path | str, settings: dict[str, Any] | None = None,
             resume: bool | None = None) -> tuple["Run", dict[str, Any] | None]:
        """Resume ``path`` if it holds a latest checkpoint, else create it with ``settings``.

        ``resume=True`` insists on resuming (an error if there is nothing to resume),
        ``resume=False`` on a fresh run (an error if a checkpoint would be overwritten).
        Returns the run and the checkpoint to restore (``None`` for a fresh run).
        The directory is created here, once the caller has everything it needs, so a run
        that fails during set-up leaves nothing behind.
        """
        run = cls(path)
        if run.latest.exists() and resume is not False:
            return run, run._resume()
        if resume:
            raise FileNotFoundError(f"{run.path}: nothing to resume (no {run.latest.relative_to(run.path)})")
        if run.latest.exists():
            raise FileExistsError(f"{run.path}: holds a run already; resume it or choose another directory")
        run.checkpoints.mkdir(parents=True, exist_ok=True)
        if settings is not None:
            run.write_settings(settings)
        return run, None

    def _resume(self) -> dict[str, Any]:
        state = load_checkpoint(self.latest)
        offset = state.get("run", {}).get("metrics_bytes")
        if offset is not None and self.metrics.exists() and self.metrics.stat().st_size > offset:
            with self.metrics.open("r+b") as f:   # work after the checkpoint is redone: log it once
                f.truncate(offset)
        return state

    def settings(self) -> dict[str, Any]:
        return json.loads((self.path / "config.json").read_text())

    def write_settings(self, settings: dict[str, Any]) -> None:
        self.path.mkdir(parents=True, exist_ok=True)
        _atomic_write_text(self.path / "config.json", json.dumps(settings, indent=2, sort_keys=True, default=str) + "\n")

    # ---------------------------------------------------------------- metrics
    def log(self, kind: str, row: dict[str, Any]) -> None:
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        with self.metrics.open("a") as f:
            f.write(json.dumps({"kind": kind, "time": round(time.time(), 3), **row}) + "\n")

    def rows(self) -> list[dict[str, Any]]:
        """Every metrics row; a torn last line (a crash while writing it) is skipped."""
        if not self.metrics.exists():
            return []
        rows = []
        for line in self.metrics.read_text(errors="replace").splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return rows

    def evaluations(self) -> list[dict[str, Any]]:
        return [r for r in self.rows() if r.get("kind") == "eval"]

    # ---------------------------------------------------------------- checkpoints
    def save(self, agent: Any, extra: dict[str, Any] | None = None) -> Path:
        """Write ``latest.pt`` atomically and log a checkpoint row; the checkpoint records where
        the metrics stood, so a resume continues them exactly there."""
        counter = {"bc_steps": int(agent.steps)} if not hasattr(agent, "env_steps") else \
            {"env_steps": int(agent.env_steps)}
        self.log("checkpoint", {**counter, **(extra or {})})
        state = agent.state_dict(include_replay=True)
        state["run"] = {"metrics_bytes": self.metrics.stat().st_size}
        return self._write(state, LATEST)

    def _write(self, state: dict[str, Any], name: str) -> Path:
        import torch

        self.checkpoints.mkdir(parents=True, exist_ok=True)
        target = self.checkpoints / name
        tmp = target.with_name(target.name + ".tmp")
        with tmp.open("wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
        return target

    def _best_so_far(self) -> float:
        best = max((r["success_rate"] for r in self.evaluations()), default=-1.0)
        if self.best.exists():
            try:
                stored = load_checkpoint(self.best).get("evaluation", {}).get("success_rate")
            except (CheckpointError, OSError):
                stored = None
            if stored is not None:
                best = max(best, float(stored))
        return best

    def record_evaluation(self, agent: Any, row: dict[str, Any]) -> bool:
        """Log an evaluation of ``agent``; if it beats every earlier one of this run (resumed ones
        included), save the agent as ``best.pt``. Returns whether it did."""
        if self._best_success is None:
            self._best_success = self._best_so_far()
        self.log("eval", row)
        if row["success_rate"] <= self._best_success:
            return False
        self._best_success = row["success_rate"]
        state = agent.state_dict(include_replay=False)
        state["evaluation"] = {k: v for k, v in row.items() if isinstance(v, (int, float, str, bool))}
        path = self._write(state, BEST)
        self.log("best", {"env_steps": row.get("env_steps"), "success_rate": row["success_rate"], "path": str(path)})
        return True

    def plot(self, title: str) -> None:
        from dac_ros.plotting import plot_learning_curve

        rows = self.rows()
        evaluations = [r for r in rows if r.get("kind") == "eval"]
        if evaluations:
            x_key = "bc_steps" if "bc_steps" in evaluations[0] else "env_steps"
            plot_learning_curve(evaluations, self.path / "curve.png", title, x_key=x_key, training=rows)


def next_checkpoint_step(steps: int, every: int) -> int:
    """The first multiple of ``every`` strictly after ``steps``: where the next checkpoint is due."""
    return (int(steps) // int(every) + 1) * int(every)
