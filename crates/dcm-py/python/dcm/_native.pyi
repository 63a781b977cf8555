"""Type stubs of dcm's native extension (crates/dcm-py/src). Everything here is re-exported by
``dcm``; see the docstrings there and in the Rust sources."""

from os import PathLike
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str
PROTOCOL_VERSION: int
DEFAULT_SERVICE: str

_Path = Union[str, "PathLike[str]"]
_TaskLike = Union["Task", "Scenario", _Path]
_PoseLike = Union[Tuple[float, float, float], Any]

class Scenario:
    """A scenario file: a base task and its variants."""

    @staticmethod
    def load(path: _Path) -> "Scenario":
        """Reads and checks a scenario file (TOML); raises ``dcm.InvalidArgument`` naming the file, line and field."""
    @staticmethod
    def from_toml(text: str, source: str = "<string>", base_dir: Optional[_Path] = None) -> "Scenario":
        """Reads scenario text."""
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def source(self) -> Path: ...
    @property
    def variants(self) -> List[str]:
        """The names of its variants, in file order."""
    def task(self, variant: Optional[str] = None) -> "Task":
        """The base task, or the variant ``variant``."""
    def tasks(self) -> List["Task"]:
        """The base task, then every variant."""
    def to_toml(self) -> str:
        """The scenario's text."""

class Task:
    """One task: what the planner is asked."""

    def __init__(
        self,
        *,
        name: str,
        object: Any,
        agent: Any,
        start: Any,
        goal: Any,
        workspace: Any = None,
        partner: Any = None,
        time: Any = None,
        structure: Optional[Dict[str, Union[str, Sequence[Union[int, bool]]]]] = None,
        gravity: bool = True,
        knots_per_phase: Optional[int] = None,
        corridor: Any = None,
        description: Optional[str] = None,
        switches: Any = None,
    ) -> None:
        """A task built in code from dicts in the scenario file's form or dcm's builders; checked as a file is."""
    @property
    def name(self) -> str: ...
    @property
    def variant(self) -> Optional[str]: ...
    @property
    def end_effectors(self) -> List[str]: ...
    @property
    def mass(self) -> float: ...
    @property
    def start(self) -> Tuple[float, float, float]: ...
    @property
    def goal(self) -> Tuple[float, float, float]: ...
    @property
    def has_partner(self) -> bool: ...
    @property
    def structure(self) -> Optional[List[Tuple[str, List[bool]]]]: ...
    @property
    def switch_times(self) -> List[float]:
        """When the partner, the goal or both switch (s)."""
    def without_switches(self) -> "Task":
        """The task as a robot is told it: without its switches."""
    def to_toml(self) -> str: ...

class PartnerEstimator:
    """The partner's intention estimator: their stiffness, damping and goal per DoF from the
    measured object and the hands' force sensors, with what the data identify, and the changes
    of mind it detects."""

    def __init__(self, task: Task, settings: Optional[Dict[str, Any]] = None) -> None: ...
    def update(
        self,
        t: float,
        pose: Tuple[float, float, float],
        velocity: Tuple[float, float, float],
        hands_wrench: Tuple[float, float, float],
        contact_switching: bool = False,
    ) -> Dict[str, Any]:
        """One sample: ``{"outcome": {...}, "changes": [...]}``."""
    def estimate(self) -> Dict[str, Any]:
        """``{"t", "pose", "dofs": [x, z, phi]}`` with stiffness, damping, goal, their
        deviations, the role and what is identified."""
    @property
    def stats(self) -> Dict[str, int]: ...
    @property
    def changes(self) -> List[Dict[str, Any]]: ...
    @property
    def rejections(self) -> List[Dict[str, Any]]: ...
    @property
    def settings(self) -> Dict[str, Any]: ...

class Plan:
    """A hybrid plan: N knots, K end-effectors."""

    @staticmethod
    def from_json(text: str) -> "Plan":
        """Reads a plan in dcm's JSON plan format (checked)."""
    def to_json(self) -> str: ...
    def to_mcap(self, path: _Path, task: Optional[_TaskLike] = None) -> Path:
        """Writes the plan as an MCAP recording (Foxglove scenes, solver statistics); the path."""
    @property
    def time(self) -> npt.NDArray[np.float64]:
        """(N,) knot times (s)."""
    @property
    def pose(self) -> npt.NDArray[np.float64]:
        """(N, 3) object pose [x, z, φ]."""
    @property
    def velocity(self) -> npt.NDArray[np.float64]:
        """(N, 3) object velocity."""
    @property
    def end_effector_positions(self) -> npt.NDArray[np.float64]:
        """(N, K, 2) hand positions [x, z]."""
    @property
    def forces(self) -> npt.NDArray[np.float64]:
        """(N, K, 2) forces on the object [fx, fz]."""
    @property
    def in_contact(self) -> npt.NDArray[np.bool_]:
        """(N, K) contact states."""
    @property
    def contact_angles(self) -> npt.NDArray[np.float64]:
        """(N, K) polar contact angles (NaN when free)."""
    @property
    def stiffness(self) -> npt.NDArray[np.float64]:
        """(N, K) impedance stiffness (NaN where unset)."""
    @property
    def damping(self) -> npt.NDArray[np.float64]:
        """(N, K) impedance damping (NaN where unset)."""
    @property
    def end_effectors(self) -> List[str]: ...
    @property
    def task(self) -> str: ...
    @property
    def span(self) -> Tuple[float, float]: ...
    @property
    def duration(self) -> float: ...
    @property
    def phases(self) -> List[Dict[str, Any]]: ...
    @property
    def structure(self) -> Dict[str, List[bool]]: ...
    @property
    def segments(self) -> List[Dict[str, Any]]: ...
    @property
    def status(self) -> str: ...
    @property
    def report(self) -> Optional[Dict[str, Any]]: ...
    @property
    def session_id(self) -> Optional[int]: ...
    @property
    def execution(self) -> Optional[Dict[str, Any]]: ...
    def at(self, t: float) -> Dict[str, Any]:
        """The plan interpolated at time ``t``."""
    def plot(self, path: Optional[_Path] = None) -> Any:
        """The hybrid-plan figure (matplotlib); saved to ``path`` if given."""
    def __len__(self) -> int: ...

def plan(
    task: _TaskLike,
    *,
    variant: Optional[str] = None,
    simultaneous_regrasp: bool = False,
    deadline: Optional[float] = None,
    on_segment: Optional[Callable[[Dict[str, Any]], Any]] = None,
    verify: bool = False,
    method: str = "interior-point",
) -> Plan:
    """Plans a task with the bilevel planner (the GIL is released); with ``verify``, executes it
    in dcm-sim and puts the verdict into ``plan.report["verification"]``; ``method`` is every
    segment's NLP method, ``"interior-point"`` or ``"sqp"``."""

def solve(
    task: _TaskLike,
    structure: Optional[Union[str, Dict[str, Union[str, Sequence[Union[int, bool]]]]]] = None,
    *,
    variant: Optional[str] = None,
    knots_per_phase: Optional[int] = None,
    max_iterations: int = 300,
    method: Optional[str] = None,
    hessian: str = "exact",
    sqp: bool = False,
    trace: bool = False,
) -> Plan:
    """Solves a task for a fixed structure with the hybrid trajectory optimisation; with
    ``trace`` (as ``dcm solve --trace``), ``report["solve"]["trace"]`` holds every iteration."""

class Segment:
    """One segment of a plan, as the daemon streamed it (read-only): the fields of an entry of
    ``plan.report["segments"]``, and its own plan."""

    @property
    def index(self) -> int: ...
    @property
    def primitive(self) -> str: ...
    @property
    def transition(self) -> str: ...
    @property
    def status(self) -> str: ...
    @property
    def solver_status(self) -> str:
        """``status``, by its name in protocol version 2."""
    @property
    def exact_goal(self) -> bool: ...
    @property
    def iterations(self) -> int: ...
    @property
    def solve_ms(self) -> float: ...
    @property
    def ready_ms(self) -> float: ...
    @property
    def duration(self) -> float: ...
    @property
    def fallback(self) -> bool: ...
    @property
    def plan(self) -> Optional[Plan]: ...

class SegmentStream(Iterator[Segment]):
    """The segments of a streamed plan as they arrive; then ``reply`` is the plan."""

    def __iter__(self) -> "SegmentStream": ...
    def __next__(self) -> Segment: ...
    @property
    def reply(self) -> Optional[Plan]: ...

class Client:
    """A connection to a planner daemon (``dcm serve``)."""

    def __init__(self, service: str = "dcm/planner", timeout: float = 600.0) -> None: ...
    @property
    def service(self) -> str: ...
    def health(self) -> Dict[str, Any]: ...
    def plan(
        self,
        task: _TaskLike,
        *,
        variant: Optional[str] = None,
        deadline: Optional[float] = None,
        simultaneous_regrasp: bool = False,
        simulate: bool = False,
    ) -> Plan: ...
    def segments(
        self,
        task: _TaskLike,
        *,
        variant: Optional[str] = None,
        deadline: Optional[float] = None,
        simultaneous_regrasp: bool = False,
        simulate: bool = False,
    ) -> SegmentStream: ...
    def replan(
        self,
        session_id: int,
        at: float,
        goal: _PoseLike,
        *,
        partner: Optional[Union[Dict[str, Any], Any]] = None,
        deadline: Optional[float] = None,
        simulate: bool = False,
    ) -> Plan: ...
    def cancel(self, session_id: int) -> bool: ...

class SimTrace:
    """A simulated run of a plan."""

    @property
    def mode(self) -> str: ...
    @property
    def time(self) -> npt.NDArray[np.float64]: ...
    @property
    def pose(self) -> npt.NDArray[np.float64]: ...
    @property
    def planned_pose(self) -> npt.NDArray[np.float64]: ...
    @property
    def rmse(self) -> Dict[str, float]: ...
    @property
    def final_error(self) -> Tuple[float, float]: ...
    @property
    def final_pose_error(self) -> Dict[str, float]: ...
    @property
    def peak_contact_force(self) -> float: ...
    @property
    def contact_kept(self) -> Optional[float]: ...
    @property
    def force_rmse(self) -> Optional[float]: ...
    @property
    def collider_deviation(self) -> Optional[float]: ...
    @property
    def control(self) -> Optional[str]: ...
    @property
    def mpc(self) -> Optional[Dict[str, Any]]: ...
    @property
    def contact_time(self) -> npt.NDArray[np.float64]: ...
    @property
    def measured_forces(self) -> npt.NDArray[np.float64]: ...
    @property
    def planned_forces(self) -> npt.NDArray[np.float64]: ...
    @property
    def hand_positions(self) -> npt.NDArray[np.float64]: ...

def sim_playback(plan: Plan, task: Optional[_TaskLike] = None, *, backend: str = "2d", step: float = 0.001) -> SimTrace: ...
def sim_execute(
    plan: Plan,
    task: Optional[_TaskLike] = None,
    *,
    backend: str = "2d",
    step: Optional[float] = None,
    stiffness: Optional[float] = None,
    partner_noise: Optional[Union[float, Tuple[float, float]]] = None,
    seed: int = 1,
    object_impedance: bool = True,
    mass_error: float = 0.0,
    inertia_error: float = 0.0,
    friction_error: float = 0.0,
    partner_error: float = 0.0,
    push: Optional[Union[Tuple[float, float, float], Sequence[Tuple[float, float, float]]]] = None,
    sensor_noise: Optional[Tuple[float, float, float]] = None,
    control: str = "open-loop",
    control_rate: float = 100.0,
    untimed: bool = False,
    estimate: bool = False,
) -> SimTrace: ...
