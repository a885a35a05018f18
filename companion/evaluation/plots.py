"""The paper's kind of figures: paths with obstacles, the updated reference and the training
points (its Fig. 3 and 4), and the deviation over time."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from companion.evaluation.evaluate import Trace
from companion.figures import save_figure
from companion.mission import Mission

PATH_VARIANTS = ("baseline", "paper", "best")
COLOURS = {"baseline": "tab:red", "paper": "tab:orange", "best": "tab:green",
           "no_predictor": "tab:purple", "no_meta": "tab:brown", "no_relearn": "tab:pink",
           "oracle_paper": "tab:gray", "oracle_best": "tab:olive"}


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def write_figures(traces: Sequence[Trace], directory: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for key in sorted({(t.scenario, t.fc) for t in traces}):
        mine = {t.variant: t for t in traces if (t.scenario, t.fc) == key}
        fig, (ax_path, ax_dev) = plt.subplots(1, 2, figsize=(13, 4.5),
                                              gridspec_kw={"width_ratios": [1.6, 1]})
        any_t = next(iter(mine.values()))
        # north right, east up: the paper's top view (x forward, y left is -east)
        ax_path.plot(any_t.desired[:, 0], any_t.desired[:, 1], "k-", lw=1.5, label="desired")
        for centre, radius in any_t.obstacles:
            ax_path.add_patch(Circle((centre[0], centre[1]), radius, color="red", alpha=0.25))
        for v in PATH_VARIANTS:
            t = mine.get(v)
            if t is None:
                continue
            ax_path.plot(t.p[:, 0], t.p[:, 1], color=COLOURS[v], lw=1.2, label=f"{v} path")
            if v != "baseline":
                ax_path.plot(t.r[:, 0], t.r[:, 1], color=COLOURS[v], lw=0.8, ls="--",
                             label=f"{v} reference r")
            if t.training_p is not None and v == "paper":
                ax_path.plot(t.training_p[:, 0], t.training_p[:, 1], "kx", ms=5,
                             label="paper: last training samples")
        ax_path.set_xlabel("north (m)")
        ax_path.set_ylabel("east (m)")
        ax_path.set_aspect("equal", adjustable="datalim")
        ax_path.legend(fontsize=7, loc="best")
        ax_path.set_title(f"{key[0]} on {key[1]}: paths")
        for v, t in mine.items():
            ax_dev.plot(t.t, 100 * t.dev, color=COLOURS.get(v), lw=1.0, label=v)
        ax_dev.set_xlabel("t (s)")
        ax_dev.set_ylabel("path deviation (cm)")
        ax_dev.set_yscale("symlog", linthresh=1.0)
        ax_dev.legend(fontsize=7, ncol=2)
        ax_dev.set_title("deviation over time")
        written.append(save_figure(fig, directory / f"{_safe(key[0])}_{key[1]}.png"))
    return written




def write_mission_figure(mission: Mission, out: Path) -> Path:
    """The mission's desired path from above and its altitude over time, with obstacles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    traj = mission.trajectory()
    t = np.linspace(0.0, traj.duration, 600)
    p, v, _ = traj.sample(t)
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [1.4, 1]})
    top.plot(p[:, 0], p[:, 1], "k-", lw=1.5, label="desired path")
    top.plot(*traj.position(traj.knots)[:, :2].T, "ko", ms=4, label="waypoints")
    for centre, radius in mission.obstacles_ned():
        top.add_patch(Circle((centre[0], centre[1]), radius, color="red", alpha=0.25))
    top.set_xlabel("north (m)")
    top.set_ylabel("east (m)")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(fontsize=8)
    top.set_title(f"{mission.name}: {traj.duration:.1f} s, end action {mission.end_action}")
    side.plot(t, -p[:, 2], label="altitude (m)")
    side.plot(t, np.linalg.norm(v, axis=1), label="speed (m/s)")
    side.set_xlabel("t (s)")
    side.legend(fontsize=8)
    return save_figure(fig, out)
