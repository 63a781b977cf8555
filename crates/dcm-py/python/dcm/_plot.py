"""``Plan.plot()``: the hybrid-plan figure. matplotlib is an optional dependency (``pip install
dcm[plot]``); the figure is made without pyplot, so nothing global changes and no display is
needed."""

from __future__ import annotations

from os import PathLike
from typing import Any, Optional, Union

import numpy as np

_COLOURS = {"left": "tab:blue", "right": "tab:orange"}


def plot_plan(plan: Any, path: Optional[Union[str, "PathLike[str]"]] = None) -> Any:
    """The object's pose, the contact forces and the contact schedule of ``plan`` over time, in
    one figure; saved to ``path`` when given. Returns the ``matplotlib.figure.Figure``."""
    try:
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover - exercised only without matplotlib
        raise ImportError("Plan.plot() needs matplotlib: pip install 'dcm[plot]'") from e

    t = plan.time
    pose = plan.pose
    forces = plan.forces
    contact = plan.in_contact
    sides = plan.end_effectors

    fig = Figure(figsize=(9, 7), constrained_layout=True)
    ax_pose, ax_force, ax_contact = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 3, 1]})
    fig.suptitle(f"{plan.task}: {len(plan)} knots, {len(plan.segments)} segments, {plan.duration:.2f} s")

    ax_pose.plot(t, pose[:, 0], label="x (m)")
    ax_pose.plot(t, pose[:, 1], label="z (m)")
    ax_pose.set_ylabel("position (m)")
    ax_angle = ax_pose.twinx()
    ax_angle.plot(t, np.degrees(pose[:, 2]), color="tab:green", label="φ (°)")
    ax_angle.set_ylabel("φ (°)")
    lines = ax_pose.get_lines() + ax_angle.get_lines()
    ax_pose.legend(lines, [line.get_label() for line in lines], loc="best")
    ax_pose.set_title("object")

    magnitude = np.linalg.norm(forces, axis=2)
    for k, side in enumerate(sides):
        ax_force.plot(t, magnitude[:, k], color=_COLOURS.get(side), label=side)
    ax_force.set_ylabel("|force| (N)")
    ax_force.legend(loc="best")
    ax_force.set_title("contact forces")

    for k, side in enumerate(sides):
        on = contact[:, k]
        # Spans of consecutive knots in contact, drawn as bars.
        edges = np.flatnonzero(np.diff(np.concatenate(([0], on.astype(np.int8), [0]))))
        spans = [(t[a], t[min(b, len(t) - 1)] - t[a]) for a, b in zip(edges[::2], edges[1::2])]
        ax_contact.broken_barh(spans, (k - 0.4, 0.8), color=_COLOURS.get(side))
    for s in plan.segments:
        ax_contact.axvline(s["start"], color="0.7", linewidth=0.5)
    ax_contact.set_yticks(range(len(sides)), sides)
    ax_contact.set_xlabel("t (s)")
    ax_contact.set_title("in contact (segments in grey)")

    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
