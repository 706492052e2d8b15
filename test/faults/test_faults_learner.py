"""dac_learner under ordinary faults, in its own process: bad parameters, parameter changes it cannot
apply, bad demonstration messages, a simulator killed and restarted mid-training, SIGTERM."""
from __future__ import annotations

import signal

import pytest

pytestmark = pytest.mark.ros

TRAIN = ["-p", "agent.start_steps:=50", "-p", "eval_episodes:=2", "-p", "eval_every:=100000",
         "-p", "dense_eval_every:=0", "-p", "dense_eval_until:=0", "-p", "checkpoint_every:=100000",
         "-p", "updates_per_tick:=8", "-p", "agent.td3.actor_hidden:=[32]", "-p", "agent.td3.critic_hidden:=[32]"]


def error_lines(log: str) -> list[str]:
    return [line for line in log.splitlines() if "error:" in line]


def training_statuses(ros_client) -> list:
    """The learner's TrainingStatus messages as they arrive (the latched last one first)."""
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

    from dac_msgs.msg import TrainingStatus

    statuses: list = []
    ros_client.node.create_subscription(TrainingStatus, "/training_status", statuses.append, QoSProfile(
        depth=10, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
    return statuses


def learner_and_sim(node_process, run, ns: str, *liveness: str):
    """A learner training against one lockstep kuka_sim in ``ns``, with the ``liveness`` parameters."""
    learner = node_process("dac_ros", "dac_learner", "--ros-args", "-p", f"run_dir:={run}", "-p", "scripted_demos:=3",
                           "-p", "total_steps:=1000000", *liveness, "-p", f"sim_namespaces:=['{ns}']", *TRAIN)
    sim = node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=lockstep", "-r", f"__ns:={ns}")
    return learner, sim


def saved_env_steps(run) -> int:
    import torch

    return torch.load(run / "checkpoints" / "latest.pt", weights_only=True)["counters"]["env_steps"]


@pytest.mark.parametrize("args, names", [
    (["-p", "checkpoint_every:=0"], "checkpoint_every"),
    (["-p", "control_hz:=-1.0"], "control_hz"),
    (["-p", "task:=Nope-v0"], "task"),
    (["-p", "agent.td3.gamma:=2.0"], "agent.td3.gamma"),
    (["-p", "demos:=['/nonexistent/bags']"], "/nonexistent/bags"),
])
def test_a_bad_parameter_ends_the_learner_with_one_line_naming_it(node_process, tmp_path, args, names):
    proc = node_process("dac_ros", "dac_learner", "--ros-args", "-p", f"run_dir:={tmp_path / 'run'}", *args)
    assert proc.wait_exit(120) == 1
    log = proc.log()
    [line] = error_lines(log)
    assert line.startswith("dac_learner: error: ") and names in line, log
    assert "Traceback" not in log
    assert not (tmp_path / "run").exists()   # nothing half-made is left behind


def test_parameters_are_read_only_and_bad_demonstrations_never_kill_the_learner(node_process, ros_client, tmp_path):
    import torch
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy

    from dac_msgs.msg import Transition

    run, statuses = tmp_path / "run", training_statuses(ros_client)
    learner = node_process("dac_ros", "dac_learner", "--ros-args", "-p", f"run_dir:={run}", "-p", "live_demos:=1",
                           *TRAIN)
    assert ros_client.spin_until(lambda: statuses, timeout=120), learner.log()[-3000:]

    # `ros2 param set /dac_learner total_steps 7` is refused: no change is applied after start-up.
    client = ros_client.node.create_client(SetParameters, "/dac_learner/set_parameters")
    assert ros_client.wait_for_service(client, 60)
    value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=7)
    [result] = ros_client.call(client, SetParameters.Request(parameters=[Parameter(name="total_steps", value=value)]),
                               timeout=30).results
    assert not result.successful and "read-only" in result.reason

    pub = ros_client.node.create_publisher(Transition, "/demonstrations",
                                           QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE))
    assert ros_client.spin_until(lambda: pub.get_subscription_count() > 0, timeout=60)

    def demo_step(step, action, last=False, episode_id=5):
        msg = Transition(episode_id=episode_id, step=step, task="KukaReach-v0", terminated=last)
        msg.header.frame_id = "world"
        msg.observation = [0.1] * 42
        msg.next_observation = [0.2] * 42
        msg.action = action
        pub.publish(msg)

    # The three messages that used to kill it: NaN actions, a 7-value action, then terminated=true.
    demo_step(0, [float("nan")] * 3)
    demo_step(1, [0.0] * 7)
    demo_step(2, [0.0] * 3, last=True)
    # Then a valid one-step demonstration: it is taken, and training could start.
    demo_step(0, [0.5, 0.0, 0.0], last=True, episode_id=6)

    def counted():
        stats = {s.name: s.value for s in statuses[-1].statistics}
        return stats.get("rejected_demo_non_finite") == 1 and stats.get("rejected_demo_shape") == 1 \
            and stats.get("rejected_demo_step_order") == 1
    assert ros_client.spin_until(lambda: "live demonstration 1/1" in learner.log() and counted(), timeout=60), \
        learner.log()[-3000:]
    assert learner.alive()
    assert learner.stop(signal.SIGTERM, timeout=60) == 0, learner.log()[-3000:]
    state = torch.load(run / "checkpoints" / "latest.pt", weights_only=True)
    expert = state["expert"]["data"]
    assert expert.shape[0] == 2   # the valid step and its absorbing transition: nothing of the bad ones
    assert torch.all(torch.isfinite(expert))


def test_a_simulator_killed_and_restarted_mid_training_is_recovered_and_sigterm_keeps_every_step(
        node_process, ros_client, tmp_path):
    run, statuses = tmp_path / "run", training_statuses(ros_client)
    learner, sim = learner_and_sim(node_process, run, "/f0", "-p", "step_timeout:=0.5", "-p", "step_retries:=2")

    def steps() -> int:
        return statuses[-1].env_steps if statuses else 0
    assert ros_client.spin_until(lambda: steps() >= 60, timeout=240), learner.log()[-3000:]
    sim.stop(signal.SIGKILL)
    stalled = steps()
    node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=lockstep", "-r", "__ns:=/f0")
    assert ros_client.spin_until(lambda: steps() >= stalled + 60, timeout=240), learner.log()[-3000:]
    stats = {s.name: s.value for s in statuses[-1].statistics}
    assert sum(v for k, v in stats.items() if k.startswith("aborted_")) >= 1, stats
    assert learner.stop(signal.SIGTERM, timeout=60) == 0, learner.log()[-3000:]
    assert saved_env_steps(run) >= steps() > stalled   # SIGTERM loses no step


def test_a_simulator_gone_for_good_ends_the_learner_with_status_1_after_peer_timeout_keeping_every_step(
        node_process, ros_client, tmp_path):
    run, statuses = tmp_path / "run", training_statuses(ros_client)
    learner, sim = learner_and_sim(node_process, run, "/g0", "-p", "step_timeout:=0.5", "-p", "step_retries:=1",
                                   "-p", "reply_timeout:=1.0", "-p", "peer_timeout:=5.0")
    # past the random start (agent.start_steps 50), so updates run while it waits
    assert ros_client.spin_until(lambda: statuses and statuses[-1].env_steps >= 120, timeout=240), \
        learner.log()[-3000:]
    sim.stop(signal.SIGKILL)
    assert learner.wait_exit(180) == 1, learner.log()[-3000:]
    [line] = [line for line in learner.log().splitlines() if "[ERROR]" in line]
    assert "simulator /g0 sent nothing" in line and "checkpoint saved, stopping" in line, line
    assert "Traceback" not in learner.log()
    assert saved_env_steps(run) >= statuses[-1].env_steps >= 120
