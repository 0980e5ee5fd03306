"""Figures of a run (``simulate --plot``) and of the state machine (``hstv-hil fsm --png``)."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hstv_hil.control.fsm import TRANSITIONS
from hstv_hil.model.params import RPM
from hstv_hil.signals import Mode

FloatArray = npt.NDArray[np.float64]
MODE_COLOURS = {
    Mode.STRAIGHT: "#4c9f70",
    Mode.TRN_DEFAULT: "#3b75af",
    Mode.TRN_B2: "#d08c28",
    Mode.TRN_EMERGENCY: "#c0392b",
}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _shade_modes(ax: Any, t: npt.NDArray[np.float64], modes: npt.NDArray[np.float64]) -> None:
    edges = np.flatnonzero(np.diff(modes)) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [modes.shape[0]]))
    for a, b in zip(starts, ends, strict=True):
        ax.axvspan(
            t[a],
            t[min(b, t.shape[0] - 1)],
            color=MODE_COLOURS[Mode(int(modes[a]))],
            alpha=0.12,
            lw=0,
        )


def plot_run(title: str, columns: Mapping[str, FloatArray], path: Path) -> None:
    """Path, pump and steering, yaw rate, curvature of one run, from named columns of equal
    length (a CSV's or a recording's). The controller's columns (``steering_angle_deg``,
    ``curvature_req_1_m``, ``mode``) are drawn when present, the mode as shading."""
    plt = _pyplot()
    col = columns
    t = col["t_s"]
    fig = plt.figure(figsize=(11, 11))
    grid = fig.add_gridspec(4, 1, height_ratios=(1.4, 1.0, 1.0, 1.0))
    ax_path = fig.add_subplot(grid[0])
    ax_path.plot(col["x_m"], col["y_m"], color="#333333")
    ax_path.plot(
        col["x_m"][0], col["y_m"][0], "o", color=MODE_COLOURS[Mode.STRAIGHT], label="start"
    )
    ax_path.set_aspect("equal", adjustable="datalim")
    span = max(np.ptp(col["x_m"]), np.ptp(col["y_m"]))
    if span < 2.0:  # a turn in place: a 2 m window, not its round-off magnified
        ax_path.set_xlim(col["x_m"][0] - 1.0, col["x_m"][0] + 1.0)
        ax_path.set_ylim(col["y_m"][0] - 1.0, col["y_m"][0] + 1.0)
        ax_path.set_aspect("auto")
    ax_path.set_xlabel("x, m")
    ax_path.set_ylabel("y, m")
    ax_path.set_title("path of the centre of mass")
    ax_path.grid(alpha=0.3)
    ax_path.legend(loc="best")

    ax_in = fig.add_subplot(grid[1])
    pump = col["pump_h_cmd"] if "pump_h_cmd" in col else col["pump_h"]
    ax_in.plot(t, pump, color="#3b75af", label="pump h")
    if "swashplate" in col:
        ax_in.plot(t, col["swashplate"], color="#3b75af", ls=":", label="swashplate")
    ax_in.set_ylabel("h")
    ax_in.grid(alpha=0.3)
    if "steering_angle_deg" in col:
        ax_angle = ax_in.twinx()
        ax_angle.plot(t, col["steering_angle_deg"], color="#c05020", label="steering")
        ax_angle.set_ylabel("steering-wheel angle, deg", color="#c05020")
        ax_angle.legend(loc="lower right")
    ax_in.legend(loc="upper right")

    ax_yaw = fig.add_subplot(grid[2], sharex=ax_in)
    ax_yaw.plot(t, col["yaw_rate_rad_s"], label="yaw rate, rad/s")
    if "vy_m_s" in col:
        ax_yaw.plot(t, col["vy_m_s"], label="v_y, m/s")
    ax_yaw.grid(alpha=0.3)
    ax_yaw.legend(loc="upper right")
    if "engine_rad_s" in col:  # the HSSM's load on the engine (anti-stall, stalls)
        ax_rpm = ax_yaw.twinx()
        ax_rpm.plot(t, col["engine_rad_s"] / RPM, color="#7f7f7f", lw=1.0, label="engine")
        ax_rpm.set_ylabel("engine, rpm", color="#7f7f7f")
        ax_rpm.legend(loc="lower right")

    ax_k = fig.add_subplot(grid[3], sharex=ax_in)
    ax_k.plot(t, col["curvature_actual_1_m"], label="actual (path: yaw rate / |v|)")
    ax_k.plot(t, col["curvature_theoretical_1_m"], label="theoretical (Eq. 1)", alpha=0.8)
    if "curvature_req_1_m" in col:
        ax_k.plot(t, col["curvature_req_1_m"], "k--", lw=1.0, label="required k_req")
    if "mode" in col:
        for ax in (ax_in, ax_yaw, ax_k):
            _shade_modes(ax, t, col["mode"])
    ax_k.set_ylabel("curvature, 1/m")
    ax_k.set_xlabel("t, s")
    ax_k.grid(alpha=0.3)
    ax_k.legend(loc="upper right", fontsize=8)
    fig.suptitle(title + ("  (shading: FSM mode)" if "mode" in col else ""))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


# Where each state is drawn: a triangle of the three driving states, the emergency state
# (connected to all three) inside it, so that no two arrows cross.
_POSITIONS = {
    Mode.STRAIGHT: (0.0, 0.0),
    Mode.TRN_DEFAULT: (5.0, 0.0),
    Mode.TRN_B2: (2.5, 3.6),
    Mode.TRN_EMERGENCY: (2.5, 1.25),
}
_R = 0.5
_BEND = 0.2  # arc3 radius, relative to the direction: the two arrows of a pair bow apart


def plot_fsm(path: Path) -> None:
    """The transition table drawn as a state diagram (one arrow and label per row)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(11, 8))
    for mode, (x, y) in _POSITIONS.items():
        circle = plt.Circle((x, y), _R, color=MODE_COLOURS[mode], alpha=0.25, ec="k", lw=1.2)
        ax.add_patch(circle)
        ax.text(x, y, mode.label, ha="center", va="center", fontsize=11, weight="bold")
    for row in TRANSITIONS:
        (x0, y0), (x1, y1) = _POSITIONS[row.source], _POSITIONS[row.target]
        d = math.hypot(x1 - x0, y1 - y0)
        ux, uy = (x1 - x0) / d, (y1 - y0) / d
        start = (x0 + 1.05 * _R * ux, y0 + 1.05 * _R * uy)
        end = (x1 - 1.05 * _R * ux, y1 - 1.05 * _R * uy)
        arrow = {"arrowstyle": "-|>", "connectionstyle": f"arc3,rad={_BEND}", "lw": 1.2}
        ax.annotate("", xy=end, xytext=start, arrowprops=arrow)
        mx, my = (start[0] + end[0]) / 2, (start[1] + end[1]) / 2
        off = _BEND * d * 0.45
        label_box = {"fc": "white", "ec": "none", "alpha": 0.85}
        label = textwrap.fill(row.condition, 22)
        ax.text(
            mx + uy * off,
            my - ux * off,
            label,
            ha="center",
            va="center",
            fontsize=8,
            bbox=label_box,
        )
    ax.annotate("", xy=(-_R, 0.0), xytext=(-1.3, 0.0), arrowprops={"arrowstyle": "-|>"})
    ax.text(-1.35, 0.0, "start", ha="right", va="center")
    ax.set_xlim(-2.0, 6.0)
    ax.set_ylim(-1.2, 4.4)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title("Curvilinear-motion CS: state machine (from control/fsm.py TRANSITIONS)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
