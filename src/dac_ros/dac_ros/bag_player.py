"""The ROS side of ``dac_bag play``: one publisher per replayed topic, ``~/pause``, ``~/step``, ``/clock``.

What is published, in which order and when is :mod:`dac_ros.bag_play`'s. The
recorded bytes go out as they are (``Publisher.publish(bytes)``: rclpy publishes
serialized CDR as is), through publishers made with the installed message
classes; the first message of each topic is decoded once to check that the
recorded type matches the installed one.
"""
from __future__ import annotations

import importlib
import signal

from dac_kuka_sim.teardown import close_ros
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

from dac_ros.bag_play import (ACK_TIMEOUT_S, CLOCK_TOPIC, Item, Plan, PlayError, PlayOptions, ProgressPrinter, QosSpec,
                              Replay, wait_for_subscribers)

NODE_NAME = "dac_bag_play"
CLOCK_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.BEST_EFFORT)  # rclcpp's ClockQoS


def message_class(msgtype: str):
    """The installed Python class of ``pkg/msg/Name``; PlayError when it is not installed here."""
    parts = msgtype.split("/")
    try:
        if len(parts) != 3:
            raise ValueError(msgtype)
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError, ValueError):
        raise PlayError(f"type {msgtype} is not installed here; install its package or leave its topic out "
                        "with --topics") from None


def qos_profile(spec: QosSpec) -> QoSProfile:
    history = QoSHistoryPolicy.KEEP_ALL if spec.depth == 0 else QoSHistoryPolicy.KEEP_LAST
    return QoSProfile(history=history, depth=max(spec.depth, 1),
                      reliability=QoSReliabilityPolicy.RELIABLE if spec.reliable else QoSReliabilityPolicy.BEST_EFFORT,
                      durability=(QoSDurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                                  else QoSDurabilityPolicy.VOLATILE))


class BagPlayer(Node):
    def __init__(self, plan: Plan, clock: bool, context) -> None:
        super().__init__(NODE_NAME, context=context)
        from std_srvs.srv import SetBool, Trigger

        self.classes, self.pubs, self.checked = {}, {}, set()
        for output in plan.publishers():
            self.classes[output.name] = message_class(output.msgtype)
            self.pubs[output.name] = self.create_publisher(self.classes[output.name], output.name,
                                                           qos_profile(output.qos))
        self.clock_pub = None
        if clock:
            from rosgraph_msgs.msg import Clock

            self._clock_type = Clock
            self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self.replay: Replay | None = None
        self.create_service(SetBool, "~/pause", self.srv_pause)
        self.create_service(Trigger, "~/step", self.srv_step)

    def publish(self, item: Item) -> None:
        name = item.output.name
        if name not in self.checked:
            from rclpy.serialization import deserialize_message

            try:
                deserialize_message(item.data, self.classes[name])
            except Exception:  # noqa: BLE001 - rmw raises its own error types
                raise PlayError(f"the recorded {', '.join(item.output.recorded)} messages do not decode as the "
                                f"installed {item.output.msgtype} (recorded with another definition?)") from None
            self.checked.add(name)
        self.pubs[name].publish(item.data)

    def subscribers(self, topic: str) -> int:
        """Subscriptions matched to our publisher of ``topic`` (a published topic or /clock)."""
        pub = self.clock_pub if topic == CLOCK_TOPIC and self.clock_pub is not None else self.pubs[topic]
        return pub.get_subscription_count()

    def publish_clock(self, stamp_ns: int) -> None:
        msg = self._clock_type()
        msg.clock.sec, msg.clock.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self.clock_pub.publish(msg)

    def srv_pause(self, request, response):
        if self.replay is None:
            response.success, response.message = False, "not playing yet"
        else:
            response.success, response.message = True, self.replay.set_paused(bool(request.data))
        return response

    def srv_step(self, request, response):
        if self.replay is None:
            response.success, response.message = False, "not playing yet"
        else:
            response.success, response.message = self.replay.step()
        return response

    def unacknowledged(self, timeout_s: float) -> list[str]:
        """Reliable topics whose subscribers did not confirm every message within ``timeout_s`` (each)."""
        return [name for name, pub in self.pubs.items()
                if pub.get_subscription_count() and not pub.wait_for_all_acked(Duration(seconds=timeout_s))]


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def play(plan: Plan, options: PlayOptions) -> int:
    """Publish the plan; Ctrl-C or SIGTERM ends it early. Prints progress and a summary; returns 0."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    printer = ProgressPrinter()
    context = Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    node = executor = None
    try:
        node = BagPlayer(plan, options.clock_hz > 0, context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)

        def wait(seconds: float) -> None:
            executor.spin_once(timeout_sec=seconds)

        kept = "" if plan.kept_episodes is None else f", {plan.kept_episodes} episodes kept by the filters"
        printer.line(f"playing {len(plan.bags)} bags ({plan.length_s:.2f} s recorded{kept}) at rate "
                     f"{options.rate:g} on {', '.join(o.name for o in plan.publishers())}"
                     + (" (paused: ~/pause false or ~/step)" if options.start_paused else ""))
        if options.waits:
            try:
                wait_for_subscribers(options.waits, node.subscribers, wait, options.wait_timeout_s, printer.line)
            except KeyboardInterrupt:
                printer.line("interrupted while waiting for subscribers; nothing published")
                return 0
        node.replay = Replay(plan, options, node.publish, wait,
                             clock=node.publish_clock if node.clock_pub is not None else None, progress=printer)
        summary = node.replay.run()
        try:
            late = node.unacknowledged(ACK_TIMEOUT_S)
        except KeyboardInterrupt:
            late = []
        for line in summary.lines():
            printer.line(line)
        if late:
            printer.line(f"warning: not every subscriber of {', '.join(late)} confirmed the last messages "
                         f"within {ACK_TIMEOUT_S:g} s")
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        if executor is not None:
            executor.shutdown()
        close_ros(node, context)
