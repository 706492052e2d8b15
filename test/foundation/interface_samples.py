"""A fully populated sample of every dac_msgs interface, shared by the test and its peer process.

Values are exactly representable in float32 so that equality after a DDS round
trip is exact.
"""
from __future__ import annotations

TOPIC_PREFIX = "/dac_test"


def message_samples() -> dict:
    """Message type name -> a sample instance with every field set to a non-default value."""
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    from dac_msgs.msg import EpisodeGoal, EpisodeSummary, NamedScalar, TrainingStatus, Transition

    header = Header(stamp=Time(sec=12, nanosec=345_000_000), frame_id="world")
    return {
        "Transition": Transition(
            header=header, episode_id=2**40 + 7, step=41, task="KukaReach-v0",
            observation=[0.5, -1.25, 3.0, 0.0, 1e-3 * 1024],
            action=[1.0, -0.5, 0.25],
            next_observation=[0.75, -1.0, 2.5, 1.0, -8.0],
            reward=1.0, terminated=True, truncated=False),
        "EpisodeSummary": EpisodeSummary(
            header=header, episode_id=9, task="KukaPushNext-v0", target=2, length=117,
            success=True, episode_return=1.0, evaluation=True),
        "EpisodeGoal": EpisodeGoal(
            header=header, episode_id=2**35 + 3, task="KukaPushNext-v0", target=1, target_colour="green",
            next_to=2, next_to_colour="blue", seed=2**40 + 11,
            description="push the green block next to the blue one"),
        "NamedScalar": NamedScalar(name="critic_loss", value=0.125),
        "TrainingStatus": TrainingStatus(
            header=header, env_steps=123_456, gradient_updates=98_765, eval_success_rate=0.875,
            eval_env_steps=120_000,
            statistics=[NamedScalar(name="critic_loss", value=0.5),
                        NamedScalar(name="discriminator_loss", value=1.375)]),
    }


def reset_request():
    from dac_msgs.srv import ResetEpisode

    return ResetEpisode.Request(task="KukaReach-v0", target=1, seed=2**33 + 5, evaluation=True)


def reset_response_for(request):
    """The deterministic response the peer gives to ``request`` (every field depends on it)."""
    from dac_msgs.srv import ResetEpisode

    return ResetEpisode.Response(
        success=True, message=f"reset {request.task} target {request.target}",
        episode_id=request.seed + 1, target=request.target + 1,
        observation=[float(request.target), 0.5, -2.0, 1.0 if request.evaluation else 0.0])
