"""dcm: planning for dyadic collaborative manipulation.

A robot and a human carry and turn one large object together; dcm plans where and when the
robot changes its grip, what forces it applies and how stiff it is. From Python:

- ``dcm.Scenario.load(path)``, or a task built in code with ``dcm.Task(object=..., agent=...,
  start=..., goal=..., partner=..., workspace=...)`` and the builders (``dcm.Object``,
  ``dcm.Agent``, ``dcm.Pose``, …);
- ``dcm.plan(task)`` (the bilevel planner) and ``dcm.solve(task, structure)`` (a fixed
  structure), in this process;
- ``dcm.Client(service="dcm/planner")`` for a ``dcm serve`` daemon;
- plans as numpy arrays (``plan.time``, ``plan.pose``, ``plan.forces``, …), ``plan.plot()``,
  ``plan.to_json()``, ``dcm.Plan.from_json()``, ``plan.to_mcap(path)``;
- ``dcm.sim.playback(plan)`` and ``dcm.sim.execute(plan)`` (``control="mpc"``, and
  ``estimate=True`` for the loop without an oracle);
- ``dcm.PartnerEstimator(task)``: the partner's intention estimated from what a robot measures.

Errors are ``dcm.InvalidArgument``, ``dcm.Infeasible``, ``dcm.DeadlineExceeded``,
``dcm.Cancelled``, ``dcm.Unavailable`` and ``dcm.Internal`` (all ``dcm.DcmError``), with the
status and message a daemon would send.
"""

from . import _errors, sim
from ._errors import Cancelled, DcmError, DeadlineExceeded, Infeasible, Internal, InvalidArgument, Unavailable
from ._native import (
    DEFAULT_SERVICE,
    PROTOCOL_VERSION,
    Client,
    PartnerEstimator,
    Plan,
    Scenario,
    Segment,
    SegmentStream,
    Task,
    __version__,
    plan,
    solve,
)
from .build import Agent, Corridor, Goal, Object, Partner, Pose, Start, Time, Workspace

__all__ = [
    "__version__",
    "PROTOCOL_VERSION",
    "DEFAULT_SERVICE",
    "Scenario",
    "Task",
    "Plan",
    "Segment",
    "SegmentStream",
    "Client",
    "PartnerEstimator",
    "plan",
    "solve",
    "sim",
    "Pose",
    "Object",
    "Workspace",
    "Agent",
    "Start",
    "Goal",
    "Partner",
    "Time",
    "Corridor",
    *_errors.__all__,
]
