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
directory is the in-process trainer's (dac_ros.run_dir: a restart with the same
``run_dir`` resumes from its latest checkpoint, evaluations and best-so-far
included). SIGINT and SIGTERM save a checkpoint and exit 0; the node exits 0 at
the step budget. Every received transition and demonstration step is checked
(sizes, finite values, ids, step order) before it reaches a buffer; rejections
and aborted episodes are counted in ``training_status``.
mode ``deploy``: loads ``checkpoint`` (default: best.pt, else latest.pt) and drives the simulators with the
deterministic policy; zero displacement when paused or when no fresh
observation arrived within ``command_timeout``.

Every parameter is read-only (set it at start-up) and checked: a bad value ends the
node with one line naming it.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from dac_ros.core.config import AgentConfig, variant
from dac_ros.core.training import LoopConfig
from dac_ros.learner import Command, LearnerSettings, OnlineConfig, OnlineLearner, Rejected, Reset, Warning
from dac_ros.liveness import LivenessConfig, PeerGone
from dac_ros.node_runner import KeyedThrottle, run_node
from dac_ros.ros_params import ParameterError, dataclass_from_params, dataclass_params, declare_all
from dac_ros.settings import problems
from dac_ros.tasks import train_seed
from dac_ros.transitions import EpisodeAssembler, StepCheck, TransitionRules

#: The agent's settings (``dac_ros.core.config.AgentConfig``) as ``agent.<field>``, ``agent.td3.<field>`` and
#: ``agent.discriminator.<field>``, with subsampling 1 (the paper's Kuka setting); the reward form, absorbing
#: states and the discriminator's kind come from ``algo``.
AGENT_DEFAULTS = AgentConfig(subsampling=1)
LOOP_DEFAULTS = LoopConfig()
PARAMS = (dataclass_params("", LearnerSettings()) + dataclass_params("", LOOP_DEFAULTS, skip=("train_seed",))
          + dataclass_params("", LivenessConfig()) + dataclass_params("", TransitionRules())
          + dataclass_params("agent", AGENT_DEFAULTS, skip=("reward", "absorbing", "discriminator.kind")))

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

        from dac_kuka_sim.layout import observation_layout

        self._twist, self._reset_type, self._status_type = TwistStamped, ResetEpisode, TrainingStatus
        values = declare_all(self, PARAMS)
        self.s: LearnerSettings = dataclass_from_params(LearnerSettings(), "", values)
        self.loop = dataclass_from_params(LOOP_DEFAULTS, "", values)
        self.loop.train_seed = train_seed(self.s.seed)
        self.liveness = dataclass_from_params(LivenessConfig(), "", values)
        self.agent_config = variant(self.s.algo, dataclass_from_params(AGENT_DEFAULTS, "agent", values))
        bad = problems(self.agent_config, "agent.")
        if bad:
            raise ParameterError(f"parameter {bad[0]}")
        self.obs_dim, self.act_dim = observation_layout(self.s.task).dim, 3
        rules = dataclass_from_params(TransitionRules(), "", values)
        self.check = StepCheck.for_task(self.s.task, self.obs_dim, self.act_dim, rules.frame_id)
        self.sims = [ns.rstrip("/") for ns in self.s.sim_namespaces]
        self.pubs, self.reset_clients = {}, {}
        for ns in self.sims:
            self.pubs[ns] = self.create_publisher(TwistStamped, f"{ns}/delta_twist_cmds", RELIABLE)
            self.reset_clients[ns] = self.create_client(ResetEpisode, f"{ns}/reset_episode")
            self.create_subscription(Transition, f"{ns}/transition",
                                     lambda msg, ns=ns: self.on_transition(ns, msg), TRANSITIONS)
        self.create_subscription(Transition, "demonstrations", self.on_demonstration, TRANSITIONS)
        self.status_pub = self.create_publisher(TrainingStatus, "training_status", LATCHED)
        self.paused = False
        self.log = KeyedThrottle(self.get_logger(), WARN_EVERY_S)
        self.create_service(SetBool, "~/pause", self.srv_pause)
        self.live = EpisodeAssembler(self.check)
        self.waiting_demos: list = []       # live demonstrations held until live_demos have arrived
        self.last_stats: dict[str, float] = {}
        self.last_obs_time = {ns: time.monotonic() for ns in self.sims}
        self.started = False
        self.pending_resets: dict[str, object] = {}   # sim -> future
        self.agent, self.run, self.learner = self._build()
        self.create_timer(0.001, self.on_tick)
        self.create_timer(0.5, self.publish_status)

    # ------------------------------------------------------------------ set-up

    def _build(self):
        import torch

        from dac_ros.core.agent import DACAgent
        from dac_ros.run_dir import Run, load_checkpoint, next_checkpoint_step

        torch.set_num_threads(1)
        run = Run(Path(self.s.run_dir).expanduser())
        if self.s.mode == "deploy":
            path = Path(self.s.checkpoint) if self.s.checkpoint else (run.best if run.best.exists() else run.latest)
            agent = DACAgent.from_state_dict(load_checkpoint(path))
            self.get_logger().info(f"deploying {path} on {self.sims}")
            return agent, None, None
        settings = {"node": "dac_learner", "parameters": self.s.__dict__, "loop": self.loop.__dict__,
                    "agent": self.agent_config.to_dict()}
        if run.latest.exists():
            run, checkpoint = Run.open(run.path, resume=True)
            agent = DACAgent.from_state_dict(checkpoint)
            agent.end_episode()  # the episode in progress at the checkpoint is not continued
            self.get_logger().info(f"resuming {run.latest} at {agent.env_steps} env steps (agent settings from it)")
        else:
            demos = self._demonstrations()
            agent = DACAgent(self.obs_dim, self.act_dim, self.agent_config, demos, seed=self.s.seed)
            run, _ = Run.open(run.path, resume=False)
            if demos:
                self.get_logger().info(f"{len(demos)} demonstrations, {sum(len(d) for d in demos)} steps")
        run.write_settings(settings)
        learner = OnlineLearner(agent, self.sims, self.obs_dim, self.act_dim,
                                OnlineConfig(loop=self.loop, max_update_lag=self.s.max_update_lag,
                                             liveness=self.liveness), check=self.check)
        learner.restore_evaluations(run.evaluations())
        self.next_checkpoint = next_checkpoint_step(agent.env_steps, self.s.checkpoint_every)
        return agent, run, learner

    def _demonstrations(self) -> list:
        from dac_ros.tasks import load_demonstrations

        s = self.s
        if s.scripted_demos > 0:  # the same scripted demonstrations as dac_train's
            return load_demonstrations(s.task, "scripted", s.scripted_demos, s.scripted_demo_noise, s.seed)
        paths = [d for d in s.demos if d]
        if s.live_demos > 0:
            if paths:
                raise ParameterError("parameters demos and live_demos: give one source of demonstrations")
            self.get_logger().info(f"waiting for {s.live_demos} demonstrations on "
                                   f"{self.resolve_topic_name('demonstrations')}")
            return []
        if not paths:
            raise ParameterError("train mode needs demonstrations: set demos (bags), scripted_demos or live_demos")
        demos = load_demonstrations(s.task, paths)
        if not demos:
            raise ValueError(f"no successful complete {s.task} episodes in {', '.join(paths)}")
        return demos

    # ------------------------------------------------------------------ the loop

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

    def on_reset(self, sim: str, future) -> None:
        if self.pending_resets.get(sim) is future:
            del self.pending_resets[sim]
        response = future.result()
        if response is None or not response.success:
            self.get_logger().warning(f"{sim or '/'}: reset_episode failed: {getattr(response, 'message', '')}")
        if self.learner is None:
            if response is not None and response.success:
                self.last_obs_time[sim] = time.monotonic()
                self.deploy_step(sim, np.asarray(response.observation, np.float32))
            return
        self.dispatch(self.learner.on_reset(sim, bool(response and response.success),
                                            int(response.episode_id) if response else 0,
                                            np.asarray(response.observation if response else [], np.float32)))

    def on_transition(self, sim: str, msg) -> None:
        try:
            if self.learner is None:
                _, _, next_obs = self.check(msg.header.frame_id, msg.observation, msg.action, msg.next_observation,
                                            float(msg.reward))
                self.last_obs_time[sim] = time.monotonic()
                self.deploy_step(sim, next_obs)
                return
            self.dispatch(self.learner.on_transition(
                sim, int(msg.episode_id), int(msg.step), msg.observation, msg.action, msg.next_observation,
                bool(msg.terminated), bool(msg.truncated), float(msg.reward), frame=msg.header.frame_id,
                publishers=self.count_publishers(f"{sim}/transition")))
        except Rejected as error:
            self.log("warning", f"reject-{error.reason}", f"rejected a transition: {error}")

    def on_tick(self) -> None:
        if not self.started:
            self._maybe_start()
            return
        if self.learner is None:
            self._deploy_watchdog()
            return
        try:
            self.dispatch(self.learner.tick(time.monotonic()))
        except PeerGone as gone:
            self.save()
            self.get_logger().error(f"{gone}; checkpoint saved, stopping")
            raise SystemExit(1) from None
        stats = self.learner.run_updates(self.s.updates_per_tick)
        if stats:
            self.last_stats = stats
        self.dispatch(self.learner.poll())
        for row in self.learner.new_evaluations:
            self.run.record_evaluation(self.agent, row)
            self.get_logger().info(f"evaluation at {row['env_steps']} env steps: success {row['success_rate']:.2f}, "
                                   f"return {row['mean_return']:.2f}")
        self.learner.new_evaluations.clear()
        if self.agent.env_steps >= self.next_checkpoint:
            self.save()
        if self.learner.finished:
            self.save()
            self.get_logger().info(f"done: {self.agent.env_steps} env steps; run directory {self.run.path}")
            self.publish_status()  # the final numbers reach every subscriber before the node goes
            self.status_pub.wait_for_all_acked(Duration(seconds=FINAL_STATUS_ACK_TIMEOUT_S))
            raise SystemExit(0)

    def _maybe_start(self) -> None:
        if not all(c.service_is_ready() for c in self.reset_clients.values()):
            return
        if self.learner is None:
            self.started = True
            for sim in self.sims:  # a first observation for each simulator
                self.last_obs_time[sim] = time.monotonic()
                self.request_reset(sim, self._reset_type.Request(task=self.s.task, target=-1, seed=-1))
            return
        if self.agent.expert is None and self.agent.config.imitation:
            return  # live demonstrations still to come
        self.started = True
        self.learner.tick(time.monotonic())
        self.dispatch(self.learner.start())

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

    # ------------------------------------------------------------------ deploy, demonstrations, status

    def _deploy_watchdog(self) -> None:
        now = time.monotonic()
        for sim in self.sims:
            if now - self.last_obs_time[sim] > self.s.command_timeout:
                self.send(sim, np.zeros(self.act_dim))
                self.last_obs_time[sim] = now  # one zero per timeout period

    def deploy_step(self, sim: str, obs: np.ndarray) -> None:
        if self.paused or obs.shape != (self.obs_dim,) or not np.all(np.isfinite(obs)):
            if not self.paused:
                self.log("warning", "bad-observation", "bad observation: holding still")
            self.send(sim, np.zeros(self.act_dim))
            return
        self.send(sim, self.agent.act(obs, explore=False))

    def srv_pause(self, request, response):
        self.paused = bool(request.data)
        if self.paused:
            for sim in self.sims:
                self.send(sim, np.zeros(self.act_dim))
        response.success, response.message = True, "paused" if self.paused else "running"
        return response

    def on_demonstration(self, msg) -> None:
        if self.learner is None:
            return
        try:
            episode = self.live.add(int(msg.episode_id), int(msg.step), msg.observation, msg.action,
                                    msg.next_observation, bool(msg.terminated), bool(msg.truncated),
                                    float(msg.reward), frame=msg.header.frame_id)
        except Rejected as error:
            self.log("warning", f"reject-demo-{error.reason}", f"rejected a demonstration step: {error}")
            return
        if episode is None:
            return
        if self.agent.expert is None:  # waiting for live_demos: add them all at once, as loading files does
            self.waiting_demos.append(episode)
            self.get_logger().info(f"live demonstration {len(self.waiting_demos)}/{self.s.live_demos}: "
                                   f"{len(episode)} steps")
            if len(self.waiting_demos) >= self.s.live_demos:
                self.agent.add_expert_episodes(self.waiting_demos)
                self.waiting_demos = []
            return
        self.agent.add_expert_episodes([episode])
        self.get_logger().info(f"added a live demonstration of {len(episode)} steps")

    def publish_status(self) -> None:
        from dac_msgs.msg import NamedScalar

        msg = self._status_type()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.env_steps = int(self.agent.env_steps)
        msg.gradient_updates = int(self.agent.td3_steps)
        evaluations = self.learner.evaluations if self.learner is not None else []
        msg.eval_success_rate = float(evaluations[-1]["success_rate"]) if evaluations else math.nan
        msg.eval_env_steps = int(evaluations[-1]["env_steps"]) if evaluations else 0
        counts = {f"rejected_{k}": v for k, v in (self.learner.rejected if self.learner else {}).items()}
        counts.update({f"aborted_{k}": v for k, v in (self.learner.aborted if self.learner else {}).items()})
        counts.update({f"rejected_demo_{k}": v for k, v in self.live.rejected.items()})
        values = {**self.last_stats, **counts}
        msg.statistics = [NamedScalar(name=k, value=float(v)) for k, v in sorted(values.items())
                          if isinstance(v, (int, float))]
        self.status_pub.publish(msg)


def main(args: list[str] | None = None) -> None:
    run_node(DacLearner, args, on_stop=DacLearner.on_stop, program="dac_learner", events_executor=True)


if __name__ == "__main__":
    main()
