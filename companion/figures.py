"""The figures' common parts: the map (north up, east right), obstacles, altitude, the fault's
onset, and writing the PNG, so that every figure of the project reads the same way.

Local NED in, as everywhere: x north, y east, z down (m). A map draws east on the horizontal
axis and north on the vertical one with equal scales, as a chart or QGroundControl does; the
altitude above home is -z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

Array = npt.NDArray[np.float64]
Obstacles = Sequence[tuple[Array, float]]  # (centre (north, east) m, radius m): vertical cylinders

# One colour per way of flying, the evaluator's variants and the flight's methods alike
# (baseline = none: uncorrected; no_predictor = rule: the non-learned rule).
COLOURS = {"baseline": "tab:red", "none": "tab:red", "paper": "tab:orange", "best": "tab:green",
           "no_predictor": "tab:purple", "rule": "tab:purple", "no_meta": "tab:brown",
           "no_relearn": "tab:pink", "oracle_paper": "tab:gray", "oracle_best": "tab:olive"}
# The flight's methods and the evaluator's variants in words (titles, legends).
METHOD_NAMES = {"none": "uncorrected", "baseline": "uncorrected", "paper": "paper's method",
                "rule": "non-learned rule", "no_predictor": "non-learned rule",
                "best": "best (learned)", "no_meta": "network without meta-learning",
                "no_relearn": "paper's method without relearning",
                "oracle_paper": "paper's method, perfect predictor",
                "oracle_best": "best, perfect predictor"}

EAST_LABEL = "east (m)"
NORTH_LABEL = "north (m)"
TIME_LABEL = "mission time (s)"
ALTITUDE_LABEL = "altitude above home (m)"
DEVIATION_LABEL = "distance from the path (cm)"


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the Agg backend (files only: no display on a companion or in CI)."""
    import matplotlib  # noqa: PLC0415 - figures load matplotlib only when asked for

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def panels(width_ratios: Sequence[float], height_in: float = 4.8) -> tuple[Figure, list[Axes]]:
    """A row of panels, widths in these ratios (the map first: it wants the room)."""
    width_in = 16.0 * sum(width_ratios) / 3.5
    fig: Figure
    fig, axes = pyplot().subplots(1, len(width_ratios), figsize=(width_in, height_in),
                                  gridspec_kw={"width_ratios": list(width_ratios)})
    return fig, list(axes)


def map_axes(ax: Axes, title: str) -> None:
    """A top view: east right, north up, one metre the same length on both axes."""
    ax.set_xlabel(EAST_LABEL)
    ax.set_ylabel(NORTH_LABEL)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_title(title, fontsize=10)


def plot_map(ax: Axes, p: Array, *args: Any, **kwargs: Any) -> None:
    """Positions p (N, 3) or (N, 2), NED m, on a map: east horizontal, north vertical."""
    ax.plot(p[:, 1], p[:, 0], *args, **kwargs)


def draw_direction(ax: Axes, p: Array, arrows: int = 6) -> None:
    """Arrows along a path (N, 3) NED, evenly spaced by samples, showing which way it is flown."""
    n = len(p)
    if n < 3:
        return
    for i in np.linspace(n / (arrows + 1), n * arrows / (arrows + 1), arrows).astype(int):
        a, b = p[max(i - 1, 0)], p[min(i + 1, n - 1)]
        if np.hypot(b[0] - a[0], b[1] - a[1]) < 1e-6:  # a hold: no direction to show
            continue
        ax.annotate("", xy=(float(b[1]), float(b[0])), xytext=(float(a[1]), float(a[0])),
                    arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 0.8})


def draw_obstacles(ax: Axes, obstacles: Obstacles) -> int:
    """The mission's obstacles (vertical cylinders) as discs on a map; how many were drawn."""
    from matplotlib.patches import Circle  # noqa: PLC0415

    for i, (centre, radius) in enumerate(obstacles):
        ax.add_patch(Circle((float(centre[1]), float(centre[0])), radius, color="tab:red",
                            alpha=0.3, label="obstacle" if i == 0 else None))
    if len(obstacles):  # add_patch leaves the limits alone: an obstacle off the path stays seen
        ax.autoscale_view()
    return len(obstacles)


def altitude_axes(ax: Axes, title: str = "altitude") -> None:
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel(ALTITUDE_LABEL)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_title(title, fontsize=10)


def plot_altitude(ax: Axes, t: Array, p: Array, *args: Any, **kwargs: Any) -> None:
    """Altitude above home (m, -z of NED) over time t (s)."""
    ax.plot(t, -p[:, 2], *args, **kwargs)


def deviation_axes(ax: Axes, title: str = "distance from the path") -> None:
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel(DEVIATION_LABEL)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_title(title, fontsize=10)


def mark_onset(axes: Sequence[Axes], onset_s: float | None, t_end_s: float, *,
               whose: str = "", colour: str = "tab:red") -> str | None:
    """A dashed line at the fault's onset (mission time, s) on each time axis; a fault already
    on when the mission began, or starting after it, is said in the first axis's legend
    instead. `whose` names the flight when several share the axes. The note, None if unknown."""
    if onset_s is None or not math.isfinite(onset_s):
        return None
    of = f" ({whose})" if whose else ""
    if onset_s <= 0.0 or onset_s > t_end_s:
        if onset_s < 0.0:
            note = f"fault on before the mission{of}: since {-onset_s:.1f} s before its start"
        elif onset_s == 0.0:
            note = f"fault on from the mission's start{of}"
        else:
            note = f"fault onset at {onset_s:.1f} s{of}, after the mission's end"
        if axes:
            axes[0].plot([], [], " ", label=note)  # a legend line, no mark on the data
        return note
    note = f"fault onset{of} at {onset_s:.1f} s"
    for ax in axes:  # labelled on each: every panel's legend says what the line is
        ax.axvline(onset_s, color=colour, ls="--", lw=1.0, label=note)
    return note


def save_figure(fig: Figure, out: Path) -> Path:
    """The figure as a PNG (110 dpi) at out, its directory made; the figure closed."""
    plt = pyplot()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
