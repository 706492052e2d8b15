"""The pose-stream -> displacement mapping, and every bad-input case, without a ROS graph."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dac_ros.teleop import Rejection, TeleopConfig, TeleopMapper, TickStatus, rotation_from_rpy

UNIT_Q = np.array([0.0, 0.0, 0.0, 1.0])


def mapper(**overrides) -> TeleopMapper:
    defaults = dict(smoothing_tau=0.0, deadband=0.0, max_step=0.05)
    defaults.update(overrides)
    return TeleopMapper(TeleopConfig(**defaults))


def test_motion_while_clutch_held_becomes_scaled_rotated_displacement():
    m = mapper(scale=2.0, device_to_robot_rpy=(0.0, 0.0, math.pi / 2))
    m.add_pose(0.00, [0.0, 0.0, 0.0], UNIT_Q)
    m.set_clutch(True)
    assert np.allclose(m.tick(0.01)[0], 0.0)
    m.add_pose(0.02, [0.01, 0.0, 0.0], UNIT_Q)
    d, status = m.tick(0.03)
    assert status is TickStatus.MOVING
    # Yaw of +90 degrees maps device +x to robot +y; scale 2.
    assert np.allclose(d, [0.0, 0.02, 0.0], atol=1e-12)
    # The next tick measures from the new anchor: no motion, no displacement.
    assert np.allclose(m.tick(0.04)[0], 0.0)


def test_motion_with_clutch_released_does_not_count():
    m = mapper()
    m.add_pose(0.0, [0.0, 0.0, 0.0], UNIT_Q)
    m.add_pose(0.01, [0.04, 0.0, 0.0], UNIT_Q)
    d, status = m.tick(0.015)
    assert status is TickStatus.CLUTCH_RELEASED and np.allclose(d, 0.0)
    m.set_clutch(True)
    m.add_pose(0.02, [0.05, 0.0, 0.0], UNIT_Q)
    d, _ = m.tick(0.025)
    assert np.allclose(d, [0.01, 0.0, 0.0])  # only the motion since the press


def test_step_is_clipped_in_norm():
    m = mapper(max_step=0.03)
    m.add_pose(0.0, [0.0, 0.0, 0.0], UNIT_Q)
    m.set_clutch(True)
    m.add_pose(0.01, [0.06, 0.08, 0.0], UNIT_Q)  # 10 cm
    d, _ = m.tick(0.02)
    assert np.isclose(np.linalg.norm(d), 0.03)
    assert np.allclose(d / np.linalg.norm(d), [0.6, 0.8, 0.0])


def test_deadband_suppresses_jitter_but_slow_motion_accumulates():
    m = mapper(deadband=0.002)
    m.add_pose(0.0, [0.0, 0.0, 0.0], UNIT_Q)
    m.set_clutch(True)
    m.tick(0.001)
    sent = []
    for i in range(1, 6):  # 1 mm per tick
        m.add_pose(0.01 * i, [0.001 * i, 0.0, 0.0], UNIT_Q)
        sent.append(m.tick(0.01 * i + 0.001)[0][0])
    # 1 mm < deadband is held back; once 2 mm have accumulated they go out together.
    assert np.allclose(sent, [0.0, 0.002, 0.0, 0.002, 0.0], atol=1e-12)


def test_moved_says_whether_the_tick_would_send_a_displacement_and_changes_nothing():
    m = mapper(deadband=0.001)
    assert not m.moved(0.0)                                   # no stream yet
    m.add_pose(0.00, [0.0, 0.0, 0.0], UNIT_Q)
    m.add_pose(0.01, [0.005, 0.0, 0.0], UNIT_Q)
    assert not m.moved(0.01)                                  # clutch released
    m.set_clutch(True)
    m.add_pose(0.02, [0.0055, 0.0, 0.0], UNIT_Q)
    assert not m.moved(0.02)                                  # 0.5 mm since the press: inside the deadband
    m.add_pose(0.03, [0.0075, 0.0, 0.0], UNIT_Q)
    assert m.moved(0.03) and m.moved(0.03)                    # 2.5 mm: past it, and asking moved nothing
    assert not m.moved(0.03 + m.config.stale_timeout + 0.01)  # a stale stream sends nothing
    d, _ = m.tick(0.031)
    assert np.allclose(d, [0.0025, 0.0, 0.0])                 # the whole motion since the press, once
    assert not m.moved(0.032)


def test_low_pass_filter_smooths_a_step():
    m = mapper(smoothing_tau=0.05)
    m.add_pose(0.0, [0.0, 0.0, 0.0], UNIT_Q)
    m.set_clutch(True)
    m.tick(0.0)
    m.add_pose(0.01, [0.01, 0.0, 0.0], UNIT_Q)
    d, _ = m.tick(0.01)
    assert np.isclose(d[0], 0.01 * (1 - math.exp(-0.01 / 0.05)))


@pytest.mark.parametrize("speed", [0.3, 1.0])
def test_re_clutching_after_a_fast_repositioning_does_not_creep(speed):
    # The hand sweeps at `speed` with the clutch released, stops, and the clutch is pressed
    # while it is held still: nothing may move, although the filtered position still lags.
    m = mapper(smoothing_tau=0.02, deadband=0.0)
    dt, x = 1 / 90, 0.0
    for i in range(30):
        m.add_pose(i * dt, [x, 0.0, 0.0], UNIT_Q)
        m.tick(i * dt)
        x += speed * dt
    x -= speed * dt  # the last sample is where the hand stops
    m.set_clutch(True)
    total = np.zeros(3)
    for i in range(30, 90):
        m.add_pose(i * dt, [x, 0.0, 0.0], UNIT_Q)
        total += m.tick(i * dt)[0]
    assert np.allclose(total, 0.0, atol=1e-12), total


def test_rotation_convention_is_v_robot_equals_r_times_v_controller():
    rpy = (0.3, -0.2, 1.1)
    m = mapper(device_to_robot_rpy=rpy)
    m.add_pose(0.0, [0.0, 0.0, 0.0], UNIT_Q)
    m.set_clutch(True)
    m.add_pose(0.01, [0.01, -0.02, 0.005], UNIT_Q)
    d, _ = m.tick(0.02)
    assert np.allclose(d, rotation_from_rpy(*rpy) @ [0.01, -0.02, 0.005])


@pytest.mark.parametrize(("position", "quaternion", "reason"), [
    ([math.nan, 0, 0], UNIT_Q, Rejection.NON_FINITE),
    ([0, math.inf, 0], UNIT_Q, Rejection.NON_FINITE),
    ([0, 0, 0], [0, 0, 0, math.nan], Rejection.NON_FINITE),
    ([0, 0, 0], [0, 0, 0, 1.3], Rejection.BAD_QUATERNION),
    ([0, 0, 0], [0, 0, 0, 0], Rejection.BAD_QUATERNION),
])
def test_bad_samples_are_rejected_and_never_move_the_arm(position, quaternion, reason):
    m = mapper()
    m.add_pose(0.0, [0.0, 0.0, 0.0], UNIT_Q)
    m.set_clutch(True)
    m.tick(0.001)
    assert m.add_pose(0.01, position, quaternion) is reason
    assert m.rejected[reason] == 1
    d, _ = m.tick(0.02)
    assert np.allclose(d, 0.0)


def test_timestamps_going_backwards_are_rejected():
    m = mapper()
    assert m.add_pose(1.0, [0.0, 0.0, 0.0], UNIT_Q) is None
    m.set_clutch(True)
    m.tick(1.0)
    assert m.add_pose(0.5, [0.02, 0.0, 0.0], UNIT_Q) is Rejection.TIME_BACKWARDS
    assert m.add_pose(1.0, [0.02, 0.0, 0.0], UNIT_Q) is Rejection.TIME_BACKWARDS
    assert np.allclose(m.tick(1.01)[0], 0.0)


def test_tracking_loss_jump_is_rejected_and_reanchors():
    m = mapper(tracking_loss_jump=0.1)
    m.add_pose(0.0, [0.0, 0.0, 0.0], UNIT_Q)
    m.set_clutch(True)
    m.tick(0.0)
    assert m.add_pose(0.01, [0.5, 0.0, 0.0], UNIT_Q) is Rejection.TRACKING_LOSS
    assert np.allclose(m.tick(0.015)[0], 0.0)
    # Tracking comes back at the new place: that sample anchors, the jump itself never moves the arm.
    assert m.add_pose(0.02, [0.5, 0.0, 0.0], UNIT_Q) is None
    assert np.allclose(m.tick(0.025)[0], 0.0)
    m.add_pose(0.03, [0.51, 0.0, 0.0], UNIT_Q)
    assert np.allclose(m.tick(0.035)[0], [0.01, 0.0, 0.0])


def test_watchdog_sends_zero_when_the_stream_stops_and_gap_motion_is_ignored():
    m = mapper(stale_timeout=0.1)
    m.add_pose(0.0, [0.0, 0.0, 0.0], UNIT_Q)
    m.set_clutch(True)
    m.tick(0.0)
    m.add_pose(0.01, [0.01, 0.0, 0.0], UNIT_Q)
    d, status = m.tick(0.2)  # 190 ms after the last sample
    assert status is TickStatus.STALE and np.allclose(d, 0.0)
    m.add_pose(0.3, [0.03, 0.0, 0.0], UNIT_Q)   # the stream resumes somewhere else
    d, status = m.tick(0.31)
    assert status is TickStatus.MOVING and np.allclose(d, 0.0)


def test_no_stream_yet_gives_zero():
    m = mapper()
    m.set_clutch(True)
    d, status = m.tick(0.0)
    assert status is TickStatus.NO_STREAM and np.allclose(d, 0.0)


def test_rotation_from_rpy_is_orthonormal_and_composes_in_order():
    r = rotation_from_rpy(0.3, -0.2, 1.1)
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
    assert np.allclose(rotation_from_rpy(0, 0, math.pi / 2) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(rotation_from_rpy(math.pi / 2, 0, 0) @ [0, 1, 0], [0, 0, 1])


@pytest.mark.parametrize("field,value", [("max_step", 0.0), ("scale", -1.0), ("deadband", -0.1),
                                         ("device_to_robot_rpy", (0.0, math.nan, 0.0))])
def test_invalid_config_is_refused(field, value):
    with pytest.raises(ValueError, match=field):
        TeleopConfig(**{field: value})
