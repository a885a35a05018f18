"""The evaluator's and the missions' figures: the paths on a map (north up, east right) with the
obstacles, the updated reference and the training points (the paper's Fig. 3 and 4), the
altitude and the distance from the path over time, the fault's onset."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from companion.evaluation.evaluate import Trace
from companion.faultnames import describe_all, first_onset_s
from companion.figures import (
    COLOURS,
    METHOD_NAMES,
    altitude_axes,
    deviation_axes,
    draw_direction,
    draw_obstacles,
    map_axes,
    mark_onset,
    panels,
    plot_altitude,
    plot_map,
    save_figure,
)
from companion.mission import Mission

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PATH_VARIANTS = ("baseline", "paper", "best")
FC_NAMES = {"px4": "PX4-like controller", "pd": "paper-like PD controller"}


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def scenario_figure(traces: Sequence[Trace]) -> Figure:
    """One scenario on one FC profile: every variant's trace (the same scenario and fc)."""
    mine = {t.variant: t for t in traces}
    any_t = next(iter(mine.values()))
    fig, (top, alt, dev) = panels([1.5, 1, 1])
    plot_map(top, any_t.desired, "k-", lw=1.5, label="desired path")
    draw_direction(top, any_t.desired)
    draw_obstacles(top, any_t.obstacles)
    for v in PATH_VARIANTS:
        t = mine.get(v)
        if t is None:
            continue
        name = METHOD_NAMES[v]
        plot_map(top, t.p, color=COLOURS[v], lw=1.2, label=f"{name}: flown")
        if v != "baseline":
            plot_map(top, t.r, color=COLOURS[v], lw=0.8, ls="--",
                     label=f"{name}: position setpoint sent")
        if t.training_p is not None and v == "paper":
            plot_map(top, t.training_p, "kx", ms=5, label=f"{name}: last training samples")
    faults = describe_all(any_t.faults)
    map_axes(top, f"{faults}\n{FC_NAMES.get(any_t.fc, any_t.fc)} (table row {any_t.scenario})")
    for v, t in mine.items():
        plot_altitude(alt, t.t, t.p, color=COLOURS.get(v), lw=1.0, label=METHOD_NAMES.get(v, v))
        dev.plot(t.t, 100 * t.dev, color=COLOURS.get(v), lw=1.0, label=METHOD_NAMES.get(v, v))
    altitude_axes(alt)
    deviation_axes(dev)
    dev.set_yscale("symlog", linthresh=1.0)  # cm-level and metre-level runs on one axis
    t_end = float(any_t.t[-1]) if len(any_t.t) else 0.0
    mark_onset([alt, dev], first_onset_s(any_t.faults), t_end)
    top.legend(fontsize=7, loc="best")
    alt.legend(fontsize=7, loc="best")
    dev.legend(fontsize=7, ncol=2, loc="best")
    return fig


def write_figures(traces: Sequence[Trace], directory: Path) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for key in sorted({(t.scenario, t.fc) for t in traces}):
        fig = scenario_figure([t for t in traces if (t.scenario, t.fc) == key])
        written.append(save_figure(fig, directory / f"{_safe(key[0])}_{key[1]}.png"))
    return written


def mission_figure(mission: Mission) -> Figure:
    """The mission's desired path on a map with its obstacles and waypoints, and its altitude
    above home and speed over time."""
    traj = mission.trajectory()
    t = np.linspace(0.0, traj.duration, 600)
    p, v, _ = traj.sample(t)
    fig, (top, side) = panels([1.4, 1])
    plot_map(top, p, "k-", lw=1.5, label="desired path")
    draw_direction(top, p)
    plot_map(top, traj.position(traj.knots), "ko", ms=4, label="waypoints")
    plot_map(top, p[:1], "g^", ms=8, label="start")
    draw_obstacles(top, mission.obstacles_ned())
    map_axes(top, f"{mission.name}: {traj.duration:.1f} s, end action {mission.end_action}")
    top.legend(fontsize=8)
    plot_altitude(side, t, p, "tab:blue", label="altitude above home")
    altitude_axes(side, "altitude and speed")
    side.set_ylim(bottom=0.0)  # from the ground: a level mission reads as level, not as noise
    speed_ax = side.twinx()
    speed_ax.plot(t, np.linalg.norm(v, axis=1), color="tab:orange", label="speed")
    speed_ax.set_ylabel("speed (m/s)")
    lines = side.get_lines() + speed_ax.get_lines()
    side.legend(lines, [str(line.get_label()) for line in lines], fontsize=8)
    return fig


def write_mission_figure(mission: Mission, out: Path) -> Path:
    return save_figure(mission_figure(mission), out)
