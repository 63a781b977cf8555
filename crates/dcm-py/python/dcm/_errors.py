"""The exceptions of dcm: one per status of the planner protocol, each carrying the status, the
message (which names the field and the problem for a bad argument) and, where there is one, the
plan so far (``.plan``)."""

from __future__ import annotations

from typing import Any, Optional

__all__ = [
    "DcmError",
    "InvalidArgument",
    "Infeasible",
    "DeadlineExceeded",
    "Cancelled",
    "Unavailable",
    "Internal",
]


class DcmError(Exception):
    """Base of dcm's exceptions. ``status`` is the protocol's status name."""

    status: str = "INTERNAL"

    def __init__(self, message: str, plan: Optional[Any] = None) -> None:
        super().__init__(message)
        #: What happened, or what was wrong and where.
        self.message: str = message
        #: The plan so far (a partial or unconverged ``dcm.Plan``), if any.
        self.plan = plan

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.message!r})"


class InvalidArgument(DcmError, ValueError):
    """A request, task or option that is not valid; the message names the field."""

    status = "INVALID_ARGUMENT"


class Infeasible(DcmError):
    """No structure reaches the goal, the plan ends away from it, or the solver did not converge."""

    status = "INFEASIBLE"


class DeadlineExceeded(DcmError, TimeoutError):
    """The work did not finish within its deadline."""

    status = "DEADLINE_EXCEEDED"


class Cancelled(DcmError):
    """The work was cancelled (or preempted by a replan)."""

    status = "CANCELLED"


class Unavailable(DcmError, ConnectionError):
    """No daemon serves the service, it went away, or it cannot take the work now."""

    status = "UNAVAILABLE"


class Internal(DcmError):
    """A failure of dcm itself."""

    status = "INTERNAL"
