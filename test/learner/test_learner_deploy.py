"""Deploy mode's rules (dac_ros.deploy.PolicyDriver), without ROS: the policy acts on each fresh
observation, and the arm holds still while paused, for a refused observation, and when the
observations stop."""
from __future__ import annotations

import numpy as np
import pytest

from dac_ros.deploy import PolicyDriver
from dac_ros.learner import Command, Warning
from dac_ros.transitions import StepCheck

CHECK = StepCheck.for_task("KukaReach-v0", 42, 3, "world")
LOW, HIGH = CHECK.bounds
GOOD = ((LOW + HIGH) / 2).astype(np.float32)
ACTION = np.array([0.5, -0.25, 0.125], np.float32)


class Policy:
    def __init__(self):
        self.seen: list[np.ndarray] = []

    def __call__(self, obs):
        self.seen.append(obs.copy())
        return ACTION


def driver(timeout: float = 0.5):
    policy = Policy()
    return PolicyDriver(policy, ["/a", "/b"], CHECK, command_timeout=timeout, now=0.0), policy


def commands(outputs) -> dict[str, np.ndarray]:
    return {o.sim: o.action for o in outputs if isinstance(o, Command)}


def test_the_policy_acts_on_each_fresh_observation():
    d, policy = driver()
    [reset] = d.on_reset("/a", GOOD, now=0.1)
    assert reset.sim == "/a" and np.array_equal(reset.action, ACTION)
    nxt = GOOD + np.float32(0.01) * (HIGH > LOW)
    [step] = d.on_transition("/a", "world", GOOD, ACTION, nxt, 0.0, now=0.2)
    np.testing.assert_array_equal(policy.seen[-1], nxt)            # it acts on where the step ended
    assert np.array_equal(step.action, ACTION)


def test_pause_holds_every_simulator_still_at_once_and_until_resumed():
    d, policy = driver()
    assert set(commands(d.pause(True))) == {"/a", "/b"}
    assert all(not a.any() for a in commands(d.pause(True)).values())
    [held] = d.on_reset("/a", GOOD, now=0.1)
    assert not held.action.any() and policy.seen == []             # paused: the policy is not asked
    assert d.pause(False) == []                                    # resuming moves nothing by itself
    [moved] = d.on_transition("/a", "world", GOOD, ACTION, GOOD, 0.0, now=0.2)
    assert np.array_equal(moved.action, ACTION)


@pytest.mark.parametrize("case, reason", [("nan", "non_finite"), ("short", "shape"), ("far", "out_of_bounds"),
                                          ("frame", "frame")])
def test_a_refused_observation_holds_still_and_says_why(case, reason):
    d, policy = driver()
    nxt, frame = GOOD.copy(), "world"
    if case == "nan":
        nxt[3] = np.nan
    elif case == "short":
        nxt = nxt[:-1]
    elif case == "far":
        nxt[0] = HIGH[0] + 5.0
    else:
        frame = "elsewhere"
    warning, hold = d.on_transition("/b", frame, GOOD, ACTION, nxt, 0.0, now=0.1)
    assert isinstance(warning, Warning) and warning.key == f"deploy-{reason}" and "holding still" in warning.text
    assert hold.sim == "/b" and not hold.action.any() and policy.seen == []


def test_a_silent_simulator_gets_zero_displacement_once_per_timeout():
    d, _ = driver(timeout=0.5)
    d.on_reset("/a", GOOD, now=0.0)
    assert d.tick(0.4) == []
    assert set(commands(d.tick(0.6))) == {"/a", "/b"}              # both silent for longer than 0.5 s
    assert d.tick(0.9) == []                                       # once per period, not on every tick
    d.on_transition("/a", "world", GOOD, ACTION, GOOD, 0.0, now=1.0)
    assert set(commands(d.tick(1.2))) == {"/b"}                    # /a spoke at 1.0, /b's zero was at 0.6


def test_silence_counts_from_the_reset_asked_at_start_up_not_from_construction():
    # Discovery can take longer than the timeout: a hold sent before the first answer would step a
    # lockstep simulator with zero displacement and put a second command in flight.
    d, _ = driver(timeout=0.5)
    d.asked("/a", now=2.0)
    d.asked("/b", now=2.0)
    assert d.tick(2.4) == []
    d.on_reset("/a", GOOD, now=2.45)
    assert set(commands(d.tick(2.6))) == {"/b"}                    # /b's answer is overdue by then
