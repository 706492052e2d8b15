"""The QoS a topic was offered with, as rosbag2 stores it per topic."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dac_ros.bags.types import INFINITE_NS


@dataclass(frozen=True)
class TopicQos:
    """The QoS a topic was offered with, as rosbag2 stores it in ``offered_qos_profiles``.

    The default is ROS 2's default profile (reliable, volatile, keep last 10).
    Durations are in nanoseconds; 0 (rmw's "unspecified") is written as infinite,
    as rosbag2 records a publisher that set none.
    """

    reliability: str = "reliable"        # reliable | best_effort
    durability: str = "volatile"         # volatile | transient_local
    history: str = "keep_last"           # keep_last | keep_all
    depth: int = 10
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = "automatic"        # automatic | manual_by_topic
    liveliness_lease_duration_ns: int = INFINITE_NS

    @classmethod
    def from_profile(cls, profile: Any) -> TopicQos:
        """From an ``rclpy.qos.QoSProfile`` (or anything with its attribute names).

        ``system_default`` policies are written as what rmw resolves them to (as
        rosbag2 records a publisher's), i.e. this class's defaults.
        """
        def policy(name: str) -> str:
            value = getattr(profile, name).name.lower()
            return getattr(cls, name) if value == "system_default" else value

        def nanoseconds(duration: Any) -> int:
            value = int(getattr(duration, "nanoseconds", 0) or 0)
            return value if value > 0 else INFINITE_NS

        return cls(reliability=policy("reliability"), durability=policy("durability"), history=policy("history"),
                   depth=int(profile.depth), deadline_ns=nanoseconds(profile.deadline),
                   lifespan_ns=nanoseconds(profile.lifespan), liveliness=policy("liveliness"),
                   liveliness_lease_duration_ns=nanoseconds(profile.liveliness_lease_duration))

    def as_metadata(self) -> dict[str, Any]:
        """One entry of rosbag2 Jazzy's ``offered_qos_profiles`` list (metadata version 9)."""
        def duration(ns: int) -> dict[str, int]:
            return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

        return {"history": self.history, "depth": self.depth, "reliability": self.reliability,
                "durability": self.durability, "deadline": duration(self.deadline_ns),
                "lifespan": duration(self.lifespan_ns), "liveliness": self.liveliness,
                "liveliness_lease_duration": duration(self.liveliness_lease_duration_ns),
                "avoid_ros_namespace_conventions": False}
