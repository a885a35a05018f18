"""`companion report LOG`: a summary and the paper's kind of figures from a flight log."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from companion.figures import save_figure
from companion.flight.flightlog import read_log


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


def write_report(path: Path, out: Path) -> Path:
    import matplotlib  # noqa: PLC0415 - figures only when asked for

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    meta, c = read_log(path)
    s = summary(path)
    fig, (top, dev) = plt.subplots(1, 2, figsize=(13, 4.5), gridspec_kw={"width_ratios": [1.6, 1]})
    top.plot(c["pd_x"], c["pd_y"], "k-", lw=1.5, label="desired")
    top.plot(c["p_x"], c["p_y"], "g-", lw=1.2, label="flown")
    top.plot(c["r_x"], c["r_y"], "m--", lw=0.8, label="reference r sent")
    top.plot(c["val_x"], c["val_y"], "b.", ms=2, label="validation prediction")
    top.set_xlabel("north (m)")
    top.set_ylabel("east (m)")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(fontsize=7)
    top.set_title(f"{meta.get('mission')} / {meta.get('method')} / fault {meta.get('fault')}: "
                  f"avg {s['avg_dev_cm']:.2f} cm, max {s['max_dev_cm']:.2f} cm")
    d = np.linalg.norm(np.stack([c["d_x"], c["d_y"], c["d_z"]], axis=1), axis=1)
    dev.plot(c["t"], 100 * d, label="path deviation")
    relearn = c["relearn"] > 0
    dev.plot(c["t"][relearn], 100 * d[relearn], "rx", ms=4, label="relearn")
    dev.set_xlabel("t (s)")
    dev.set_ylabel("cm")
    dev.legend(fontsize=7)
    return save_figure(fig, out)
