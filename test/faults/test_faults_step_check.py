"""The door every received step passes (dac_ros.transitions.StepCheck), the live-demonstration
assembler behind it, and the teleop mapper's frame and range rules: the valid-looking messages
of the reliability benchmark's second flood (a foreign frame, an absurd observation) are refused."""
from __future__ import annotations

import numpy as np
import pytest

from dac_kuka_sim.layout import observation_layout
from dac_ros.teleop import Rejection, TeleopConfig, TeleopMapper
from dac_ros.transitions import EpisodeAssembler, Rejected, StepCheck

TASK = "KukaReach-v0"
LAYOUT = observation_layout(TASK)


def real_step(rng=np.random.default_rng(0)):
    low, high = LAYOUT.bounds()
    obs = rng.uniform(low, high).astype(np.float32)
    nxt = rng.uniform(low, high).astype(np.float32)
    return obs, np.array([0.1, -0.2, 1.0], np.float32), nxt


CHECK = StepCheck.for_task(TASK, LAYOUT.dim, 3, "world")


def test_a_step_inside_the_layout_in_the_simulators_frame_passes_unchanged():
    obs, act, nxt = real_step()
    o, a, n = CHECK("world", obs, act, nxt, 0.5)
    assert np.array_equal(o, obs) and np.array_equal(a, act) and np.array_equal(n, nxt)
    low, high = LAYOUT.bounds()
    CHECK("world", low, act, high)                       # the bounds themselves are inside


@pytest.mark.parametrize("change, reason", [
    ({"frame": "flood_frame"}, "frame"),
    ({"frame": ""}, "frame"),
    ({"next_obs": "absurd"}, "out_of_bounds"),
    ({"obs": "absurd"}, "out_of_bounds"),
    ({"reward": float("nan")}, "non_finite"),
    ({"action": np.array([0.0, 1.5, 0.0], np.float32)}, "action_range"),
    ({"action": np.zeros(7, np.float32)}, "shape"),
])
def test_a_step_that_breaks_a_rule_is_refused_with_its_reason(change, reason):
    obs, act, nxt = real_step()
    args = {"frame": "world", "obs": obs, "action": act, "next_obs": nxt, "reward": 0.0, **change}
    for key in ("obs", "next_obs"):
        if isinstance(args[key], str):
            args[key] = np.full(LAYOUT.dim, 1e6, np.float32)
    with pytest.raises(Rejected) as caught:
        CHECK(args["frame"], args["obs"], args["action"], args["next_obs"], args["reward"])
    assert caught.value.reason == reason


def test_an_unknown_task_size_checks_no_bounds_and_a_known_task_is_found_by_its_size():
    assert StepCheck.for_task("", 5, 3, "world").bounds is None
    found = StepCheck.for_task("", LAYOUT.dim, 3, "world")
    assert found.bounds is not None and np.array_equal(found.bounds[0], LAYOUT.bounds()[0])


def test_the_assembler_builds_episodes_only_from_checked_steps_in_order():
    assembler = EpisodeAssembler(CHECK)
    obs, act, nxt = real_step()
    with pytest.raises(Rejected):
        assembler.add(5, 0, obs, act, np.full(LAYOUT.dim, 1e6), False, False, frame="world")
    with pytest.raises(Rejected):
        assembler.add(5, 0, obs, act, nxt, False, False, frame="flood_frame")
    assert assembler.add(5, 0, obs, act, nxt, False, False, frame="world") is None
    episode = assembler.add(5, 1, nxt, act, obs, True, False, frame="world")
    assert len(episode) == 2 and episode.terminated
    assert assembler.rejected == {"out_of_bounds": 1, "frame": 1}


def moving_mapper(**config):
    mapper = TeleopMapper(TeleopConfig(smoothing_tau=0.0, **config))
    q = np.array([0.0, 0.0, 0.0, 1.0])
    return mapper, q


def test_poses_in_another_frame_are_rejected_once_the_tracking_frame_is_known():
    mapper, q = moving_mapper()
    assert mapper.add_pose(0.00, np.zeros(3), q, frame="vr_world") is None      # the first pose fixes it
    assert mapper.add_pose(0.01, np.full(3, 0.001), q, frame="flood_frame") is Rejection.WRONG_FRAME
    assert mapper.add_pose(0.02, np.full(3, 0.002), q, frame="vr_world") is None
    configured, _ = moving_mapper(pose_frame="tracker")
    assert configured.add_pose(0.0, np.zeros(3), q, frame="vr_world") is Rejection.WRONG_FRAME
    assert configured.add_pose(0.1, np.zeros(3), q, frame="tracker") is None


def test_an_absurd_position_is_never_taken_not_even_as_the_re_anchor_after_tracking_loss():
    mapper, q = moving_mapper()
    mapper.set_clutch(True)
    assert mapper.add_pose(0.00, np.array([0.3, 0.0, 1.0]), q) is None
    assert mapper.add_pose(0.01, np.array([0.3, 0.5, 1.0]), q) is Rejection.TRACKING_LOSS   # a jump: re-anchor next
    assert mapper.add_pose(0.02, np.full(3, 1e6), q) is Rejection.OUT_OF_RANGE           # not that one
    assert mapper.add_pose(0.03, np.array([0.3, 0.5, 1.0]), q) is None
    assert mapper.add_pose(0.04, np.array([0.31, 0.5, 1.0]), q) is None
    displacement, _ = mapper.tick(0.05)
    assert np.allclose(displacement, [0.01, 0.0, 0.0])
