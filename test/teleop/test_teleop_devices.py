"""The device mappings of dac_ros.devices, without a ROS graph: velocity integration, axis
maps, staleness, button edges, key-repeat hold logic, and the status line."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dac_ros.devices import (BACKSPACE, DIRECTIONS, UP, AxisMap, ButtonEdges, DeviceConfig, JoyConfig,
                             KeyboardConfig, KeyboardState, PoseIntegrator, RecorderStatus, StreamConfig,
                             split_keys, status_line)


# ---------------------------------------------------------------- integration

def test_velocity_is_integrated_over_time_between_commands():
    p = PoseIntegrator(timeout=1.0, max_speed=10.0)
    p.advance(10.0)
    p.command(10.0, [0.1, 0.0, -0.2])
    assert np.allclose(p.advance(10.5)[0], [0.05, 0.0, -0.1])
    p.command(10.6, [0.0, 0.3, 0.0])         # the first velocity counts until this command
    position, clutch = p.advance(11.0)
    assert clutch
    assert np.allclose(position, [0.06, 0.3 * 0.4, -0.12])


def test_result_does_not_depend_on_how_often_it_is_sampled():
    coarse, fine = PoseIntegrator(1.0, 10.0), PoseIntegrator(1.0, 10.0)
    for p in (coarse, fine):
        p.advance(0.0)
        p.command(0.0, [0.2, 0.1, 0.0])
    for k in range(1, 101):
        fine.advance(k * 0.005)
    assert np.allclose(coarse.advance(0.5)[0], fine.advance(0.5)[0])
    assert np.allclose(coarse.position, [0.1, 0.05, 0.0])


def test_a_stale_device_stops_the_pose_and_releases_the_clutch():
    p = PoseIntegrator(timeout=0.25, max_speed=10.0)
    p.advance(0.0)
    p.command(0.0, [1.0, 0.0, 0.0])
    assert p.advance(0.2)[1]
    position, clutch = p.advance(5.0)   # no message since t = 0
    assert not clutch and p.is_stale(5.0)
    assert np.allclose(position, [0.25, 0.0, 0.0])  # moved for the timeout, then stopped
    assert np.allclose(p.advance(9.0)[0], position)
    p.command(9.0, [0.0, 1.0, 0.0])                # it comes back: motion from here on
    position, clutch = p.advance(9.1)
    assert clutch and np.allclose(position, [0.25, 0.1, 0.0])


def test_velocity_counts_only_while_the_clutch_is_held():
    p = PoseIntegrator(timeout=1.0, max_speed=10.0)
    p.advance(0.0)
    p.command(0.0, [1.0, 0.0, 0.0], clutch=False)
    position, clutch = p.advance(0.5)
    assert not clutch and np.allclose(position, 0.0)
    p.command(0.5, [1.0, 0.0, 0.0], clutch=True)
    assert np.allclose(p.advance(0.6)[0], [0.1, 0.0, 0.0])


def test_speed_is_clipped_in_norm_and_non_finite_velocity_stops():
    p = PoseIntegrator(timeout=1.0, max_speed=0.5)
    p.advance(0.0)
    p.command(0.0, [3.0, 4.0, 0.0])
    assert np.allclose(p.advance(1.0)[0], [0.3, 0.4, 0.0])
    p.command(1.0, [math.nan, 0.0, 0.0])
    position, clutch = p.advance(1.5)
    assert not clutch and np.allclose(position, [0.3, 0.4, 0.0])


def test_time_going_backwards_never_integrates_backwards():
    p = PoseIntegrator(timeout=1.0, max_speed=10.0)
    p.advance(1.0)
    p.command(1.0, [1.0, 0.0, 0.0])
    p.advance(1.5)
    assert np.allclose(p.advance(1.2)[0], [0.5, 0.0, 0.0])


# ---------------------------------------------------------------- axis maps

def test_axis_map_selects_signs_scales_and_applies_the_deadband():
    m = AxisMap(axes=(2, -1, 0), scale=(0.5, 1.0, -2.0), deadband=0.1)
    assert np.allclose(m.velocity([0.3, 9.0, 0.8]), [0.4, 0.0, -0.6])
    assert np.allclose(m.velocity([0.05, 9.0, -0.09]), [0.0, 0.0, 0.0])  # both inside the deadband
    with pytest.raises(ValueError, match="index 2"):
        m.velocity([0.1, 0.2])


def test_joy_defaults_follow_the_game_controller_layout():
    joy = JoyConfig()
    axes = [0.0] * 6
    axes[1] = 1.0                 # left stick pushed up
    assert np.allclose(joy.velocity(axes), [0.15, 0.0, 0.0])
    assert joy.episode_buttons() == {"start": 6, "stop": 4, "discard": 3}


@pytest.mark.parametrize(("make", "match"), [
    (lambda: AxisMap(axes=(0, 1)), "device.twist.axes"),
    (lambda: AxisMap(axes=(0, 1, -2)), "device.twist.axes"),
    (lambda: JoyConfig(scale=(1.0, math.inf, 1.0)), "device.joy.scale"),
    (lambda: JoyConfig(deadman_button=-2), "device.joy.deadman_button"),
    (lambda: DeviceConfig(input="mouse"), "device.input"),
    (lambda: DeviceConfig(timeout=0.0), "device.timeout"),
    (lambda: StreamConfig(rate=0.0), "stream.rate"),
    (lambda: KeyboardConfig(mode="latched"), "keys.mode"),
    (lambda: KeyboardConfig(speed_factor=1.0), "keys.speed_factor"),
])
def test_bad_settings_are_refused_naming_the_parameter(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_usual_topic_per_input():
    assert DeviceConfig(input="joy").resolved_topic() == "joy"
    assert DeviceConfig(input="twist").resolved_topic() == "cmd_vel"
    assert DeviceConfig(input="twist_stamped", topic="spacenav/twist").resolved_topic() == "spacenav/twist"


# ---------------------------------------------------------------- buttons

def test_one_action_per_press_and_the_first_message_is_the_baseline():
    edges = ButtonEdges({"start": 0, "stop": 2, "discard": -1})
    assert edges.update([1, 0, 0]) == []          # held when the device appeared: not a press
    assert edges.update([1, 0, 0]) == []
    assert edges.update([0, 0, 0]) == []
    assert edges.update([1, 0, 1]) == ["start", "stop"]
    assert edges.update([1, 0, 1]) == []          # still held: no repeat
    assert edges.update([0, 0, 1]) == []
    assert edges.update([1, 0, 1]) == ["start"]


def test_buttons_missing_from_a_message_count_as_released():
    edges = ButtonEdges({"start": 5})
    edges.update([0])
    assert edges.update([0, 0, 0, 0, 0, 1]) == ["start"]


# ---------------------------------------------------------------- keyboard

def keyboard(**overrides) -> KeyboardState:
    config = dict(mode="hold", speed=0.1, first_hold=0.5, repeat_hold=0.1)
    config.update(overrides)
    return KeyboardState(KeyboardConfig(**config), max_speed=0.5)


def test_a_held_key_moves_while_repeats_keep_coming():
    k = keyboard()
    k.press("i", 0.0)
    assert np.allclose(k.velocity(0.4), [0.1, 0.0, 0.0])   # waiting for the first repeat
    k.press("i", 0.45)                                      # the terminal's first repeat
    assert np.allclose(k.velocity(0.5), [0.1, 0.0, 0.0])
    for t in (0.48, 0.51, 0.54):
        k.press("i", t)
    assert np.allclose(k.velocity(0.63), [0.1, 0.0, 0.0])
    assert np.allclose(k.velocity(0.65), 0.0)               # 110 ms without a repeat: released


def test_a_tap_moves_for_first_hold_only():
    k = keyboard()
    k.press("j", 0.0)
    assert np.allclose(k.velocity(0.49), [0.0, 0.1, 0.0])
    assert np.allclose(k.velocity(0.51), 0.0)
    # A later press of the same key is a new first press, not a repeat.
    k.press("j", 2.0)
    assert np.allclose(k.velocity(2.3), [0.0, 0.1, 0.0])


def test_another_motion_key_takes_over_at_once():
    k = keyboard()
    k.press("i", 0.0)
    k.press("t", 0.05)
    assert np.allclose(k.velocity(0.06), [0.0, 0.0, 0.1])


def test_toggle_mode_latches_until_k_or_the_clutch():
    k = keyboard(mode="toggle")
    k.press(",", 0.0)
    assert np.allclose(k.velocity(100.0), [-0.1, 0.0, 0.0])
    k.press("k", 100.0)
    assert np.allclose(k.velocity(100.1), 0.0)
    k.press("b", 101.0)
    k.press(" ", 101.5)
    assert k.clutch and np.allclose(k.velocity(101.6), 0.0)


def test_directions_are_unit_vectors_and_the_layout_is_teleop_twist_keyboards():
    for key, d in DIRECTIONS.items():
        assert np.isclose(np.linalg.norm(d), 1.0), key
    assert DIRECTIONS["i"] == (1, 0, 0) and DIRECTIONS["j"] == (0, 1, 0) and DIRECTIONS["t"] == (0, 0, 1)
    assert np.allclose(DIRECTIONS["u"], np.array([1, 1, 0]) / math.sqrt(2))


def test_clutch_speed_and_episode_keys():
    k = keyboard(speed=0.1, speed_factor=2.0)
    assert not k.clutch
    assert k.press(" ", 0.0) is None and k.clutch
    assert k.press(" ", 0.1) is None and not k.clutch
    k.press("w", 0.2)
    assert np.isclose(k.speed, 0.2)
    for _ in range(5):
        k.press("w", 0.3)
    assert np.isclose(k.speed, 0.5)        # never above the stream's max_speed
    k.press("x", 0.4)
    assert np.isclose(k.speed, 0.25)
    assert [k.press(key, 1.0) for key in ("r", "f", BACKSPACE, "q", "Z")] == ["start", "stop", "discard", "quit",
                                                                               None]


def test_escape_sequences_are_one_key():
    assert split_keys("i\x1b[A\x1b[6~ q") == ["i", UP, "\x1b[6~", " ", "q"]
    assert split_keys("") == []


def test_status_line_shows_recorder_episode_clutch_and_fits_the_width():
    status = RecorderStatus()
    k = keyboard()
    line = status_line(status, k, 0.0)
    assert "recorder not found" in line and "no episode yet" in line and "clutch off" in line
    status.ready = True
    status.on_transition(7, 41)
    status.on_summary(True, 54)
    status.on_summary(False, 100)
    status.on_reply("stop", True, "kept episode_000003 as a cut episode")
    k.press(" ", 0.0)
    k.press("i", 0.0)
    line = status_line(status, k, 0.1)
    for part in ("recorder up", "episode 7 step 42", "2 ended (1 ok)", "last failure in 100 steps", "clutch ON",
                 "moving 'i'", "stop: kept episode_000003"):
        assert part in line, (part, line)
    assert len(status_line(status, k, 0.1, width=40)) == 40
