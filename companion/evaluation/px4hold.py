"""A flight ended by Ctrl-C on PX4 SIH, scored on its ULog: what PX4's Hold did, and how still
PX4 itself hovers (docs/px4.md, "Hold and Land take over from the last setpoint's motion").

One fresh boot with RTK-grade GNSS, `companion fly` with rotor 3 weakened from the mission's
start (CA_ROTOR2_CT, a fault set mid-flight), SIGTERM a few seconds into the mission. From the
ULog: PX4's modes after Offboard, how far the truth rose and travelled in the seconds after Hold
began, and, over the settle before the mission (a fixed setpoint), EKF2's velocity against the
truth and the truth's wander.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from companion.evaluation.px4compare import CONDITIONS, ESTIMATE_OF
from companion.evaluation.ulog_truth import newest_ulog, ulog_topics
from companion.flight.px4sih import RTK_GNSS, GroundStation, Px4Sih

Array = npt.NDArray[np.float64]
NAV_OFFBOARD, NAV_LOITER, ARMED = 14, 4, 2  # PX4's vehicle_status nav_state, arming_state
HELD_S = 6.0  # s of Hold scored (and flown before PX4 is stopped)
FAULT = CONDITIONS["rotor 3 at 70 %, from the mission's start"]  # px4-compare's, as PX4 sets it
SETTLE_SCORED_S = (3.0, 9.0)  # s after Offboard began: the settle at the mission's start


@dataclass(frozen=True)
class CtrlCFlight:
    exit_code: int
    output: str
    ulog: Path


@dataclass(frozen=True)
class HoldScore:
    """What the truth did after PX4's Hold began (m), and PX4's modes from then on."""

    rose_m: float  # highest point above the height where Hold began
    travel_m: float  # farthest horizontal distance from where Hold began
    top_m: float  # the truth's highest point above its rest, over the whole flight
    held: bool  # Hold (nav_state LOITER) and armed to the end of the log, after Offboard


@dataclass(frozen=True)
class HoverScore:
    """EKF2 against the truth while the companion held one setpoint (the settle)."""

    velocity_error_cm_s: float  # RMS of |v_EKF2 - v_truth|, horizontal
    wander_cm: float  # RMS of the truth's horizontal distance from its mean


def fly_ctrl_c(script: Path, instance: int, work: Path, method: str = "best",
               after_s: float = 3.0) -> CtrlCFlight:
    """One fresh boot, one `companion fly` ended by SIGTERM `after_s` wall s into the mission."""
    px4 = Px4Sih(script, instance, work / "px4-sih")
    px4.start(fresh=True)
    try:
        with GroundStation(px4.gcs_port, px4.system_id) as gcs:
            gcs.set(dict(RTK_GNSS))
            fault = FAULT.params("px4-rtk", gcs.get)
            mission = Path(__file__).resolve().parents[2] / "missions" / "paper-slalom.yaml"
            proc = subprocess.Popen(
                [sys.executable, "-m", "companion", "fly", str(mission), "--url",
                 px4.mavsdk_url, "--fc", "px4", "--method", method, "--estimate", ESTIMATE_OF["px4-rtk"],
                 "--log", str(work / "log"), "--corridor-m", "2"],
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            assert proc.stdout is not None
            output = []
            for line in proc.stdout:
                output.append(line)
                if line.startswith("companion: flying"):
                    gcs.set(fault)
                    threading.Timer(after_s, proc.send_signal, (signal.SIGTERM,)).start()
            code = proc.wait(timeout=60)
            time.sleep(HELD_S)  # PX4 in Hold, logged
    finally:
        px4.stop()
    return CtrlCFlight(code, "".join(output), newest_ulog(px4.log_dir))


def _series(ulog: Path) -> tuple[dict[str, Array], dict[str, Array], dict[str, Array]]:
    t = ulog_topics(ulog, ["vehicle_status", "vehicle_local_position",
                           "vehicle_local_position_groundtruth"])
    return (t["vehicle_status"], t["vehicle_local_position"],
            t["vehicle_local_position_groundtruth"])


def hold_score(ulog: Path) -> HoldScore | None:
    """How the truth moved after PX4 left Offboard for Hold; None if it never was in Offboard."""
    status, _, truth = _series(ulog)
    nav, t_status = status["nav_state"], status["timestamp"] / 1e6
    offboard = np.flatnonzero(nav == NAV_OFFBOARD)
    if not len(offboard) or offboard[-1] + 1 >= len(nav):
        return None
    after = slice(offboard[-1] + 1, None)
    held = bool((nav[after] == NAV_LOITER).all() and (status["arming_state"][after] == ARMED).all())
    t = truth["timestamp"] / 1e6
    p = np.stack([truth["x"], truth["y"], truth["z"]], axis=1)
    begun = t_status[offboard[-1] + 1]
    w = (t >= begun) & (t <= begun + HELD_S)
    if not w.any():
        return None
    start = p[w][0]
    return HoldScore(rose_m=float(start[2] - p[w, 2].min()),
                     travel_m=float(np.linalg.norm(p[w, :2] - start[:2], axis=1).max()),
                     top_m=float(-p[:, 2].min()), held=held)


def hover_score(ulog: Path) -> HoverScore | None:
    """EKF2's horizontal velocity against the truth's, and the truth's wander, over the settle
    (SETTLE_SCORED_S after Offboard began); None without Offboard."""
    status, est, truth = _series(ulog)
    offboard = status["timestamp"][status["nav_state"] == NAV_OFFBOARD] / 1e6
    if not len(offboard):
        return None
    a, b = offboard[0] + SETTLE_SCORED_S[0], offboard[0] + SETTLE_SCORED_S[1]
    te, tg = est["timestamp"] / 1e6, truth["timestamp"] / 1e6
    we, wg = (te > a) & (te < b), (tg > a) & (tg < b)
    if not we.any() or not wg.any():
        return None
    v_truth = np.stack([np.interp(te[we], tg, truth[k]) for k in ("vx", "vy")], axis=1)
    v_est = np.stack([est["vx"][we], est["vy"][we]], axis=1)
    xy = np.stack([truth["x"][wg], truth["y"][wg]], axis=1)
    return HoverScore(
        velocity_error_cm_s=100 * float(np.sqrt(np.mean(np.sum((v_est - v_truth) ** 2, 1)))),
        wander_cm=100 * float(np.sqrt(np.mean(np.sum((xy - xy.mean(0)) ** 2, 1)))))
