"""Action fidelity: does a commanded displacement move the tool point by that much, everywhere?

:func:`probe_action_fidelity` drives the tool to a grid of points spanning the
whole workspace box (corners and faces included) and, at each, takes steps with
axis-aligned and random actions, comparing the displacement achieved in one
control step with the one commanded (the clipped target minus the measured
start). The tests assert on it and ``benchmarks/bench_sim.py`` reports it.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .env import KukaBlockEnv


@dataclass(frozen=True)
class FidelityReport:
    """Per-probe results (probes whose commanded step was at least half of ``max_step``)."""

    ratio: np.ndarray            # (N,) achieved displacement along the command / commanded length
    off_axis: np.ndarray         # (N,) achieved displacement across the command, metres
    commanded: np.ndarray        # (N,) commanded length, metres
    min_joint_margin: float      # smallest distance of any joint to its limit over every step, rad
    max_tracking_error: float    # largest |tool point - commanded target| after a step, metres
    points: int                  # grid points visited
    steps: int                   # control steps taken in all

    def summary(self) -> dict[str, float]:
        return {
            "probes": int(self.ratio.size), "points": self.points, "steps": self.steps,
            "ratio_mean": float(self.ratio.mean()), "ratio_p5": float(np.percentile(self.ratio, 5)),
            "ratio_min": float(self.ratio.min()), "below_0.9": float(np.mean(self.ratio < 0.9)),
            "off_axis_mean_m": float(self.off_axis.mean()), "off_axis_max_m": float(self.off_axis.max()),
            "min_joint_margin_rad": self.min_joint_margin, "max_tracking_error_m": self.max_tracking_error,
        }


def probe_action_fidelity(env: KukaBlockEnv, grid: tuple[int, int, int] = (4, 4, 3), probes_per_point: int = 8,
                          seed: int = 0) -> FidelityReport:
    """Measure commanded vs achieved tool displacement over the workspace box (blocks moved away)."""
    rng = np.random.default_rng(seed)
    scene = env.scene
    low, high = scene.workspace_low, scene.workspace_high
    env.reset(seed=seed)
    scene.park_blocks()
    ratios, offs, lengths = [], [], []
    margin, tracking, steps = np.inf, 0.0, 0

    def step(action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nonlocal margin, tracking, steps
        before = env.tool_position
        _, _, _, _, info = env.step(action)
        after = env.tool_position
        joints = scene.joint_states()[0]
        margin = min(margin, float(np.min(joints - scene.joint_lower)), float(np.min(scene.joint_upper - joints)))
        tracking = max(tracking, float(np.linalg.norm(after - info["tool_target"])))
        steps += 1
        return before, info["tool_target"], after

    points = list(itertools.product(*(np.linspace(low[k], high[k], grid[k]) for k in range(3))))
    for point in points:
        for _ in range(40):   # go there
            error = np.asarray(point) - env.tool_position
            if np.abs(error).max() < 0.002:
                break
            step(np.clip(error / env.max_step, -1.0, 1.0))
        for probe in range(probes_per_point):
            if probe % 2 == 0:
                action = np.zeros(3)
                action[rng.integers(3)] = rng.choice([-1.0, 1.0])
            else:
                action = rng.uniform(-1.0, 1.0, 3)
            before, target, after = step(action)
            commanded = target - before
            length = float(np.linalg.norm(commanded))
            if length < 0.5 * env.max_step:   # mostly clipped away at a face of the box
                continue
            unit = commanded / length
            achieved = after - before
            along = float(achieved @ unit)
            ratios.append(along / length)
            offs.append(float(np.linalg.norm(achieved - along * unit)))
            lengths.append(length)
    return FidelityReport(np.array(ratios), np.array(offs), np.array(lengths), margin, tracking, len(points), steps)
