"""The unchanged companion against the real PX4 autopilot (PX4 SIH), scored on PX4's ground truth.

PX4 SIH runs in real time only: few, short flights. Its telemetry is EKF2's estimate, so every
figure here is taken on the ULog's ground truth, and a flight is believed only if the truth
climbed (about 1 flight in 5 SIH leaves the vehicle on the ground while EKF2 believes it flew:
such a flight is flown again, at most twice).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.evaluation.ulog_truth import TruthScore, load_ulog, newest_ulog, score_on_truth
from companion.flight.flightlog import read_log
from companion.mission import load_mission
from tests.px4 import RTK_GNSS, Px4Sih, get_param, px4_sih

pytestmark = pytest.mark.mavlink
ROOT = Path(__file__).resolve().parents[1]
SLALOM = ROOT / "missions" / "paper-slalom.yaml"
PHANTOM_M = 0.5  # m: the truth's climb below which the take-off did not happen
TRIES = 3


def fly(px4: Px4Sih, method: str, log_dir: Path) -> Path:
    done = subprocess.run(
        [sys.executable, "-m", "companion", "fly", str(SLALOM), "--url", px4.mavsdk_url,
         "--fc-profile", "px4", "--method", method, "--log", str(log_dir)],
        capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    logs = sorted(log_dir.glob(f"*_{method}_*.csv"), key=lambda f: f.stat().st_mtime)
    return logs[-1]


def score(px4: Px4Sih, log: Path) -> TruthScore:
    meta, cols = read_log(log)
    p = np.stack([cols["p_x"], cols["p_y"], cols["p_z"]], axis=1)
    home = np.array([float(x) for x in meta["home_local_ned_m"].split()])
    return score_on_truth(load_ulog(newest_ulog(px4.log_dir)), load_mission(SLALOM).trajectory(),
                          cols["wall_s"], p, home)


def flown_on_truth(tmp_path: Path, method: str, params: dict[str, float],
                   fresh: bool) -> TruthScore:
    """A fresh PX4 boot (parameters kept unless `fresh`), one flight, its truth score."""
    for attempt in range(TRIES):
        with px4_sih(tmp_path, fresh=fresh and attempt == 0) as px4:
            px4.set_params(params)
            log = fly(px4, method, tmp_path / f"{method}-{attempt}")
        result = score(px4, log)  # the ULog is complete once PX4 stopped
        print(f"{method}: {result}")
        if result.climbed_m > PHANTOM_M:
            return result
    raise AssertionError(f"{TRIES} phantom take-offs in a row: the truth climbed "
                         f"{result.climbed_m:.2f} m")


async def test_best_beats_uncorrected_on_px4_with_a_weak_rotor(tmp_path: Path) -> None:
    """Rotor 3 at 70 % (CA_ROTOR2_CT scaled by 1/0.7: the allocator over-estimates it, which to
    the controller is a rotor at 70 %), set before take-off, RTK-grade GNSS."""
    with px4_sih(tmp_path, fresh=True) as px4:
        ct = get_param(px4, "CA_ROTOR2_CT")
    params = {**RTK_GNSS, "CA_ROTOR2_CT": ct / 0.7}
    none = flown_on_truth(tmp_path, "none", params, fresh=False)
    best = flown_on_truth(tmp_path, "best", params, fresh=False)
    for r in (none, best):
        assert r.align_rms_cm < 10.0  # the companion's log is the ULog's estimate, from home
        assert r.est_error_p50_cm < 15.0  # RTK-grade (measured 6-9 cm; stock GNSS: 28 cm)
    print(f"truth: none {none.avg_dev_cm:.1f} / {none.max_dev_cm:.1f} cm, best "
          f"{best.avg_dev_cm:.1f} / {best.max_dev_cm:.1f} cm")
    assert best.avg_dev_cm < none.avg_dev_cm
