"""`companion report LOG`: a flight's summary and its figure (map, altitude, distance from the
path), and the demo's figure of several flights of one mission side by side."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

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
from companion.flight.flightlog import header_obstacles, header_onset_s, read_log

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

Array = np.ndarray

# What the summary's and the demo table's columns mean (printed under them).
LEGEND = (
    "avg/max dev cm (avg_dev_cm, max_dev_cm): the distance from the vehicle to the closest "
    "point of the desired path (the paper's deviation), mean and max over the mission",
    "track cm (track_err_cm): the distance from the vehicle to where the trajectory puts it at "
    "that moment, |p(k+1) - p_d(k+1)|, mean (sees lag along the path, which dev does not)",
    "relearns: relearned models installed in flight; jitter p99 ms: the 99th percentile of "
    "|setpoint period - nominal|, wall clock",
)


@dataclass(frozen=True)
class Flight:
    """One flight log, as its figures need it (SI, NED; t: mission time, s)."""

    meta: dict[str, str]
    t: Array
    p: Array
    pd: Array  # p_d(k+1): desired at t + dt
    r: Array
    val: Array  # p~_r(k+1), the position predicted under the setpoint sent
    dev_m: Array
    relearn: Array
    dt: float

    @property
    def method(self) -> str:
        return self.meta.get("method", "?")

    @property
    def fault(self) -> str:
        """The fault in words when the log says (the demo does), else its label."""
        label = self.meta.get("fault", "none")
        return self.meta.get("fault_description") or ("no fault" if label == "none"
                                                      else f"fault {label}")


def load_flight(path: Path) -> Flight:
    meta, c = read_log(path)

    def vec(name: str) -> Array:
        return np.stack([c[f"{name}_x"], c[f"{name}_y"], c[f"{name}_z"]], axis=1)

    rate = float(meta.get("rate_hz", "nan"))
    return Flight(meta, c["t"], vec("p"), vec("pd"), vec("r"), vec("val"),
                  np.linalg.norm(vec("d"), axis=1), c["relearn"] > 0,
                  1.0 / rate if rate > 0 else 0.0)


def summary(path: Path) -> dict[str, float]:
    _, c = read_log(path)
    p = np.stack([c["p_x"], c["p_y"], c["p_z"]], axis=1)
    pd = np.stack([c["pd_x"], c["pd_y"], c["pd_z"]], axis=1)
    d = np.linalg.norm(np.stack([c["d_x"], c["d_y"], c["d_z"]], axis=1), axis=1)
    track = np.linalg.norm(p[1:] - pd[:-1], axis=1)  # p(k+1) against p_d(k+1)
    return {"steps": float(len(p)), "avg_dev_cm": 100 * float(np.nanmean(d)),
            "max_dev_cm": 100 * float(np.nanmax(d)), "track_err_cm": 100 * float(np.nanmean(track)),
            "relearns": float(np.nansum(c["relearn"])),
            "step_ms_p99": float(np.nanpercentile(c["step_ms"], 99)),
            "late_ms_p99": float(np.nanpercentile(c["late_ms"], 99)),
            "latency_ms_p50": float(np.nanpercentile(c["latency_ms"], 50)),
            "latency_ms_p99": float(np.nanpercentile(c["latency_ms"], 99))}


def _time_panels(f: Flight, alt_ax: Axes, dev_ax: Axes, *, colour: str, label: str,
                 desired: bool, relearns: bool = True) -> None:
    if desired:
        plot_altitude(alt_ax, f.t + f.dt, f.pd, "k-", lw=1.2, label="desired")
    plot_altitude(alt_ax, f.t, f.p, color=colour, lw=1.1, label=label)
    dev_ax.plot(f.t, 100 * f.dev_m, color=colour, lw=1.0, label=label)
    if relearns and f.relearn.any():
        dev_ax.plot(f.t[f.relearn], 100 * f.dev_m[f.relearn], "x", color=colour, ms=4,
                    label=f"{label}: relearned model installed")


def report_figure(path: Path) -> Figure:
    """One flight: the map (desired, flown, setpoints sent, predicted positions, obstacles), the
    altitude and the distance from the path over mission time, the fault's onset where known."""
    f = load_flight(path)
    s = summary(path)
    fig, (top, alt, dev) = panels([1.5, 1, 1])
    plot_map(top, f.pd, "k-", lw=1.5, label="desired path")
    draw_direction(top, f.pd)
    plot_map(top, f.p, "g-", lw=1.2, label="flown")
    plot_map(top, f.r, "m--", lw=0.8, label="position setpoint sent")
    if np.isfinite(f.val).any():
        plot_map(top, f.val, "b.", ms=2, label="predicted position (under the setpoint sent)")
    plot_map(top, f.p[:1], "go", ms=6, label="start")
    draw_obstacles(top, header_obstacles(f.meta))
    method = METHOD_NAMES.get(f.method, f.method)
    map_axes(top, f"{f.meta.get('mission')}: {method}, {f.fault}\n"
                  f"distance from the path: mean {s['avg_dev_cm']:.1f} cm, "
                  f"max {s['max_dev_cm']:.1f} cm")
    _time_panels(f, alt, dev, colour="g", label="flown", desired=True)
    altitude_axes(alt)
    deviation_axes(dev)
    mark_onset([alt, dev], header_onset_s(f.meta), float(f.t[-1]) if len(f.t) else 0.0)
    for ax in (top, alt, dev):
        ax.legend(fontsize=7, loc="best")
    return fig


def write_report(path: Path, out: Path) -> Path:
    return save_figure(report_figure(path), out)


def comparison_figure(paths: Sequence[Path]) -> Figure:
    """Flights of one mission (the demo's methods): their paths on one map, their altitudes and
    their distances from the path, each method in its colour."""
    flights = [load_flight(p) for p in paths]
    if not flights:
        raise ValueError("comparison_figure: no flight logs given")
    first = flights[0]
    fig, (top, alt, dev) = panels([1.5, 1, 1])
    plot_map(top, first.pd, "k-", lw=1.5, label="desired path")
    draw_direction(top, first.pd)
    draw_obstacles(top, header_obstacles(first.meta))
    for i, f in enumerate(flights):
        colour = COLOURS.get(f.method, f"C{i}")
        label = METHOD_NAMES.get(f.method, f.method)
        plot_map(top, f.p, color=colour, lw=1.1, label=label)
        _time_panels(f, alt, dev, colour=colour, label=label, desired=i == 0, relearns=False)
    map_axes(top, f"{first.meta.get('mission')} under {first.fault}: flown paths")
    altitude_axes(alt)
    deviation_axes(dev)
    _mark_onsets(flights, alt, dev)
    top.legend(fontsize=7, loc="best")  # the methods' colours, the same on every panel
    alt.legend(fontsize=7, loc="best")
    return fig


def _mark_onsets(flights: Sequence[Flight], alt: Axes, dev: Axes) -> None:
    """One SITL serves the demo's flights one after another: the onset, on its clock, falls at
    a different mission time in each; before every mission it is said once."""
    onsets = [header_onset_s(f.meta) for f in flights]
    known = [o for o in onsets if o is not None]
    if known and all(o <= 0.0 for o in known):
        alt.plot([], [], " ", label=f"fault on before every mission (since {-max(known):.1f} s "
                                    "or more before its start)")
        return
    for f, onset in zip(flights, onsets, strict=True):
        mark_onset([alt, dev], onset, float(f.t[-1]) if len(f.t) else 0.0,
                   whose=METHOD_NAMES.get(f.method, f.method),
                   colour=COLOURS.get(f.method, "tab:red"))


def write_comparison(paths: Sequence[Path], out: Path) -> Path:
    return save_figure(comparison_figure(paths), out)
