"""Builders for tasks made in code: each is a small dataclass whose ``to_scenario()`` gives the
scenario file's table for it (docs/scenarios.md), so ``dcm.Task(object=..., agent=...,
start=..., goal=...)`` is checked exactly as a scenario file is. Plain dicts in the file's form
work too."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any, Dict, Optional, Sequence, Tuple

from ._errors import InvalidArgument

__all__ = ["Pose", "Object", "Workspace", "Agent", "Start", "Goal", "Partner", "Time", "Corridor"]


def _number(owner: str, field: str, value: Any, optional: bool = False) -> None:
    """A real number (a numpy one too), not a string or a bool; `None` where optional."""
    if value is None and optional:
        return
    if value is None:
        raise InvalidArgument(f"{owner}.{field}: missing (a number)")
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidArgument(f"{owner}.{field}: must be a number, got {type(value).__name__} {value!r}")


def _numbers(owner: str, field: str, value: Any, count: int, optional: bool = False) -> None:
    """`count` real numbers (a tuple, a list or a numpy array)."""
    if value is None and optional:
        return
    what = "a pair (min, max)" if count == 2 else f"{count} numbers"
    if value is None:
        raise InvalidArgument(f"{owner}.{field}: missing ({what})")
    try:
        items = list(value)
    except TypeError:
        raise InvalidArgument(f"{owner}.{field}: must be {what}, got {type(value).__name__} {value!r}") from None
    if len(items) != count:
        raise InvalidArgument(f"{owner}.{field}: must be {what}, got {len(items)} values")
    for i, item in enumerate(items):
        _number(owner, f"{field}[{i}]", item)


def _check(builder: Any, numbers_of: Optional[Dict[str, int]] = None) -> None:
    """Every field of a builder: those in `numbers_of` are that many numbers (1: a number);
    a field without a default must be given."""
    owner = type(builder).__name__
    for f in fields(builder):
        value = getattr(builder, f.name)
        optional = f.default is not _REQUIRED
        if value is _REQUIRED:
            raise InvalidArgument(f"{owner}.{f.name}: missing")
        count = (numbers_of or {}).get(f.name)
        if count == 1:
            _number(owner, f.name, value, optional)
        elif count:
            _numbers(owner, f.name, value, count, optional)


#: The default of a builder field the caller must give: checked in `__post_init__`, so a
#: missing field is an `InvalidArgument` naming it rather than a bare `TypeError`.
_REQUIRED: Any = object()


def _table(**items: Any) -> Dict[str, Any]:
    """The items that are set, with builders turned into tables."""
    out: Dict[str, Any] = {}
    for key, value in items.items():
        if value is None:
            continue
        out[key] = value.to_scenario() if hasattr(value, "to_scenario") else value
    return out


@dataclass(frozen=True)
class Pose:
    """A planar pose (or velocity): ``x`` horizontal and ``z`` up (m), ``phi`` (rad)."""

    x: float = _REQUIRED
    z: float = _REQUIRED
    phi: float = 0.0

    def __post_init__(self) -> None:
        _check(self, {"x": 1, "z": 1, "phi": 1})

    @classmethod
    def deg(cls, x: float, z: float, phi_deg: float) -> "Pose":
        """A pose with its angle in degrees."""
        _number("Pose", "phi_deg", phi_deg)
        return cls(x, z, math.radians(phi_deg))

    def to_scenario(self) -> Dict[str, float]:
        """The scenario file\'s table for it."""
        return {"x": float(self.x), "z": float(self.z), "phi": float(self.phi)}


@dataclass(frozen=True)
class Object:
    """The object carried: its ``shape`` table, ``mass`` (kg), ``friction`` coefficient and
    optionally its ``inertia`` (kg·m², computed from the shape when left out)."""

    shape: Dict[str, Any] = _REQUIRED
    friction: float = 0.5
    mass: Optional[float] = None
    inertia: Optional[float] = None

    def __post_init__(self) -> None:
        _check(self, {"friction": 1, "mass": 1, "inertia": 1})
        if not isinstance(self.shape, dict):
            raise InvalidArgument(f"Object.shape: must be a table (dict), got {type(self.shape).__name__}")

    @classmethod
    def rectangle(
        cls, width: float, height: float, *, mass: Optional[float] = None, friction: float = 0.5,
        corner_radius: Optional[float] = None, inertia: Optional[float] = None,
    ) -> "Object":
        """A box ``width`` × ``height`` (m), corners optionally rounded."""
        return cls(_table(type="rectangle", width=width, height=height, corner_radius=corner_radius), friction, mass, inertia)

    @classmethod
    def circle(cls, radius: float, *, mass: Optional[float] = None, friction: float = 0.5, inertia: Optional[float] = None) -> "Object":
        """A disc (a cylinder seen end-on) of ``radius`` (m)."""
        return cls({"type": "circle", "radius": radius}, friction, mass, inertia)

    @classmethod
    def polygon(
        cls, vertices: Sequence[Tuple[float, float]], *, mass: Optional[float] = None, friction: float = 0.5,
        corner_radius: Optional[float] = None, inertia: Optional[float] = None,
    ) -> "Object":
        """A convex polygon through ``vertices`` ``(x, z)`` (m), counter-clockwise."""
        points = [[float(x), float(z)] for x, z in vertices]
        return cls(_table(type="polygon", vertices=points, corner_radius=corner_radius), friction, mass, inertia)

    @classmethod
    def urdf(
        cls, file: str, axis: str, *, link: Optional[str] = None, mass: Optional[float] = None,
        friction: float = 0.5, corner_radius: Optional[float] = None, inertia: Optional[float] = None,
    ) -> "Object":
        """The cross-section of a URDF link's collision geometry across ``axis`` (``x``, ``y``, ``z``)."""
        return cls(_table(type="urdf", file=file, axis=axis, link=link, corner_radius=corner_radius), friction, mass, inertia)

    def to_scenario(self) -> Dict[str, Any]:
        """The scenario file\'s table for it."""
        return _table(mass=self.mass, inertia=self.inertia, friction=self.friction, shape=self.shape)


@dataclass(frozen=True)
class Workspace:
    """Where the hands may go: ``x`` and ``z`` ranges (m)."""

    x: Tuple[float, float] = _REQUIRED
    z: Tuple[float, float] = _REQUIRED

    def __post_init__(self) -> None:
        _check(self, {"x": 2, "z": 2})

    def to_scenario(self) -> Dict[str, Any]:
        """The scenario file\'s table for it."""
        return {"x": [float(self.x[0]), float(self.x[1])], "z": [float(self.z[0]), float(self.z[1])]}


@dataclass(frozen=True)
class Agent:
    """The robot: its end-effectors (``"left"``, ``"right"``), the largest force a hand applies
    (N), its workspace, and optionally the largest hand acceleration (m/s²) and the margin a
    free hand keeps from the object (m)."""

    end_effectors: Sequence[str] = ("left", "right")
    max_force: float = 50.0
    workspace: Optional[Workspace] = None
    max_acceleration: Optional[float] = None
    free_margin: Optional[float] = None

    def __post_init__(self) -> None:
        _check(self, {"max_force": 1, "max_acceleration": 1, "free_margin": 1})
        if isinstance(self.end_effectors, str) or not all(isinstance(e, str) for e in self.end_effectors):
            raise InvalidArgument(f"Agent.end_effectors: a list of names (\"left\", \"right\"), got {self.end_effectors!r}")

    def to_scenario(self) -> Dict[str, Any]:
        """The scenario file\'s table for it."""
        return _table(
            end_effectors=list(self.end_effectors), max_force=self.max_force, workspace=self.workspace,
            max_acceleration=self.max_acceleration, free_margin=self.free_margin,
        )


@dataclass(frozen=True)
class Start:
    """The start: the object's pose (and velocity) and where each hand holds it, as polar
    contact angles in the object's frame, in radians (``contacts``) or degrees
    (``contacts_deg``)."""

    pose: Pose = _REQUIRED
    contacts: Optional[Dict[str, float]] = None
    contacts_deg: Optional[Dict[str, float]] = None
    velocity: Optional[Pose] = None

    def __post_init__(self) -> None:
        _check(self)

    def to_scenario(self) -> Dict[str, Any]:
        """The scenario file\'s table for it."""
        return _table(pose=self.pose, velocity=self.velocity, contacts=self.contacts, contacts_deg=self.contacts_deg)


@dataclass(frozen=True)
class Goal:
    """The goal pose (and velocity); ``constraint`` makes the pose a constraint, not a cost."""

    pose: Pose = _REQUIRED
    velocity: Optional[Pose] = None
    constraint: Optional[bool] = None

    def __post_init__(self) -> None:
        _check(self)

    def to_scenario(self) -> Dict[str, Any]:
        """The scenario file\'s table for it."""
        return _table(pose=self.pose, velocity=self.velocity, constraint=self.constraint)


@dataclass(frozen=True)
class Partner:
    """The human partner, a spring-damper pulling the object towards their own goal:
    ``stiffness`` and ``damping`` per ``(x, z, φ)``."""

    stiffness: Tuple[float, float, float] = _REQUIRED
    damping: Tuple[float, float, float] = _REQUIRED
    goal: Optional[Pose] = None
    goal_velocity: Optional[Pose] = None

    def __post_init__(self) -> None:
        _check(self, {"stiffness": 3, "damping": 3})

    def to_scenario(self) -> Dict[str, Any]:
        """The scenario file\'s table for it."""
        return _table(
            stiffness=[float(v) for v in self.stiffness], damping=[float(v) for v in self.damping],
            goal=self.goal, goal_velocity=self.goal_velocity,
        )


@dataclass(frozen=True)
class Time:
    """Bounds on time (s): the whole motion, contact and free phases."""

    max_total: Optional[float] = None
    max_contact_phase: Optional[float] = None
    max_free_phase: Optional[float] = None
    min_phase: Optional[float] = None

    def __post_init__(self) -> None:
        _check(self, {"max_total": 1, "max_contact_phase": 1, "max_free_phase": 1, "min_phase": 1})

    def to_scenario(self) -> Dict[str, Any]:
        """The scenario file\'s table for it."""
        return _table(
            max_total=self.max_total, max_contact_phase=self.max_contact_phase,
            max_free_phase=self.max_free_phase, min_phase=self.min_phase,
        )


@dataclass(frozen=True)
class Corridor:
    """Keeps the object within ``half_width`` (m) of the line from a leg's start to its goal, and
    its angle within ``angle_margin_deg`` beyond the range it turns through."""

    half_width: float = _REQUIRED
    angle_margin_deg: float = _REQUIRED

    def __post_init__(self) -> None:
        _check(self, {"half_width": 1, "angle_margin_deg": 1})

    def to_scenario(self) -> Dict[str, Any]:
        """The scenario file\'s table for it."""
        return {"half_width": float(self.half_width), "angle_margin_deg": float(self.angle_margin_deg)}
