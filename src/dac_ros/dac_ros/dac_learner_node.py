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
                              ``ros2 bag play`` of a recorded bag) added to the expert buffer
    ``training_status``       dac_msgs/TrainingStatus out (2 Hz and once more at the end; latched:
                              a subscriber that joins late gets the latest at once)
    ``~/pause``               std_srvs/SetBool (deploy: true = hold still)

mode ``train``: the logic of dac_ros.learner.OnlineLearner (the in-process
trainer's schedule, seeds and evaluation, over N simulators in lockstep mode),
gradient updates run between callbacks in chunks of ``updates_per_tick`` (in
the paper's order whatever the chunks: with ``max_update_lag`` 0 the node learns
exactly what the in-process trainer learns); the agent's settings are the
``agent.*`` parameters; the run directory is the in-process trainer's
(config.json, metrics.jsonl, checkpoints/latest.pt written atomically,
checkpoints/best.pt at the best evaluation, curve.png) and a restart with the
same ``run_dir`` resumes from its latest checkpoint. The node exits 0 at the
step budget.
mode ``deploy``: loads ``checkpoint`` (default: best.pt, else latest.pt) and drives the simulators with the
deterministic policy; zero displacement when paused or when no fresh
observation arrived within ``command_timeout``.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
from rclpy.node import Node
from rclpy.duration import Duration
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from dac_ros.learner import Command, OnlineConfig, OnlineLearner, RejectedTransition, Reset
from dac_ros.node_runner import run_node
from dac_ros.core.config import AgentConfig
from dac_ros.ros_params import Param, dataclass_from_params, dataclass_params, declare_all

PARAMS = [
    Param("mode", "train", "train: learn online from demonstrations; deploy: run a checkpoint's policy."),
    Param("task", "KukaReach-v0", "Task name (KukaReach-v0 or KukaPushNext-v0); fixes the observation size."),
    Param("demos", [""], "Demonstration bags: bag directories, session directories or globs (train)."),
    Param("scripted_demos", 0, "Use this many scripted-expert demonstrations instead of bags (train)."),
    Param("scripted_demo_noise", 0.1, "Std of the scripted expert's action noise (noisy demonstrations)."),
    Param("algo", "dac", "Algorithm variant (dac, gail, logd, ... as dac_train --algo; not bc)."),
    Param("seed", 0, "Seed of the agent and of the training episodes."),
    Param("total_steps", 5000, "Environment-step budget (train); the node exits when it is reached."),
    Param("eval_every", 1000, "Environment steps between evaluations."),
    Param("dense_eval_every", 250, "Environment steps between evaluations before dense_eval_until."),
    Param("dense_eval_until", 5000, "Evaluate every dense_eval_every steps until this step."),
    Param("eval_episodes", 50, "Evaluation episodes (no exploration noise, marked evaluation)."),
    Param("run_dir", "runs/dac_learner", "Run directory (config, metrics, checkpoints, curve); resumed if present."),
    Param("checkpoint_every", 1000, "Environment steps between checkpoints."),
    Param("checkpoint", "", "Deploy: checkpoint to load (default: <run_dir>/checkpoints/best.pt, the best "
                            "evaluation's, else latest.pt)."),
    Param("sim_namespaces", [""], "Namespaces of the simulators to drive (one replay buffer for all)."),
    Param("max_step", 0.03, "The simulators' max_step (m per unit action); must match them."),
    Param("control_hz", 10.0, "The simulators' control rate (Hz); must match them."),
    Param("max_update_lag", 100, "Simulators wait while more updates than this are owed."),
    Param("updates_per_tick", 4, "Gradient updates run per executor pass between callbacks."),
    Param("command_timeout", 0.5, "Deploy: zero displacement when no observation arrived for this long (s)."),
]

#: The agent's settings (``dac_ros.core.config.AgentConfig``) as ``agent.<field>``,
#: ``agent.td3.<field>`` and ``agent.discriminator.<field>``, with subsampling 1 (the
#: paper's Kuka setting); the reward form, absorbing states and the discriminator's kind
#: come from ``algo``.
AGENT_DEFAULTS = AgentConfig(subsampling=1)
PARAMS += dataclass_params("agent", AGENT_DEFAULTS, skip=("reward", "absorbing", "discriminator.kind"))

RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
#: The status is state, not a stream: the latest one is kept for subscribers that join later.
LATCHED = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
FINAL_STATUS_ACK_TIMEOUT_S = 2.0
RESET_TIMEOUT_S = 5.0
TRANSITIONS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)


class DacLearner(Node):
    def __init__(self) -> None:
        super().__init__("dac_learner")
        from dac_msgs.msg import TrainingStatus, Transition
        from dac_msgs.srv import ResetEpisode
        from geometry_msgs.msg import TwistStamped
        from std_srvs.srv import SetBool

        from dac_kuka_sim.layout import observation_layout

        self._twist, self._reset_type, self._status_type = TwistStamped, ResetEpisode, TrainingStatus
        p = self.p = declare_all(self, PARAMS)
        if p["mode"] not in ("train", "deploy"):
            raise ValueError(f"parameter mode must be train or deploy, not {p['mode']!r}")
        self.obs_dim, self.act_dim = observation_layout(p["task"]).dim, 3
        self.run_path = Path(p["run_dir"]).expanduser()
        self.sims = [ns.rstrip("/") for ns in p["sim_namespaces"]]
        self.pubs, self.reset_clients = {}, {}
        for ns in self.sims:
            self.pubs[ns] = self.create_publisher(TwistStamped, f"{ns}/delta_twist_cmds", RELIABLE)
            self.reset_clients[ns] = self.create_client(ResetEpisode, f"{ns}/reset_episode")
            self.create_subscription(Transition, f"{ns}/transition",
                                     lambda msg, ns=ns: self.on_transition(ns, msg), TRANSITIONS)
        self.create_subscription(Transition, "demonstrations", self.on_demonstration, TRANSITIONS)
        self.status_pub = self.create_publisher(TrainingStatus, "training_status", LATCHED)
        self.paused = False
        self.create_service(SetBool, "~/pause", self.srv_pause)
        self.live_demos: dict[int, list] = {}
        self.last_stats: dict[str, float] = {}
        self.last_obs_time = {ns: time.monotonic() for ns in self.sims}
        self.started = False
        self.pending_resets: dict[str, tuple] = {}   # sim -> (future, request, time sent)
        self.agent, self.run, self.learner = self._build()
        self.create_timer(0.001, self.on_tick)
        self.create_timer(0.5, self.publish_status)

    # ------------------------------------------------------------------ set-up

    def _build(self):
        import torch

        from dac_ros.core.agent import DACAgent
        from dac_ros.core.config import variant
        from dac_ros.core.training import LoopConfig
        from dac_ros.run_dir import Run

        p = self.p
        torch.set_num_threads(1)
        latest = self.run_path / "checkpoints" / "latest.pt"
        if p["mode"] == "deploy":
            best = self.run_path / "checkpoints" / "best.pt"
            path = Path(p["checkpoint"] or (best if best.exists() else latest))
            agent = DACAgent.from_state_dict(torch.load(path, weights_only=True))
            self.get_logger().info(f"deploying {path} on {self.sims}")
            return agent, None, None
        run = Run(self.run_path)
        if latest.exists():
            agent = DACAgent.from_state_dict(torch.load(latest, weights_only=True))
            agent.end_episode()  # the episode in progress at the checkpoint is not continued
            self.get_logger().info(f"resuming {latest} at {agent.env_steps} env steps (agent settings from it)")
        else:
            demos = self._demonstrations()
            config = variant(p["algo"], dataclass_from_params(AGENT_DEFAULTS, "agent", p))
            agent = DACAgent(self.obs_dim, self.act_dim, config, demos, seed=p["seed"])
            lengths = [len(d) for d in demos]
            self.get_logger().info(f"{len(demos)} demonstrations, {sum(lengths)} steps")
        loop = LoopConfig(total_steps=p["total_steps"], eval_every=p["eval_every"],
                          dense_eval_every=p["dense_eval_every"], dense_eval_until=p["dense_eval_until"],
                          eval_episodes=p["eval_episodes"], train_seed=p["seed"] * 100_003)
        settings = {"node": "dac_learner", "parameters": p, "loop": loop.__dict__, "agent": agent.config.to_dict()}
        (run.path / "config.json").write_text(json.dumps(settings, indent=2, sort_keys=True, default=str) + "\n")
        learner = OnlineLearner(agent, self.sims, self.obs_dim, self.act_dim,
                                OnlineConfig(loop=loop, max_update_lag=p["max_update_lag"]))
        self.next_checkpoint = (agent.env_steps // p["checkpoint_every"] + 1) * p["checkpoint_every"]
        return agent, run, learner

    def _demonstrations(self) -> list:
        p = self.p
        if p["scripted_demos"] > 0:  # the same scripted demonstrations as dac_train's
            from dac_ros.train_cli import load_demonstrations as scripted_or_file

            return scripted_or_file(p["task"], "scripted", p["scripted_demos"], p["scripted_demo_noise"], p["seed"], {})
        paths = [d for d in p["demos"] if d]
        if not paths:
            raise ValueError("train mode needs demonstrations: set demos (bags) or scripted_demos")
        from dac_ros.bags import load_demonstrations

        return load_demonstrations(paths, p["task"])

    # ------------------------------------------------------------------ the loop

    def dispatch(self, outputs) -> None:
        for out in outputs:
            if isinstance(out, Command):
                self.send(out.sim, out.action)
            elif isinstance(out, Reset):
                self.request_reset(out.sim, self._reset_type.Request(task=self.p["task"], target=-1, seed=out.seed,
                                                                     evaluation=out.evaluation))

    def request_reset(self, sim: str, request) -> None:
        future = self.reset_clients[sim].call_async(request)
        self.pending_resets[sim] = (future, request, time.monotonic())
        future.add_done_callback(lambda done, sim=sim: self.on_reset(sim, done))

    def retry_lost_resets(self) -> None:
        """A reset response lost (e.g. to a discovery race) must not stall a simulator: ask again."""
        now = time.monotonic()
        for sim, (future, request, sent_at) in list(self.pending_resets.items()):
            if not future.done() and now - sent_at > RESET_TIMEOUT_S:
                self.get_logger().warning(f"{sim or '/'}: no answer from reset_episode; retrying")
                self.reset_clients[sim].remove_pending_request(future)
                self.request_reset(sim, request)

    def send(self, sim: str, action: np.ndarray) -> None:
        msg = self._twist()
        msg.header.stamp = self.get_clock().now().to_msg()
        scale = self.p["max_step"] * self.p["control_hz"]  # action -> m/s over one control period
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(a) * scale for a in action)
        self.pubs[sim].publish(msg)

    def on_reset(self, sim: str, future) -> None:
        self.pending_resets.pop(sim, None)
        response = future.result()
        if response is None or not response.success:
            self.get_logger().warning(f"{sim or '/'}: reset_episode failed: {getattr(response, 'message', '')}")
        if self.learner is None:
            if response is not None and response.success:
                self.last_obs_time[sim] = time.monotonic()
                self.deploy_step(sim, np.asarray(response.observation, np.float32))
            return
        try:
            self.dispatch(self.learner.on_reset(sim, bool(response and response.success),
                                                int(response.episode_id) if response else 0,
                                                np.asarray(response.observation if response else [], np.float32)))
        except RejectedTransition as error:
            self.get_logger().error(f"{sim or '/'}: {error}")

    def on_transition(self, sim: str, msg) -> None:
        if self.learner is None:
            self.last_obs_time[sim] = time.monotonic()
            self.deploy_step(sim, np.asarray(msg.next_observation, np.float32))
            return
        try:
            self.dispatch(self.learner.on_transition(
                sim, int(msg.episode_id), int(msg.step), msg.observation, msg.action, msg.next_observation,
                bool(msg.terminated), bool(msg.truncated), float(msg.reward)))
        except RejectedTransition as error:
            self.get_logger().warning(f"rejected a transition: {error}", throttle_duration_sec=2.0)

    def on_tick(self) -> None:
        if not self.started:
            if all(c.service_is_ready() for c in self.reset_clients.values()):
                self.started = True
                if self.learner is not None:
                    self.dispatch(self.learner.start())
                else:
                    for sim in self.sims:  # a first observation for each simulator
                        self.last_obs_time[sim] = time.monotonic()
                        self.request_reset(sim, self._reset_type.Request(task=self.p["task"], target=-1, seed=-1))
            return
        self.retry_lost_resets()
        if self.learner is None:
            now = time.monotonic()
            for sim in self.sims:
                if now - self.last_obs_time[sim] > self.p["command_timeout"]:
                    self.send(sim, np.zeros(self.act_dim))
                    self.last_obs_time[sim] = now  # one zero per timeout period
            return
        stats = self.learner.run_updates(self.p["updates_per_tick"])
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
            self.next_checkpoint += self.p["checkpoint_every"]
        if self.learner.finished:
            self.save()
            self.get_logger().info(f"done: {self.agent.env_steps} env steps; run directory {self.run_path}")
            self.publish_status()  # the final numbers reach every subscriber before the node goes
            self.status_pub.wait_for_all_acked(Duration(seconds=FINAL_STATUS_ACK_TIMEOUT_S))
            raise SystemExit(0)

    def save(self) -> None:
        path = self.run.save(self.agent)
        self.run.log("checkpoint", {"env_steps": self.agent.env_steps, "path": str(path), **self.last_stats})
        self.run.plot(f"{self.p['task']} {self.p['algo']} seed {self.p['seed']} (dac_learner)")

    # ------------------------------------------------------------------ deploy, demonstrations, status

    def deploy_step(self, sim: str, obs: np.ndarray) -> None:
        if self.paused or obs.shape != (self.obs_dim,) or not np.all(np.isfinite(obs)):
            if not self.paused:
                self.get_logger().warning("bad observation: holding still", throttle_duration_sec=2.0)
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
        from dac_ros.core.episodes import Episode

        if self.learner is None:
            return
        obs = np.asarray(msg.observation, np.float32)
        nxt = np.asarray(msg.next_observation, np.float32)
        if obs.shape != (self.obs_dim,) or nxt.shape != (self.obs_dim,) or not (
                np.all(np.isfinite(obs)) and np.all(np.isfinite(nxt))):
            self.get_logger().warning("rejected a demonstration step of the wrong size or with NaN",
                                      throttle_duration_sec=2.0)
            return
        steps = self.live_demos.setdefault(int(msg.episode_id), [])
        if int(msg.step) != len(steps):
            self.get_logger().warning(f"demonstration episode {msg.episode_id}: step {msg.step} out of order; "
                                      "dropping the episode", throttle_duration_sec=2.0)
            self.live_demos.pop(int(msg.episode_id))
            return
        steps.append((obs, np.asarray(msg.action, np.float32), nxt))
        if msg.terminated or msg.truncated:
            self.live_demos.pop(int(msg.episode_id))
            episode = Episode(observations=np.stack([s[0] for s in steps]), actions=np.stack([s[1] for s in steps]),
                              next_observations=np.stack([s[2] for s in steps]), terminated=bool(msg.terminated),
                              truncated=not bool(msg.terminated))
            self.agent.add_expert_episodes([episode])
            self.get_logger().info(f"added a live demonstration of {len(steps)} steps")

    def publish_status(self) -> None:
        msg = self._status_type()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.env_steps = int(self.agent.env_steps)
        msg.gradient_updates = int(self.agent.td3_steps)
        evaluations = self.learner.evaluations if self.learner is not None else []
        msg.eval_success_rate = float(evaluations[-1]["success_rate"]) if evaluations else math.nan
        msg.eval_env_steps = int(evaluations[-1]["env_steps"]) if evaluations else 0
        from dac_msgs.msg import NamedScalar

        msg.statistics = [NamedScalar(name=k, value=float(v)) for k, v in sorted(self.last_stats.items())
                          if isinstance(v, (int, float))]
        self.status_pub.publish(msg)


def main(args: list[str] | None = None) -> None:
    # Nothing learned is lost on Ctrl-C: the latest state goes into the run directory.
    run_node(DacLearner, args, on_interrupt=lambda node: node.learner is not None and node.save())

if __name__ == "__main__":
    main()
