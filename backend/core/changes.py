"""Which changes of a message kept with its history are stored: :class:`ChangeGate`.

Plans (``plan/global``, ``plan/local``) and a ROS 2 robot's frames come many times a second, mostly
unchanged. A recording replays each change at its time, so each one that differs from the last one
stored is stored, at most ``rate_hz`` times a second per robot and topic. A change that comes sooner is
not lost for good: the next message after the interval is compared with the last one *stored*, so it is
stored then if it still differs (and the storage's newest message, kept for every message, closes the
gap at the end of a recording: :mod:`backend.core.recording`).
"""

from __future__ import annotations

from protocol.messages import Path

#: (robot, topic) pairs remembered; past it the memory starts over (each first message is stored again)
MAX_KEYS = 100_000


def path_identity(m: Path) -> tuple:
    """What makes two plans the same plan: their frame and poses (not their stamps or pose times)."""
    return (m.frame_id, tuple((p.x, p.y, p.theta) for p in m.poses))


class ChangeGate:
    """Decides, per robot and topic, whether a message is a change to store.

    Parameters
    ----------
    rate_hz : float
        Most changes stored per robot and topic [1/s] (> 0).
    """

    def __init__(self, rate_hz: float):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0 (changes stored per second), got {rate_hz}")
        self.min_interval_s = 1.0 / rate_hz
        self._last: dict[tuple[str, str], tuple[float, object]] = {}
        self.stored = 0
        self.unchanged = 0
        self.deferred = 0

    def offer(self, robot_id: str, topic: str, identity: object, now_s: float) -> bool:
        """True if the message of ``identity`` received at ``now_s`` [s] is to be stored (and note it
        as the last one stored); False if it equals the last one stored, or came too soon after it."""
        key = (robot_id, topic)
        prev = self._last.get(key)
        if prev is not None:
            if prev[1] == identity:
                self.unchanged += 1
                return False
            if now_s - prev[0] < self.min_interval_s:
                self.deferred += 1
                return False
        if prev is None and len(self._last) >= MAX_KEYS:
            self._last.clear()
        self._last[key] = (now_s, identity)
        self.stored += 1
        return True
