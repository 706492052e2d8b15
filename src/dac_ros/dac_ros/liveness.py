"""The liveness rule every exchange with a peer follows, as settings shared by the nodes.

Whatever waits for a peer (a transition after a command, a reset answer, a pose stream)
has a timeout, a warning that names what it waits for and from whom, and a recovery:
the command is sent again, the reset asked again; an episode that cannot be continued
(a lost step, a simulator that restarted: the awaited step never comes) is ended as *aborted*, never merged with
another and never saved as complete. A peer silent for ``peer_timeout`` is gone for
good: the node says so and exits 1 (after saving what it has).
"""
from __future__ import annotations

from dataclasses import dataclass

from dac_ros.settings import documented, non_negative, positive


@dataclass
class LivenessConfig:
    """Timeouts and retries of every wait for a simulator."""

    reply_timeout: float = documented(5.0, "Seconds to wait for a reset_episode answer before asking again.", positive)
    step_timeout: float = documented(1.0, "Seconds without the awaited transition before acting on it (the learner "
                                     "sends its command again; the recorder warns, then aborts the episode after "
                                     "step_retries more such periods).", positive)
    step_retries: int = documented(3, "Times the step_timeout may pass for one step before the episode is aborted "
                                   "and the simulator reset.", non_negative)
    peer_timeout: float = documented(60.0, "Seconds without any transition or reset answer from a simulator after "
                                     "which it counts as gone for good: the node saves its work, says so and exits "
                                     "1. 0 = wait forever.", non_negative)


class PeerGone(RuntimeError):
    """A peer was silent for longer than ``peer_timeout``; the message names it."""


@dataclass
class Awaited:
    """A request awaiting its answer: since when (``None``: from the next check on) and how many times
    its timeout has passed already (each time the request goes out again and the wait starts over)."""

    since: float | None = None
    timeouts: int = 0

    def postpone(self, seconds: float) -> None:
        """Do not count the last ``seconds``: the waiting side was not listening (see :func:`busy_gap`)."""
        if self.since is not None:
            self.since += seconds

    def overdue(self, now: float, timeout: float) -> float | None:
        """The seconds waited once more than ``timeout`` has passed (the wait then starts over, one more
        timeout counted), else None."""
        if self.since is None:
            self.since = now
            return None
        waited = now - self.since
        if waited <= timeout:
            return None
        self.since, self.timeouts = now, self.timeouts + 1
        return waited


def busy_gap(previous_check: float | None, now: float, config: LivenessConfig) -> float:
    """The time between two liveness checks that the checking node spent busy, not listening (0 if none).

    A node checks its waits many times a second. A longer gap than half the shortest timeout means it
    was doing something else (writing a checkpoint, paused by the machine): answers that arrived
    meanwhile are still queued behind the check, so the gap must not count as the peer's silence.
    """
    if previous_check is None:
        return 0.0
    gap = now - previous_check
    return gap if gap > min(config.step_timeout, config.reply_timeout) / 2 else 0.0
