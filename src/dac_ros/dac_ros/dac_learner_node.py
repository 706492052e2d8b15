"""``dac_learner``: DAC trained online over ROS topics from recorded bags, or a trained policy deployed.

Run: ``ros2 run dac_ros dac_learner --ros-args -p demos:="['demos/*']" -p run_dir:=runs/reach``.

For each simulator namespace ``ns`` in ``sim_namespaces`` (``[""]`` = the
learner's own namespace; ``["/sim0", "/sim1"]`` drives two simulators into one
replay buffer) it uses:
    ``<ns>/transition``       dac_msgs/Transition in (the simulator's steps)
    ``<ns>/delta_twist_cmds`` geometry_msgs/TwistStamped out (linear = action x
                              max_step / control period: MoveIt Servo's delta-twist)
    ``<ns>/reset_episode``    dac_msgs/srv/ResetEpisode client
and for the whole learner:
    ``demonstrations``        dac_msgs/Transition in: live demonstrations (e.g.
                              ``dac_bag play`` of a recorded bag) added to the expert buffer
    ``training_status``       dac_msgs/TrainingStatus out (2 Hz and once more at the end; latched:
                              a subscriber that joins late gets the latest at once)
    ``~/pause``               std_srvs/SetBool (deploy: true = hold still)

mode ``train``: the logic of dac_ros.learner.OnlineLearner (the in-process
trainer's schedule, seeds and evaluation, over N simulators in lockstep mode,
with its liveness rule: lost commands are sent again, episodes that lost a step
or whose simulator restarted are aborted and reset, a simulator silent for
``peer_timeout`` ends the run with exit status 1 after a checkpoint); gradient
updates run between callbacks in chunks of ``updates_per_tick``; the run
directory is the in-process trainer's (dac_ros.learner_setup: a restart with the same
``run_dir`` resumes from its latest checkpoint, evaluations and best-so-far
included). SIGINT and SIGTERM save a checkpoint and exit 0; the node exits 0 at
the step budget. Every received transition and demonstration step is checked
(sizes, finite values, ids, step order) before it reaches a buffer; a step that
arrives while its topic has a second publisher is held until the simulator's next
step confirms it. Rejections and aborted episodes are counted in ``training_status``.
mode ``deploy``: loads ``checkpoint`` (default: best.pt, else latest.pt) and drives the simulators
with the deterministic policy (dac_ros.deploy.PolicyDriver); zero displacement when paused, for
an observation the step check refuses, or when no observation arrived within ``command_timeout``.

Every parameter is read-only (set it at start-up) and checked: a bad value ends the
node with one line naming it.
"""
from __future__ import annotations

import time

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from dac_ros.core.device import cpu_threads
from dac_ros.core.training import early_stop_note
from dac_ros.learner import Command, Rejected, Reset, Warning
from dac_ros.learner_setup import (LearnerPlan, LiveDemonstrations, RunKeeper, learner_params, open_deployment,
                                   open_training, status_numbers)
from dac_ros.liveness import PeerGone
from dac_ros.node_runner import KeyedThrottle, finish, run_node
from dac_ros.ros_params import declare_all

#: The parameters with the paper's agent defaults (the README's table); a ``preset`` changes the agent's defaults.
PARAMS = learner_params()

RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
#: The status is state, not a stream: the latest one is kept for subscribers that join later.
LATCHED = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
FINAL_STATUS_ACK_TIMEOUT_S = 2.0
TRANSITIONS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
WARN_EVERY_S = 2.0


class SimulatorLink:
    """One simulator's endpoints as the learner uses them: its steps in, commands out, resets asked
    (a newer reset request replaces one still unanswered)."""

    def __init__(self, node: "DacLearner", ns: str, scale: float):
        from dac_msgs.msg import Transition
        from dac_msgs.srv import ResetEpisode
        from geometry_msgs.msg import TwistStamped

        self.node, self.ns, self.scale = node, ns, scale   # scale: action -> m/s over one control period
        self._twist, self._reset = TwistStamped, ResetEpisode
        self.transition_topic = f"{ns}/transition"
        self.pub = node.create_publisher(TwistStamped, f"{ns}/delta_twist_cmds", RELIABLE)
        self.client = node.create_client(ResetEpisode, f"{ns}/reset_episode")
        node.create_subscription(Transition, self.transition_topic, lambda msg: node.on_transition(ns, msg),
                                 TRANSITIONS)
        self.pending = None

    def publishers(self) -> int:
        """How many publishers its transition topic has now (a second one means steps are held)."""
        return self.node.count_publishers(self.transition_topic)

    def reset(self, task: str, seed: int, evaluation: bool = False) -> None:
        if self.pending is not None and not self.pending.done():
            self.client.remove_pending_request(self.pending)
        future = self.pending = self.client.call_async(self._reset.Request(task=task, target=-1, seed=seed,
                                                                          evaluation=evaluation))
        future.add_done_callback(self._answered)

    def _answered(self, future) -> None:
        if self.pending is future:
            self.pending = None
        self.node.on_reset(self.ns, future.result())

    def send(self, action: np.ndarray) -> None:
        msg = self._twist()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(a) * self.scale for a in action)
        self.pub.publish(msg)


class DacLearner(Node):
    def __init__(self) -> None:
        super().__init__("dac_learner")
        from dac_msgs.msg import TrainingStatus, Transition
        from std_srvs.srv import SetBool

        self._status_type = TrainingStatus
        import torch

        chosen = declare_all(self, [p for p in PARAMS if p.name == "preset"])   # first: it sets the agent's defaults
        self.plan = LearnerPlan.from_values({**chosen, **declare_all(self, learner_params(chosen["preset"], skip=("preset",)))})
        self.s, self.sims = self.plan.settings, self.plan.sims
        torch.set_num_threads(cpu_threads(self.s.threads))
        self.links = {ns: SimulatorLink(self, ns, self.s.max_step * self.s.control_hz) for ns in self.sims}
        self.create_subscription(Transition, "demonstrations", self.on_demonstration, TRANSITIONS)
        self.status_pub = self.create_publisher(TrainingStatus, "training_status", LATCHED)
        self.create_service(SetBool, "~/pause", self.srv_pause)
        self.log = KeyedThrottle(self.get_logger(), WARN_EVERY_S)
        self.live = LiveDemonstrations(self.plan.check, self.s.live_demos)
        self.started = False
        self.learner = self.driver = None
        if self.s.mode == "deploy":
            from dac_ros.deploy import PolicyDriver

            self.agent, path = open_deployment(self.plan)
            self.driver = PolicyDriver(lambda obs: self.agent.act(obs, explore=False), self.sims, self.plan.check,
                                       self.s.command_timeout, time.monotonic())
            self.get_logger().info(f"deploying {path} on {self.sims}")
        else:
            self.agent, run, self.learner = open_training(self.plan, self.get_logger().info)
            self.keeper = RunKeeper(run, self.agent, self.learner, self.s)
            if self.s.live_demos > 0 and self.agent.expert is None:
                self.get_logger().info(f"waiting for {self.s.live_demos} demonstrations on "
                                       f"{self.resolve_topic_name('demonstrations')}")
        self.create_timer(0.001, self.on_tick)
        self.create_timer(0.5, self.publish_status)

    # ------------------------------------------------------------------ what comes in

    def on_reset(self, sim: str, response) -> None:
        if response is None or not response.success:
            self.get_logger().warning(f"{sim or '/'}: reset_episode failed: {getattr(response, 'message', '')}")
        if self.driver is not None:
            if response is not None and response.success:
                self.dispatch(self.driver.on_reset(sim, response.observation, time.monotonic()))
            return
        self.dispatch(self.learner.on_reset(sim, bool(response and response.success),
                                            int(response.episode_id) if response else 0,
                                            np.asarray(response.observation if response else [], np.float32)))

    def on_transition(self, sim: str, msg) -> None:
        if self.driver is not None:
            self.dispatch(self.driver.on_transition(sim, msg.header.frame_id, msg.observation, msg.action,
                                                    msg.next_observation, float(msg.reward), time.monotonic()))
            return
        try:
            self.dispatch(self.learner.on_transition(
                sim, int(msg.episode_id), int(msg.step), msg.observation, msg.action, msg.next_observation,
                bool(msg.terminated), bool(msg.truncated), float(msg.reward), frame=msg.header.frame_id,
                publishers=self.links[sim].publishers()))
        except Rejected as error:
            self.log("warning", f"reject-{error.reason}", f"rejected a transition: {error}")

    def on_demonstration(self, msg) -> None:
        if self.learner is None:
            return
        try:
            line = self.live.add(self.agent, int(msg.episode_id), int(msg.step), msg.observation, msg.action,
                                 msg.next_observation, bool(msg.terminated), bool(msg.truncated), float(msg.reward),
                                 frame=msg.header.frame_id)
        except Rejected as error:
            self.log("warning", f"reject-demo-{error.reason}", f"rejected a demonstration step: {error}")
            return
        if line:
            self.get_logger().info(line)

    def srv_pause(self, request, response):
        if self.driver is not None:
            self.dispatch(self.driver.pause(bool(request.data)))
        response.success = self.driver is not None
        response.message = ("paused" if request.data else "running") if self.driver else "pause is for deploy mode"
        return response

    # ------------------------------------------------------------------ the loop

    def on_tick(self) -> None:
        if not self.started:
            self._maybe_start()
        elif self.driver is not None:
            self.dispatch(self.driver.tick(time.monotonic()))
        else:
            self._train_tick()

    def _maybe_start(self) -> None:
        if not all(link.client.service_is_ready() for link in self.links.values()):
            return
        if self.driver is not None:
            self.started = True
            for sim, link in self.links.items():  # a first observation for each simulator
                self.driver.asked(sim, time.monotonic())
                link.reset(self.s.task, seed=-1)
            return
        if self.agent.expert is None and self.agent.config.imitation:
            return  # live demonstrations still to come
        self.started = True
        self.learner.tick(time.monotonic())
        self.dispatch(self.learner.start())

    def _train_tick(self) -> None:
        try:
            self.dispatch(self.learner.tick(time.monotonic()))
        except PeerGone as gone:
            self.say([self.keeper.save()])
            self.get_logger().error(f"{gone}; checkpoint saved, stopping")
            finish(self, 1)
            return
        stats = self.learner.run_updates(self.s.updates_per_tick)
        if stats:
            self.keeper.last_stats = stats
        self.dispatch(self.learner.poll())
        self.say(self.keeper.take_evaluations() + self.keeper.save_if_due())
        if self.learner.finished:
            early = f" ({early_stop_note(self.plan.loop)})" if self.learner.stopped_early else ""
            self.say([self.keeper.save(), f"done: {self.agent.env_steps} env steps{early}; run directory "
                                          f"{self.keeper.run.path}"])
            self.publish_status()  # the final numbers reach every subscriber before the node goes
            self.status_pub.wait_for_all_acked(Duration(seconds=FINAL_STATUS_ACK_TIMEOUT_S))
            finish(self, 0)

    # ------------------------------------------------------------------ what goes out

    def dispatch(self, outputs) -> None:
        for out in outputs:
            if isinstance(out, Command):
                self.links[out.sim].send(out.action)
            elif isinstance(out, Reset):
                self.links[out.sim].reset(self.s.task, out.seed, out.evaluation)
            elif isinstance(out, Warning):
                self.log("warning", out.key, out.text, out.throttle)

    def say(self, lines: list[str]) -> None:
        for line in lines:
            self.get_logger().info(line)

    def on_stop(self) -> None:
        """SIGINT / SIGTERM: nothing learned is lost."""
        if self.learner is not None:
            self.say([self.keeper.save()])

    def publish_status(self) -> None:
        from dac_msgs.msg import NamedScalar

        fields, statistics = status_numbers(self.agent, self.learner, self.keeper.last_stats if self.learner else {},
                                            self.live.rejected)
        msg = self._status_type(**fields)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.statistics = [NamedScalar(name=k, value=v) for k, v in statistics.items()]
        self.status_pub.publish(msg)


def main(args: list[str] | None = None) -> None:
    run_node(DacLearner, args, on_stop=DacLearner.on_stop, program="dac_learner", events_executor=True)


if __name__ == "__main__":
    main()
