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

import math
import time

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from dac_ros.learner import Command, LearnerSettings, Rejected, Reset, Warning
from dac_ros.learner_setup import (AGENT_DEFAULTS, AGENT_FROM_ALGO, LOOP_DEFAULTS, LOOP_FROM_SEED, LearnerPlan,
                                   LiveDemonstrations, open_deployment, open_training)
from dac_ros.liveness import LivenessConfig, PeerGone
from dac_ros.node_runner import KeyedThrottle, finish, run_node
from dac_ros.ros_params import dataclass_params, declare_all
from dac_ros.transitions import TransitionRules

PARAMS = (dataclass_params("", LearnerSettings()) + dataclass_params("", LOOP_DEFAULTS, skip=LOOP_FROM_SEED)
          + dataclass_params("", LivenessConfig()) + dataclass_params("", TransitionRules())
          + dataclass_params("agent", AGENT_DEFAULTS, skip=AGENT_FROM_ALGO))

RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
#: The status is state, not a stream: the latest one is kept for subscribers that join later.
LATCHED = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
FINAL_STATUS_ACK_TIMEOUT_S = 2.0
TRANSITIONS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
WARN_EVERY_S = 2.0


class DacLearner(Node):
    def __init__(self) -> None:
        super().__init__("dac_learner")
        from dac_msgs.msg import TrainingStatus, Transition
        from dac_msgs.srv import ResetEpisode
        from geometry_msgs.msg import TwistStamped
        from std_srvs.srv import SetBool

        self._twist, self._reset_type, self._status_type = TwistStamped, ResetEpisode, TrainingStatus
        import torch

        torch.set_num_threads(1)
        self.plan = LearnerPlan.from_values(declare_all(self, PARAMS))
        self.s, self.sims = self.plan.settings, self.plan.sims
        self.pubs, self.reset_clients, self.pending_resets = {}, {}, {}
        self.transition_topics = {ns: f"{ns}/transition" for ns in self.sims}
        for ns in self.sims:
            self.pubs[ns] = self.create_publisher(TwistStamped, f"{ns}/delta_twist_cmds", RELIABLE)
            self.reset_clients[ns] = self.create_client(ResetEpisode, f"{ns}/reset_episode")
            self.create_subscription(Transition, self.transition_topics[ns],
                                     lambda msg, ns=ns: self.on_transition(ns, msg), TRANSITIONS)
        self.create_subscription(Transition, "demonstrations", self.on_demonstration, TRANSITIONS)
        self.status_pub = self.create_publisher(TrainingStatus, "training_status", LATCHED)
        self.create_service(SetBool, "~/pause", self.srv_pause)
        self.log = KeyedThrottle(self.get_logger(), WARN_EVERY_S)
        self.live = LiveDemonstrations(self.plan.check, self.s.live_demos)
        self.last_stats: dict[str, float] = {}
        self.started = False
        self.learner = self.driver = None
        if self.s.mode == "deploy":
            from dac_ros.deploy import PolicyDriver

            self.agent, path = open_deployment(self.s)
            self.driver = PolicyDriver(lambda obs: self.agent.act(obs, explore=False), self.sims, self.plan.check,
                                       self.s.command_timeout, time.monotonic())
            self.get_logger().info(f"deploying {path} on {self.sims}")
        else:
            from dac_ros.run_dir import next_checkpoint_step

            self.agent, self.run, self.learner = open_training(self.plan, self.get_logger().info)
            self.next_checkpoint = next_checkpoint_step(self.agent.env_steps, self.s.checkpoint_every)
            if self.s.live_demos > 0 and self.agent.expert is None:
                self.get_logger().info(f"waiting for {self.s.live_demos} demonstrations on "
                                       f"{self.resolve_topic_name('demonstrations')}")
        self.create_timer(0.001, self.on_tick)
        self.create_timer(0.5, self.publish_status)

    # ------------------------------------------------------------------ what comes in

    def on_reset(self, sim: str, future) -> None:
        if self.pending_resets.get(sim) is future:
            del self.pending_resets[sim]
        response = future.result()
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
                publishers=self.count_publishers(self.transition_topics[sim])))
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
        if not all(c.service_is_ready() for c in self.reset_clients.values()):
            return
        if self.driver is not None:
            self.started = True
            for sim in self.sims:  # a first observation for each simulator
                self.request_reset(sim, self._reset_type.Request(task=self.s.task, target=-1, seed=-1))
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
            self.save()
            self.get_logger().error(f"{gone}; checkpoint saved, stopping")
            finish(self, 1)
            return
        stats = self.learner.run_updates(self.s.updates_per_tick)
        if stats:
            self.last_stats = stats
        self.dispatch(self.learner.poll())
        for row in self.learner.evaluation.new_rows:
            self.run.record_evaluation(self.agent, row)
            self.get_logger().info(f"evaluation at {row['env_steps']} env steps: success {row['success_rate']:.2f}, "
                                   f"return {row['mean_return']:.2f}")
        self.learner.evaluation.new_rows.clear()
        if self.agent.env_steps >= self.next_checkpoint:
            self.save()
        if self.learner.finished:
            self.save()
            self.get_logger().info(f"done: {self.agent.env_steps} env steps; run directory {self.run.path}")
            self.publish_status()  # the final numbers reach every subscriber before the node goes
            self.status_pub.wait_for_all_acked(Duration(seconds=FINAL_STATUS_ACK_TIMEOUT_S))
            finish(self, 0)

    # ------------------------------------------------------------------ what goes out

    def dispatch(self, outputs) -> None:
        for out in outputs:
            if isinstance(out, Command):
                self.send(out.sim, out.action)
            elif isinstance(out, Reset):
                self.request_reset(out.sim, self._reset_type.Request(task=self.s.task, target=-1, seed=out.seed,
                                                                     evaluation=out.evaluation))
            elif isinstance(out, Warning):
                self.log("warning", out.key, out.text, out.throttle)

    def request_reset(self, sim: str, request) -> None:
        old = self.pending_resets.pop(sim, None)
        if old is not None and not old.done():
            self.reset_clients[sim].remove_pending_request(old)
        future = self.reset_clients[sim].call_async(request)
        self.pending_resets[sim] = future
        future.add_done_callback(lambda done, sim=sim: self.on_reset(sim, done))

    def send(self, sim: str, action: np.ndarray) -> None:
        msg = self._twist()
        msg.header.stamp = self.get_clock().now().to_msg()
        scale = self.s.max_step * self.s.control_hz  # action -> m/s over one control period
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(a) * scale for a in action)
        self.pubs[sim].publish(msg)

    def save(self) -> None:
        from dac_ros.run_dir import next_checkpoint_step

        path = self.run.save(self.agent, {"path": str(self.run.latest), **self.last_stats})
        self.next_checkpoint = next_checkpoint_step(self.agent.env_steps, self.s.checkpoint_every)
        self.get_logger().info(f"checkpoint of {self.agent.env_steps} env steps: {path}")
        self.run.plot(f"{self.s.task} {self.s.algo} seed {self.s.seed} (dac_learner)")

    def on_stop(self) -> None:
        """SIGINT / SIGTERM: nothing learned is lost."""
        if self.learner is not None:
            self.save()

    def publish_status(self) -> None:
        from dac_msgs.msg import NamedScalar

        msg = self._status_type()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.env_steps = int(self.agent.env_steps)
        msg.gradient_updates = int(self.agent.td3_steps)
        evaluations = self.learner.evaluation.rows if self.learner is not None else []
        msg.eval_success_rate = float(evaluations[-1]["success_rate"]) if evaluations else math.nan
        msg.eval_env_steps = int(evaluations[-1]["env_steps"]) if evaluations else 0
        counts = self.learner.counts() if self.learner is not None else {}
        counts.update({f"rejected_demo_{k}": v for k, v in self.live.rejected.items()})
        msg.statistics = [NamedScalar(name=k, value=float(v)) for k, v in sorted({**self.last_stats, **counts}.items())
                          if isinstance(v, (int, float))]
        self.status_pub.publish(msg)


def main(args: list[str] | None = None) -> None:
    run_node(DacLearner, args, on_stop=DacLearner.on_stop, program="dac_learner", events_executor=True)


if __name__ == "__main__":
    main()
