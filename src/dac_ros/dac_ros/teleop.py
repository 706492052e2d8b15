"""Teleoperation: a 6-DOF controller pose stream and a clutch -> end-effector displacements.

Pure Python/numpy (no rclpy) so that the mapping and every bad-input case can be
tested without a ROS graph; the ``demo_recorder`` node feeds it messages.

The mapping, at every control tick while the clutch is held::

    d_robot = clip(scale * R(rpy) @ (p_filtered(now) - p_anchor), max_step)

where ``p_filtered`` is the low-pass-filtered controller position and
``p_anchor`` is the filtered position at the previous tick (or the raw sample
at the moment the clutch was pressed, or the stream resumed). Rotation
convention: a vector measured in the controller's tracking frame maps to the
robot base frame as ``v_robot = R(rpy) @ v_controller`` with
``R(rpy) = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (fixed axes, roll first; rpy is
``device_to_robot_rpy``), so yaw = +90 degrees turns controller +x into robot
+y. Pressing the clutch also resets the filter to the raw sample: the filtered
position lags a fast repositioning, and anchoring on it would let the arm
creep while the hand is held still. Motion while the clutch is released
does not count (re-clutching lets an operator reposition the hand). Only the
position drives the arm: the gripper's orientation is held pointing down by the
simulator, so the controller's orientation is validated but not mapped.

Jitter filtering: a first-order low-pass on the position with time constant
``smoothing_tau`` (seconds; 0 disables it) and a ``deadband``: a per-tick
displacement shorter than it is sent as zero while the anchor stays put, so slow
deliberate motion still accumulates and gets through once it exceeds the
deadband. Step limit: the displacement's norm is clipped to ``max_step``
metres; the part beyond it is dropped (the arm never "catches up" on its own).

Rejected samples (never used, never recorded as demonstration data, counted by
reason): a header frame other than the tracking frame (``pose_frame``, or the
first accepted pose's), non-finite values, a position farther than
``position_limit`` from the frame's origin, a quaternion whose norm is off by
more than ``quaternion_tolerance``, a timestamp not after the previous sample's,
and a jump larger than ``tracking_loss_jump`` metres from the previous accepted
sample (tracking loss: the next good sample re-anchors so the gap causes no
motion). If no accepted sample is younger than ``stale_timeout`` seconds the
tick yields zero displacement (the watchdog) and the anchor is re-set when the
stream resumes.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from dac_ros.settings import documented, non_negative, positive


class Rejection(str, enum.Enum):
    """Why a pose sample was rejected."""

    NON_FINITE = "non-finite position or orientation"
    BAD_QUATERNION = "quaternion is not unit length"
    TIME_BACKWARDS = "timestamp not after the previous sample"
    TRACKING_LOSS = "jump beyond the tracking-loss threshold"
    WRONG_FRAME = "header frame is not the controller's tracking frame"
    OUT_OF_RANGE = "position farther from the tracking frame's origin than position_limit"


class TickStatus(str, enum.Enum):
    """What a control tick did."""

    MOVING = "moving"              # clutch held, fresh stream: displacement computed
    CLUTCH_RELEASED = "clutch released"
    NO_STREAM = "no pose received yet"
    STALE = "pose stream stale"    # watchdog: zero displacement


@dataclass(frozen=True)
class TeleopConfig:
    """Parameters of the pose-to-displacement mapping (all SI units)."""

    scale: float = documented(1.0, "Robot metres per controller metre.", positive)
    device_to_robot_rpy: tuple[float, float, float] = documented(
        (0.0, 0.0, 0.0), "Rotation from the controller's tracking frame to the robot base frame: roll, pitch, yaw "
                         "(rad); v_robot = Rz(yaw) Ry(pitch) Rx(roll) v_controller.")
    max_step: float = documented(0.03, "Largest displacement per control tick (m); longer ones are clipped in norm.",
                                 positive)
    deadband: float = documented(0.0005, "Per-tick displacements shorter than this (m) are sent as zero (jitter "
                                         "filter).", non_negative)
    smoothing_tau: float = documented(0.02, "Time constant (s) of the low-pass filter on the controller position; "
                                            "0 = off.", non_negative)
    tracking_loss_jump: float = documented(0.15, "A jump between consecutive samples longer than this (m) is "
                                                 "tracking loss.", positive)
    stale_timeout: float = documented(0.1, "No accepted pose for this long (s) means the stream stopped: zero "
                                           "displacement.", positive)
    quaternion_tolerance: float = documented(0.05, "Poses whose quaternion norm is off 1 by more than this are "
                                                   "rejected.", positive)
    pose_frame: str = documented("", "The controller's tracking frame (header.frame_id of its poses); poses in "
                                     "another frame are rejected. Empty: the frame of the first pose accepted.")
    position_limit: float = documented(10.0, "Poses farther than this (m) from the tracking frame's origin are "
                                             "rejected (no tracking space is that large).", positive)

    def __post_init__(self) -> None:
        for name in ("scale", "max_step", "tracking_loss_jump", "stale_timeout", "quaternion_tolerance",
                     "position_limit"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TeleopConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("deadband", "smoothing_tau"):
            if getattr(self, name) < 0:
                raise ValueError(f"TeleopConfig.{name} must be >= 0, got {getattr(self, name)}")
        if len(self.device_to_robot_rpy) != 3 or not all(math.isfinite(v) for v in self.device_to_robot_rpy):
            raise ValueError(f"TeleopConfig.device_to_robot_rpy must be 3 finite angles, got {self.device_to_robot_rpy}")


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) for fixed-axis roll (x), then pitch (y), then yaw (z): R = Rz @ Ry @ Rx.

    Maps controller-frame vectors to the robot frame: ``v_robot = R @ v_controller``.
    """
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


@dataclass
class TeleopMapper:
    """Stateful mapping from pose samples and clutch events to per-tick displacements.

    Times are seconds on one clock (the message stamps for poses; the tick's
    ``now`` must be on the same clock).
    """

    config: TeleopConfig = field(default_factory=TeleopConfig)
    rejected: dict[Rejection, int] = field(default_factory=lambda: {r: 0 for r in Rejection})

    def __post_init__(self) -> None:
        self._rotation = rotation_from_rpy(*self.config.device_to_robot_rpy)
        self._last_time: float | None = None       # stamp of the last accepted sample
        self._last_received: float | None = None   # arrival time of the last accepted sample
        self._last_raw: np.ndarray | None = None   # (3,) last accepted raw position
        self._filtered: np.ndarray | None = None   # (3,) low-pass-filtered position
        self._anchor: np.ndarray | None = None     # (3,) filtered position motion is measured from
        self._clutch = False
        self._frame: str | None = self.config.pose_frame or None   # the tracking frame (once known)

    @property
    def clutch_held(self) -> bool:
        return self._clutch

    def add_pose(self, t: float, position: np.ndarray, quaternion: np.ndarray,
                 received_at: float | None = None, frame: str | None = None) -> Rejection | None:
        """Feed one controller sample: position (3,) in m, quaternion (4,) as x, y, z, w.

        ``t`` is the sample's own timestamp (ordering and filtering use it);
        ``received_at``, if given, is when it arrived on the clock that
        :meth:`tick` is called with (staleness uses it), so that a device whose
        clock differs from the robot's still works. ``frame`` is its header
        frame (None: not checked). Returns None if accepted, else the reason
        it was rejected.
        """
        received = t if received_at is None else received_at
        position = np.asarray(position, dtype=np.float64).reshape(3)
        quaternion = np.asarray(quaternion, dtype=np.float64).reshape(4)
        reason = self._validate(t, position, quaternion, frame)
        if reason is not None:
            self.rejected[reason] += 1
            if reason is Rejection.TRACKING_LOSS:
                # Re-anchor at the next good sample: the gap must not move the arm.
                self._last_raw = None
                self._filtered = None
                self._anchor = None
                self._last_time = t
            return reason
        if frame is not None and self._frame is None:
            self._frame = frame
        resumed = self._last_received is not None and received - self._last_received > self.config.stale_timeout
        if self._filtered is None or self._last_time is None or resumed:
            # First sample, or the stream resumed after going stale: start afresh here so
            # that whatever happened during the gap does not move the arm.
            self._filtered = position.copy()
            self._anchor = None
        else:
            dt = t - self._last_time
            tau = self.config.smoothing_tau
            alpha = 1.0 if tau == 0 else 1.0 - math.exp(-dt / tau)
            self._filtered = self._filtered + alpha * (position - self._filtered)
        self._last_raw = position
        self._last_time = t
        self._last_received = received
        if self._anchor is None:
            self._anchor = self._filtered.copy()
        return None

    def _validate(self, t: float, position: np.ndarray, quaternion: np.ndarray,
                  frame: str | None) -> Rejection | None:
        if frame is not None and self._frame is not None and frame != self._frame:
            return Rejection.WRONG_FRAME
        if not (math.isfinite(t) and np.all(np.isfinite(position)) and np.all(np.isfinite(quaternion))):
            return Rejection.NON_FINITE
        if float(np.linalg.norm(position)) > self.config.position_limit:
            return Rejection.OUT_OF_RANGE
        if abs(float(np.linalg.norm(quaternion)) - 1.0) > self.config.quaternion_tolerance:
            return Rejection.BAD_QUATERNION
        if self._last_time is not None and t <= self._last_time:
            return Rejection.TIME_BACKWARDS
        if self._last_raw is not None and np.linalg.norm(position - self._last_raw) > self.config.tracking_loss_jump:
            return Rejection.TRACKING_LOSS
        return None

    def set_clutch(self, held: bool) -> None:
        """Clutch pressed (True) or released (False). Motion counts from the moment it is pressed."""
        if held and not self._clutch and self._last_raw is not None:
            # Anchor at the raw sample, not the filtered one, which may still lag a fast
            # repositioning: the arm must not move while the hand is held still.
            self._filtered = self._last_raw.copy()
            self._anchor = self._filtered.copy()
        self._clutch = bool(held)

    def is_stale(self, now: float) -> bool:
        """True if no accepted sample arrived within ``stale_timeout`` before ``now`` (or none ever)."""
        return self._last_received is None or now - self._last_received > self.config.stale_timeout

    def moved(self, now: float) -> bool:
        """Whether :meth:`tick` at ``now`` would send a displacement (the clutch held, the stream fresh, the
        motion since the last tick past the deadband). Changes nothing."""
        displacement, _ = self._pending(now)
        length = 0.0 if displacement is None else float(np.linalg.norm(displacement))
        return length > 0.0 and length >= self.config.deadband

    def _pending(self, now: float) -> tuple[np.ndarray | None, TickStatus]:
        """The robot-frame displacement of the filtered position since the anchor, as the tick at ``now``
        measures it (before the deadband and the clip), or None and why there is none."""
        if self._filtered is None or self._last_received is None:
            return None, TickStatus.NO_STREAM
        if now - self._last_received > self.config.stale_timeout:
            return None, TickStatus.STALE
        if not self._clutch:
            return None, TickStatus.CLUTCH_RELEASED
        assert self._anchor is not None
        return self.config.scale * (self._rotation @ (self._filtered - self._anchor)), TickStatus.MOVING

    def tick(self, now: float) -> tuple[np.ndarray, TickStatus]:
        """Displacement (3,) in m, robot frame, for the control tick at time ``now``, and why."""
        displacement, status = self._pending(now)
        if status is TickStatus.CLUTCH_RELEASED:
            self._anchor = self._filtered.copy()
        if displacement is None:
            return np.zeros(3), status
        length = float(np.linalg.norm(displacement))
        if length < self.config.deadband:
            return np.zeros(3), TickStatus.MOVING
        if length > self.config.max_step:
            displacement = displacement * (self.config.max_step / length)
        self._anchor = self._filtered.copy()
        return displacement, TickStatus.MOVING
