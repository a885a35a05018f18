"""The unchanged companion against the real PX4 autopilot (PX4 SIH), scored on PX4's ground truth.

PX4 SIH runs in real time only: few, short flights. Its telemetry is EKF2's estimate, so every
figure here is taken on the ULog's ground truth, and a flight is believed only if the truth
climbed (about 1 flight in 5 SIH leaves the vehicle on the ground while EKF2 believes it flew:
`companion px4-compare` flies such a flight again). The same flights our SITL flies too, so the
comparison's two halves are both exercised.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.evaluation.px4compare import PHANTOM_M, compare, table
from companion.evaluation.px4hold import fly_ctrl_c, hold_score
from companion.flight.px4sih import find_px4_sih
from companion.learning.dataset import DatasetError
from companion.learning.logdata import dataset_from_logs

pytestmark = pytest.mark.mavlink
ROOT = Path(__file__).resolve().parents[1]
SLALOM = ROOT / "missions" / "paper-slalom.yaml"
WEAK_ROTOR = "rotor 3 at 70 %, set before take-off"


@pytest.mark.serial  # PX4 SIH flies in real time: alone, not beside another worker's flights
def test_best_beats_uncorrected_on_px4_with_a_weak_rotor(tmp_path: Path) -> None:
    """Rotor 3 at 70 % (CA_ROTOR2_CT scaled by 1/0.7: the allocator over-estimates it, which to
    the controller is a rotor at 70 %), set before take-off, RTK-grade GNSS."""
    script = find_px4_sih()
    if script is None:
        pytest.skip("PX4 SIH not found: set PX4_SIH to the px4-sih script (../shared/px4-sih/)")
    flights = compare(["px4-rtk"], [WEAK_ROTOR], ["none", "best"], 1, SLALOM, 9, script,
                      keep=tmp_path)
    print(table(flights, ["px4-rtk"]))
    none, best = flights
    for f in flights:
        assert not f.failed, f.failed
        assert f.truth.align_rms_cm < 10.0  # the companion's log is the ULog's estimate, from home
        # RTK-grade (measured 6-9 cm, 15.4 in CI; PX4's stock GNSS: 28)
        assert f.truth.est_error_p50_cm < 22.0
    # What the companion sees, EKF2's estimate, it corrects: measured 18.4 -> 13.1 cm in CI.
    assert best.est_avg_dev_cm < none.est_avg_dev_cm
    # On the truth one flight each is at the mercy of the boot's GNSS error, which no companion
    # sees (the floor): measured 31.2 against 17.2 cm, and in CI 20.2 against 21.8 with the
    # estimate 7.3 and 14.6 cm off the truth. Never worse than uncorrected by more than that.
    assert best.truth.avg_dev_cm < none.truth.avg_dev_cm + best.truth.est_error_p50_cm
    # the flights kept (--keep) as a dataset of this vehicle, from the companion's logs; PX4's
    # own ULog at its default logger profile holds trajectory_setpoint at 5 Hz: refused, saying so
    ds = dataset_from_logs(sorted(tmp_path.rglob("*.csv")), name="px4")
    assert ds.n_flights >= 2
    assert ds.meta["dt"] == pytest.approx(0.05)
    with pytest.raises(DatasetError, match=r"trajectory_setpoint logged at 5\.0 Hz, under the 20 Hz"):
        dataset_from_logs(sorted(tmp_path.rglob("*.ulg"))[:1], name="px4")


def test_our_sitl_scored_on_its_truth_log_as_px4_on_its_ulog() -> None:
    """The same comparison's SITL half (one flight, real time as PX4): its truth log, aligned
    and scored the same way. The vision estimate puts the truth about a centimetre off what the
    companion saw (measured 3.2 cm median with rotor 3 at 70 %; best 5.5 cm on the truth against
    18.9 uncorrected)."""
    flights = compare(["sitl"], [WEAK_ROTOR], ["best"], 1, SLALOM, 30, None,
                      ["--estimate", "vision"])
    print(table(flights, ["sitl"]))
    (best,) = flights
    assert not best.failed, best.failed
    assert best.truth.align_rms_cm < 5.0
    assert 0.2 < best.truth.est_error_p50_cm < 6.0  # vision: centimetres, never zero
    assert best.truth.climbed_m > 0.8
    assert best.truth.avg_dev_cm < 10.0
    # from the estimated home: the home estimate's error (centimetres under vision) taken out
    assert abs(best.truth.avg_dev_from_home_cm - best.truth.avg_dev_cm) < 6.0


@pytest.mark.serial  # real time, alone, as the test above
def test_ctrl_c_mid_mission_on_px4_holds_where_it_was(tmp_path: Path) -> None:
    """`best` on PX4 SIH (RTK-grade GNSS), rotor 3 weakened from the mission's start (a fault
    set mid-flight, CA_ROTOR2_CT), SIGTERM 3 s into the mission: the companion comes to rest,
    commands Hold and exits 143; PX4 shows Hold, armed, to the end of the log, and on the ULog's
    truth the vehicle rises at most 0.5 m after the Hold began. PX4's Hold takes over from the
    last setpoint's motion: before the rest it rose 2.7 m once in 8 flights (0.1-0.8 m in
    the others), after it 0.0-0.2 m in 9 (docs/px4.md, scripts/px4-ctrl-c)."""
    script = find_px4_sih()
    if script is None:
        pytest.skip("PX4 SIH not found: set PX4_SIH to the px4-sih script (../shared/px4-sih/)")
    why = ""
    for attempt in range(3):  # about 1 boot in 5 is a phantom take-off (the truth never rose)
        flight = fly_ctrl_c(script, 9, tmp_path / str(attempt))
        score = hold_score(flight.ulog)
        if score is not None and score.top_m < PHANTOM_M:
            why = f"a phantom take-off: the truth rose {score.top_m:.2f} m"
            continue
        assert flight.exit_code == 143, flight.output[-800:]
        assert "stopped by a signal mid-flight: commanded Hold" in flight.output
        assert score is not None, "never in Offboard, or the log ends in it"
        print(score)
        assert score.held  # Hold and armed to the end of the log
        assert score.rose_m < 0.5, score
        return
    pytest.fail(f"3 boots, none believed ({why})")
