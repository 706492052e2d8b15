"""The run directory shared by the in-process trainer (``dac_train``) and the ROS learner (``dac_learner``).

    <run_dir>/config.json            the resolved settings
    <run_dir>/metrics.jsonl          one JSON object a line: evaluations, episodes, checkpoints
    <run_dir>/checkpoints/latest.pt  the agent, replay buffer included (written atomically;
                                     loads with torch.load(weights_only=True))
    <run_dir>/checkpoints/best.pt    the agent at its best evaluation so far (highest success
                                     rate, the earliest on ties; no replay buffer): the one to deploy
    <run_dir>/curve.png              the learning curve
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any


class Run:
    """A run directory: settings, metrics, checkpoints, the learning curve."""

    def __init__(self, path: Path):
        self.path = path
        self.checkpoints = path / "checkpoints"
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        self.metrics = path / "metrics.jsonl"
        self._best_success: float | None = None  # best evaluation so far; read from metrics once

    def log(self, kind: str, row: dict[str, Any]) -> None:
        with self.metrics.open("a") as f:
            f.write(json.dumps({"kind": kind, "time": round(time.time(), 3), **row}) + "\n")

    def evaluations(self) -> list[dict[str, Any]]:
        if not self.metrics.exists():
            return []
        rows = [json.loads(line) for line in self.metrics.read_text().splitlines() if line.strip()]
        return [r for r in rows if r["kind"] == "eval"]

    def save(self, agent: Any, name: str = "latest.pt", include_replay: bool = True) -> Path:
        import torch

        target = self.checkpoints / name
        tmp = target.with_suffix(".tmp")
        torch.save(agent.state_dict(include_replay=include_replay), tmp)
        tmp.replace(target)
        return target

    def record_evaluation(self, agent: Any, row: dict[str, Any]) -> bool:
        """Log an evaluation of ``agent``; if it beats every earlier one of this run (resumed ones
        included), save the agent as ``best.pt``. Returns whether it did."""
        if self._best_success is None:
            self._best_success = max((r["success_rate"] for r in self.evaluations()), default=-1.0)
        self.log("eval", row)
        if row["success_rate"] <= self._best_success:
            return False
        self._best_success = row["success_rate"]
        path = self.save(agent, "best.pt", include_replay=False)
        self.log("best", {"env_steps": row.get("env_steps"), "success_rate": row["success_rate"], "path": str(path)})
        return True

    def plot(self, title: str) -> None:
        from dac_ros.plotting import plot_learning_curve

        rows = self.evaluations()
        if rows:
            x_key = "bc_steps" if "bc_steps" in rows[0] else "env_steps"
            plot_learning_curve(rows, self.path / "curve.png", title, x_key=x_key)
