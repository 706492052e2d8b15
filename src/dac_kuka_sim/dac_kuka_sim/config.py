"""Simulator settings and their documented defaults.

All lengths are metres in the world frame (origin at the Kuka's base on the
table top, x away from the robot over the table, z up; z = 0 is the table
surface); times are seconds.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from .layout import PUSH_NEXT, REACH, TASKS

def setting(default: Any, help: str) -> Any:  # noqa: A002 - "help" as in dac_ros.settings
    """A setting's default and its description, in the field's metadata (dac_ros.settings' convention,
    written out here: this package depends on no other of the project's)."""
    return dataclasses.field(default=default, metadata={"help": help})


#: Time limit (control steps) of each task when ``max_episode_steps`` is 0.
DEFAULT_MAX_EPISODE_STEPS = {REACH: 50, PUSH_NEXT: 100}


@dataclass(frozen=True)
class SimConfig:
    """Settings of one simulator instance (the environment's keyword arguments; each field's
    ``help`` is its one description, which the package README's table and the node's parameters use)."""

    control_hz: float = setting(10.0, "Control rate: one action per 1/control_hz s of simulated time.")
    substeps: int = setting(24, "Physics steps per control step; physics dt = 1 / (control_hz * substeps) = 1/240 s "
                                "by default.")
    max_step: float = setting(0.03, "Metres of commanded tool displacement per unit action, per axis and control "
                                    "step.")
    max_episode_steps: int = setting(0, "Time limit in control steps; 0 picks the task's default (Reach 50, PushNext "
                                        "100).")
    workspace_low: tuple[float, float, float] = setting(
        (0.45, -0.25, 0.02), "Lower corner of the box the tool point's target is clipped to.")
    workspace_high: tuple[float, float, float] = setting(
        (0.72, 0.25, 0.30), "Upper corner of that box. The box lies where the arm reaches every point pointing "
                            "down with every joint at least 0.11 rad inside its limits.")
    start_position: tuple[float, float, float] = setting(
        (0.585, 0.0, 0.25), "Tool point at the start of every episode (the arm is reset to joint angles solved "
                            "once for it).")
    spawn_low: tuple[float, float] = setting((0.48, -0.20), "Lower (x, y) corner of the region block centres are "
                                                            "drawn from.")
    spawn_high: tuple[float, float] = setting((0.69, 0.20), "Upper (x, y) corner of that region.")
    min_block_separation: float = setting(0.10, "Minimum distance between block centres at reset.")
    reach_distance: float = setting(0.05, "Reach succeeds when the tool point is within this distance of the target "
                                          "block's centre.")
    adjacency_distance: float = setting(0.08, "PushNext succeeds when the pushed block's centre is within this "
                                              "horizontal distance of the other block's centre (faces at most 3 cm "
                                              "apart) and every block still rests on the table.")
    push_start_distance: float = setting(0.15, "PushNext: minimum distance between the block to push and its partner "
                                               "at reset.")
    position_gain: float = setting(0.3, "Joint position-control gain (pybullet POSITION_CONTROL positionGain).")
    max_joint_force: float = setting(300.0, "Joint motor force limit, N m (the IIWA URDF's effort limit).")
    gui: bool = setting(False, "Open pybullet's GUI instead of the headless DIRECT mode.")
    render_width: int = setting(320, "Width of camera frames (render(); kuka_sim's camera/image_raw), pixels.")
    render_height: int = setting(240, "Height of camera frames (render(); kuka_sim's camera/image_raw), pixels.")

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_hz) and self.control_hz > 0):
            raise ValueError(f"control_hz must be positive, got {self.control_hz}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {self.substeps}")
        if not (math.isfinite(self.max_step) and 0 < self.max_step <= 0.1):
            raise ValueError(f"max_step must be in (0, 0.1] m, got {self.max_step}")
        if int(self.max_episode_steps) != self.max_episode_steps or self.max_episode_steps < 0:
            raise ValueError(f"max_episode_steps must be a non-negative integer, got {self.max_episode_steps}")
        for name in ("workspace_low", "workspace_high", "start_position"):
            if len(getattr(self, name)) != 3:
                raise ValueError(f"{name} must have 3 entries")
        if any(lo >= hi for lo, hi in zip(self.workspace_low, self.workspace_high)):
            raise ValueError("workspace_low must be below workspace_high on every axis")
        if any(lo >= hi for lo, hi in zip(self.spawn_low, self.spawn_high)):
            raise ValueError("spawn_low must be below spawn_high on both axes")
        if self.render_width < 1 or self.render_height < 1:
            raise ValueError("render size must be positive")

    @property
    def control_period(self) -> float:
        """Seconds of simulated time per control step."""
        return 1.0 / self.control_hz

    @property
    def physics_dt(self) -> float:
        return 1.0 / (self.control_hz * self.substeps)

    def episode_limit(self, task: str) -> int:
        """The time limit that applies to ``task``."""
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}")
        return int(self.max_episode_steps) or DEFAULT_MAX_EPISODE_STEPS[task]

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> "SimConfig":
        """Build from keyword arguments, rejecting unknown names; sequences become tuples."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise TypeError(f"unknown simulator setting(s): {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return cls(**{k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in kwargs.items()})


def same_as(name: str, note: str = "") -> Any:
    """A field with :class:`SimConfig`'s ``name`` default and description (``note`` appended), for a
    setting that is passed on to the simulator (kuka_sim's parameters); :func:`passed_on` collects them."""
    original = {f.name: f for f in dataclasses.fields(SimConfig)}[name]
    return dataclasses.field(default=original.default, metadata={
        "help": f"{original.metadata['help']} {note}".strip(), "sim_config": name})


def passed_on(settings: Any) -> dict[str, Any]:
    """The :class:`SimConfig` keyword arguments that the ``same_as`` fields of dataclass ``settings`` hold."""
    return {f.metadata["sim_config"]: getattr(settings, f.name) for f in dataclasses.fields(settings)
            if "sim_config" in f.metadata}
