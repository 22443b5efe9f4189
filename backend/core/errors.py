"""Service errors turned into HTTP answers at the edge (see :func:`backend.app.create_app`)."""

from __future__ import annotations


class ServiceError(Exception):
    """Base: ``status`` is the HTTP code, ``str(exc)`` the message shown to the client."""

    status = 500

    def __init__(self, message: str, **extra):
        super().__init__(message)
        self.extra = extra


class NotFound(ServiceError):
    status = 404


class RobotRefused(ServiceError):
    """The robot answered a command with ``accepted: false`` (HTTP 409, its reason in the body)."""

    status = 409


class SourceConflict(ServiceError):
    """Telemetry for a robot that is online over another transport (HTTP 409): two streams would mix."""

    status = 409


class RobotTimeout(ServiceError):
    """No answer from the robot within the command timeout (HTTP 504)."""

    status = 504


class RobotBadReply(ServiceError):
    """The robot answered with something that is not a CommandReply (HTTP 502)."""

    status = 502


class ZenohUnavailable(ServiceError):
    """The zenoh bridge is disabled or failed to start (HTTP 503)."""

    status = 503


class RateLimited(ServiceError):
    """Ingest rate exceeded (HTTP 429 with ``Retry-After``); ``limit`` is ``"robot"`` or ``"token"``."""

    status = 429

    def __init__(self, message: str, retry_after_s: float, limit: str = "robot"):
        super().__init__(message, retry_after_s=retry_after_s, limit=limit)
        self.retry_after_s = retry_after_s
        self.limit = limit


class BatchTooLarge(ServiceError):
    """A batch holds more samples than the rate limit's burst, so no wait can ever admit it (HTTP 413)."""

    status = 413

    def __init__(self, message: str, burst: int, limit: str = "robot"):
        super().__init__(message, burst=burst, limit=limit)
        self.burst = burst
        self.limit = limit


class TooManyRobots(ServiceError):
    """The ingest token has created as many robot ids as it may (HTTP 409, ``limit: "robots"``)."""

    status = 409

    def __init__(self, message: str, max_robots: int):
        super().__init__(message, limit="robots", max_robots=max_robots)


class StorageUnavailable(ServiceError):
    """The database cannot do what was asked (HTTP 503 with ``Retry-After``): its disk is full, or the part
    of the file a read needs is corrupt. ``problem`` is ``"full"``, ``"corrupt"`` or ``"io"``."""

    status = 503

    def __init__(self, message: str, problem: str, retry_after_s: float = 30.0):
        super().__init__(message, storage=problem, retry_after_s=retry_after_s)
        self.problem = problem
        self.retry_after_s = retry_after_s
