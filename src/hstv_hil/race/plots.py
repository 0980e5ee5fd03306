"""Figures of courses and campaigns (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hstv_hil.race.timing import LapResult
from hstv_hil.scenarios.course import Course
from hstv_hil.verify.plots import _pyplot

GATE_COLOURS = {
    "start": "#27ae60",
    "finish": "#c0392b",
    "start-finish": "#8e44ad",
    "split": "#2980b9",
    "gate": "#7f8c8d",
}
#: one colour per letter (the report's laws)
LAW_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")


def law_colour(i: int) -> str:
    return LAW_COLOURS[i % len(LAW_COLOURS)]


def draw_course(ax: Any, course: Course, labels: bool = True) -> None:
    """Lane centre (dotted), lane edges, gates (coloured by kind, named), cones."""
    left, right = course.edges()
    if course.closed:
        left, right, centre = (np.vstack([a, a[:1]]) for a in (left, right, course.xy))
    else:
        centre = course.xy
    for edge in (left, right):
        ax.plot(edge[:, 0], edge[:, 1], color="#95a5a6", lw=1.0)
    ax.plot(centre[:, 0], centre[:, 1], color="#bdc3c7", lw=0.8, ls=":")
    for gate in course.gates:
        xs, ys = zip(gate.left, gate.right, strict=True)
        ax.plot(xs, ys, color=GATE_COLOURS[gate.kind], lw=2.5, solid_capstyle="butt")
        if labels and gate.kind != "gate":
            ax.annotate(gate.name, gate.left, fontsize=7, color=GATE_COLOURS[gate.kind])
    if course.cones.shape[0]:
        ax.scatter(course.cones[:, 0], course.cones[:, 1], s=9, color="#e67e22", zorder=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x, m")
    ax.set_ylabel("y, m")


def course_figure(course: Course, path: Path) -> None:
    plt = _pyplot()
    span = np.ptp(course.xy, axis=0)
    width = 11.0
    height = float(np.clip(width * (span[1] + 20) / (span[0] + 20), 3.5, 11.0))
    fig, ax = plt.subplots(figsize=(width, height))
    draw_course(ax, course)
    ax.set_title(f"{course.name}: {course.config.description}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def lap_figure(course: Course, lap: LapResult, title: str, path: Path) -> None:
    """One lap's path over its course, with its result."""
    plt = _pyplot()
    span = np.ptp(course.xy, axis=0)
    height = float(np.clip(11.0 * (span[1] + 20) / (span[0] + 20), 3.5, 11.0))
    fig, ax = plt.subplots(figsize=(11.0, height))
    draw_course(ax, course)
    ax.plot(lap.path_x_m, lap.path_y_m, color="#1f77b4", lw=1.2, label="path")
    result = (
        f"lap {lap.lap_time_s:.2f} s + penalties {lap.penalty_s:.1f} s = {lap.total_s:.2f} s; "
        f"cones {lap.cones_hit}, gates missed {lap.gates_missed}, "
        f"off course {lap.off_course_s:.1f} s"
        if lap.finished
        else f"did not finish (given {lap.lap_time_s:.0f} s)"
    )
    ax.set_title(f"{title}\n{result}", fontsize=9)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
