"""The figures a drone engineer reads: maps north up / east right with the mission's obstacles,
altitude over time, the fault's onset, units on every axis and plain labels (the matplotlib
Figure objects inspected, not pixels)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from matplotlib.text import Annotation

from companion.cli import main
from companion.evaluation.evaluate import Trace
from companion.evaluation.plots import mission_figure, scenario_figure, write_figures
from companion.faultnames import describe, describe_all, first_onset_s, scenario_path
from companion.flight.flightlog import (
    FlightLog,
    header_obstacles,
    header_onset_s,
    mission_header,
    read_log,
)
from companion.flight.report import comparison_figure, report_figure, write_report
from companion.mission import Mission, load_mission
from companion.tracker import Command, Phase
from sitl.faults import (
    FAULT_KINDS,
    AttitudeBias,
    EstimateBias,
    ImuRotation,
    ThrustLoss,
    Wind,
    load_scenario,
)

ROOT = Path(__file__).resolve().parents[1]
SLALOM = ROOT / "missions" / "paper-slalom.yaml"
EAST_M = 0.05  # the synthetic flights fly this far east of the path


def _legend(ax: Axes) -> list[str]:
    legend = ax.get_legend()
    assert legend is not None, ax.get_title()
    return [t.get_text() for t in legend.get_texts()]


def _x(line: Line2D) -> np.ndarray:
    return np.asarray(line.get_xdata(), dtype=float)


def _y(line: Line2D) -> np.ndarray:
    return np.asarray(line.get_ydata(), dtype=float)


def _onset_lines(ax: Axes) -> list[float]:
    """x of the vertical lines (axvline: two equal x) labelled as the fault's onset."""
    return [float(_x(line)[0]) for line in ax.get_lines()
            if str(line.get_label()).startswith("fault onset")]


def _assert_map(ax: Axes) -> None:
    assert ax.get_xlabel() == "east (m)"
    assert ax.get_ylabel() == "north (m)"
    assert ax.get_aspect() == 1.0  # one metre as long north as east


def _circles(ax: Axes) -> list[tuple[tuple[float, float], float]]:
    return [((float(p.center[0]), float(p.center[1])), float(p.radius)) for p in ax.patches
            if isinstance(p, Circle)]


def _write_log(path: Path, mission: Mission, method: str, meta: dict[str, str]) -> Path:
    """A flight log written by the companion's FlightLog: the mission's trajectory flown
    EAST_M east of the path and 0.1 m low, at 50 Hz."""
    traj = mission.trajectory()
    dt = 0.02
    log = FlightLog(path, {"vehicle": "hummingbird", "mission": mission.name, "method": method,
                           "fault": "f2star-midflight", "rate_hz": "50", **meta})
    offset = np.array([0.0, EAST_M, 0.1])
    nan = np.full(3, np.nan)
    for k in range(int(traj.duration / dt)):
        t = k * dt
        pd, vd, _ = traj.sample(np.array([t + dt]))
        p = traj.position(t) + offset
        cmd = Command(t=t, r=pd[0] - offset, r_v=vd[0], p_d=pd[0], v_d=vd[0], c=-offset,
                      d=-offset, prediction=nan, validation=pd[0], valid=True,
                      relearn_due=False, fallback=False, phase=Phase.CORRECTING)
        log.step(cmd, p, vd[0], relearned=k == 100, step_ms=0.1, late_ms=0.0, latency_ms=1.0)
    log.close()
    return path


@pytest.fixture
def slalom() -> Mission:
    return load_mission(SLALOM)


def test_mission_figure_is_a_map_north_up_east_right_with_the_obstacles(slalom: Mission) -> None:
    """The desired path is drawn east across, north up, with the three obstacles at (east, north)."""
    fig = mission_figure(slalom)
    top, side, speed = fig.axes
    _assert_map(top)
    path = next(line for line in top.get_lines() if line.get_label() == "desired path")
    traj = slalom.trajectory()
    end = traj.position(traj.duration)
    assert _x(path)[-1] == pytest.approx(end[1])
    assert _y(path)[-1] == pytest.approx(end[0])
    want = sorted(((float(c[1]), float(c[0])), r) for c, r in slalom.obstacles_ned())
    assert sorted(_circles(top)) == want
    assert len(want) == 3
    assert "obstacle" in _legend(top)
    assert side.get_xlabel() == "mission time (s)"
    assert side.get_ylabel() == "altitude above home (m)"
    assert speed.get_ylabel() == "speed (m/s)"
    altitude = next(line for line in side.get_lines() if line.get_label() == "altitude above home")
    assert np.allclose(_y(altitude), 1.0)  # start z = -1 m NED


def test_the_map_shows_which_way_the_square_is_flown() -> None:
    """The square goes north first, then east: clockwise on a north-up map, as the arrows say."""
    top = mission_figure(load_mission(ROOT / "missions" / "square.yaml")).axes[0]
    arrows = [(a.xyann, a.xy) for a in top.texts if isinstance(a, Annotation)]
    assert arrows
    (e0, n0), (e1, n1) = arrows[0]
    assert n1 > n0  # north (up) first
    assert abs(e1 - e0) < 1e-9
    (e0, n0), (e1, n1) = next(a for a in arrows if a[0][1] > 3.9)  # along the north edge
    assert e1 > e0  # then east (right)


def test_report_figure_map_altitude_deviation_and_onset(tmp_path: Path, slalom: Mission) -> None:
    """A flight log becomes a map, an altitude panel and a deviation panel in cm, titled with the
    fault in words, the onset at its mission time (autopilot clock 23.5 s - 20 s at the start)."""
    meta = {**mission_header(slalom, 20.0), "fault_onset_s": "23.5",
            "fault_description": "rotor 4 (rear-right) at 60 % thrust from 23.5 s"}
    path = _write_log(tmp_path / "flight.csv", slalom, "best", meta)
    fig = report_figure(path)
    top, alt, dev = fig.axes
    _assert_map(top)
    assert "rotor 4 (rear-right) at 60 % thrust" in top.get_title()
    assert "best (learned)" in top.get_title()
    assert "F2" not in top.get_title()
    assert "star" not in top.get_title()
    labels = _legend(top)
    assert "predicted position (under the setpoint sent)" in labels
    assert not any("validation" in label for label in labels)
    flown = next(line for line in top.get_lines() if line.get_label() == "flown")
    assert np.allclose(_x(flown) - EAST_M,  # east across: p_y
                       read_log(path)[1]["pd_y"], atol=0.05)
    assert sorted(_circles(top)) == sorted(((float(c[1]), float(c[0])), r)
                                           for c, r in slalom.obstacles_ned())
    assert alt.get_ylabel() == "altitude above home (m)"
    assert alt.get_xlabel() == dev.get_xlabel() == "mission time (s)"
    flown_alt = next(line for line in alt.get_lines() if line.get_label() == "flown")
    assert np.allclose(_y(flown_alt), 0.9)  # 0.1 m below 1 m
    assert dev.get_ylabel() == "distance from the path (cm)"
    deviation = next(line for line in dev.get_lines() if line.get_label() == "flown")
    assert np.allclose(_y(deviation), 100 * np.hypot(EAST_M, 0.1))
    assert "flown: relearned model installed" in _legend(dev)
    assert _onset_lines(alt) == _onset_lines(dev) == [pytest.approx(3.5)]
    out = write_report(path, tmp_path / "flight.png")
    assert out.stat().st_size > 10_000


def test_report_says_a_fault_on_before_the_mission_and_knows_none_unsaid(tmp_path: Path,
                                                                          slalom: Mission) -> None:
    """Onset before mission time 0: a legend line, no mark; a log without onset: neither."""
    before = _write_log(tmp_path / "before.csv", slalom, "none",
                        {**mission_header(slalom, 20.0), "fault_onset_s": "4"})
    _, alt, dev = report_figure(before).axes
    assert _onset_lines(alt) == []
    assert "fault on before the mission: since 16.0 s before its start" in _legend(alt)
    assert not any("fault" in label for label in _legend(dev))  # said once
    older = _write_log(tmp_path / "older.csv", slalom, "none", {})  # no header of this issue
    top, alt, dev = report_figure(older).axes
    assert _onset_lines(dev) == []
    assert not any("fault" in label for label in _legend(dev))
    assert _circles(top) == []  # the log does not say: nothing is made up
    assert "fault f2star-midflight" in top.get_title()  # the log's own label, as given


def test_comparison_figure_draws_each_method_and_the_obstacles_once(tmp_path: Path,
                                                                    slalom: Mission) -> None:
    meta = mission_header(slalom, 20.0)
    logs = [_write_log(tmp_path / f"{m}.csv", slalom, m, meta) for m in ("none", "rule", "best")]
    top, alt, dev = comparison_figure(logs).axes
    _assert_map(top)
    assert {"uncorrected", "non-learned rule", "best (learned)"} <= set(_legend(top))
    assert len(_circles(top)) == len(slalom.obstacles)
    assert {"uncorrected", "non-learned rule", "best (learned)", "desired"} <= set(_legend(alt))
    assert dev.get_ylabel() == "distance from the path (cm)"
    assert dev.get_legend() is None  # the map's legend gives the colours
    assert _onset_lines(dev) == []  # the logs say no onset


def test_comparison_places_each_flights_onset_on_its_own_clock(tmp_path: Path,
                                                               slalom: Mission) -> None:
    """One SITL, flights one after another: the onset (autopilot 24 s) falls 4 s into the
    first mission (started at 20 s) and long before the second (started at 60 s)."""
    logs = [_write_log(tmp_path / f"{m}.csv", slalom, m,
                       {**mission_header(slalom, t0), "fault_onset_s": "24"})
            for m, t0 in (("none", 20.0), ("best", 60.0))]
    _, alt, dev = comparison_figure(logs).axes
    assert _onset_lines(dev) == [pytest.approx(4.0)]
    assert "fault onset (uncorrected) at 4.0 s" in _legend(alt)
    before = [_write_log(tmp_path / f"b{m}.csv", slalom, m,
                         {**mission_header(slalom, t0), "fault_onset_s": "4"})
              for m, t0 in (("none", 20.0), ("best", 60.0))]
    _, alt, dev = comparison_figure(before).axes
    assert _onset_lines(alt) == []
    assert "fault on before every mission (since 16.0 s or more before its start)" in _legend(alt)


def test_bad_obstacles_header_is_named() -> None:
    with pytest.raises(ValueError, match="flight log header `obstacles: "):
        header_obstacles({"obstacles": "[[1, 2]]"})


def _trace(variant: str, faults: tuple[ThrustLoss, ...], mission: Mission) -> Trace:
    traj = mission.trajectory()
    t = np.linspace(0.0, traj.duration, 200)
    p = traj.position(t)
    return Trace("F2*-at-4s", "px4", variant, t, p, p, np.full(len(t), 0.01), None,
                 traj.position(np.linspace(0.0, traj.duration, 400)),
                 tuple(mission.obstacles_ned()), faults)


def test_evaluator_figure_names_the_fault_and_marks_its_onset(tmp_path: Path,
                                                              slalom: Mission) -> None:
    faults = (ThrustLoss.paper(4, 0.6, onset_s=4.0),)
    traces = [_trace(v, faults, slalom) for v in ("baseline", "paper", "best")]
    fig = scenario_figure(traces)
    assert isinstance(fig, Figure)
    top, alt, dev = fig.axes
    _assert_map(top)
    assert top.get_title().startswith("rotor 4 (rear-right) at 60 % thrust from 4 s")
    assert "uncorrected: flown" in _legend(top)
    assert "paper's method: position setpoint sent" in _legend(top)
    assert len(_circles(top)) == 3
    assert alt.get_ylabel() == "altitude above home (m)"
    assert dev.get_ylabel() == "distance from the path (cm)"
    assert _onset_lines(alt) == _onset_lines(dev) == [pytest.approx(4.0)]
    written = write_figures(traces, tmp_path)
    assert [p.name for p in written] == ["F2_-at-4s_px4.png"]


def test_every_fault_kind_has_words() -> None:
    """Each kind of fault is said in words, not by its kind's name (a contract over FAULT_KINDS)."""
    examples = {"thrust_loss": ThrustLoss.paper(2, 0.7), "attitude_bias": AttitudeBias(roll_rad=-0.14),
                "wind": Wind(east_m_s=2.0, gust_m_s=1.0), "imu_rotation": ImuRotation(roll_deg=-8),
                "estimate_bias": EstimateBias(north_m=1.0)}
    assert set(examples) == set(FAULT_KINDS)
    words = {k: describe(f) for k, f in examples.items()}
    assert words["thrust_loss"] == "rotor 3 (front-left) at 70 % thrust"  # the paper's F1*
    assert words["attitude_bias"] == "attitude command biased roll -0.14 rad"
    assert words["wind"] == "wind 2.0 m/s from the west, gusts 1 m/s RMS"  # blowing east
    assert words["imu_rotation"].startswith("IMU mounted -8 deg roll")
    assert words["estimate_bias"].startswith("position estimate off by +1 m north")
    assert describe(ThrustLoss(rotor=4, efficiency=0.6, ramp_s=5.0)) == \
        "rotor 4 (rear-right) at 60 % thrust, ramping over 5 s"
    assert describe_all([]) == "no fault"


def test_scenarios_by_short_name() -> None:
    """`f2star-midflight` is params/scenarios/f2star-midflight.yaml; a wrong name lists them."""
    path = scenario_path("f2star-midflight")
    assert path == ROOT / "params" / "scenarios" / "f2star-midflight.yaml"
    faults = load_scenario("f2star-midflight")  # the SITL's loader takes the name too
    assert first_onset_s(faults) == 4.0
    assert describe_all(faults) == "rotor 4 (rear-right) at 60 % thrust from 4 s"
    with pytest.raises(FileNotFoundError, match=r"no scenario named 'f9star'.*f1star"):
        scenario_path("f9star")


@pytest.mark.parametrize(("args", "message"), [
    (("--instance", "10"), "--instance 10: its MAVSDK port 14550"),
    (("--instance", "254"), "--instance 254: must lie in 0..253"),
    (("--scenario", "f9star"), "no scenario named 'f9star'"),
    (("--methods", "none,magic"), "--methods: unknown magic"),
])
def test_demo_refuses_bad_arguments_before_starting_anything(
        args: tuple[str, ...], message: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The flags reach the demo, which names what is wrong before a SITL is started."""
    assert main(["demo", "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert not (tmp_path / "logs").exists()


@pytest.mark.mavlink
def test_demo_on_another_instance_with_a_scenario_by_name(tmp_path: Path) -> None:
    """`companion demo --instance 77 --scenario f2star-midflight --methods none`: one flight on
    SITL instance 77 (MAVSDK port 14617), the fault in words and its onset in the log, the
    flight's figure and the comparison written. 77 - 40 and 77 + 40 are no test's instances:
    PX4's ports give instance i + 40 the MAVSDK port of instance i's offboard link."""
    res = subprocess.run([sys.executable, "-m", "companion", "demo", "--instance", "77",
                          "--scenario", "f2star-midflight", "--methods", "none", "--speed", "2",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=280,
                         check=False)
    print(res.stdout)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "starting the bundled SITL instance 77" in res.stdout
    assert "track cm (track_err_cm): the distance from the vehicle to where the trajectory " \
        "puts it" in res.stdout
    log = tmp_path / "logs" / "hummingbird_paper-slalom_none_f2star-midflight.csv"
    meta, _ = read_log(log)
    assert meta["fault_description"] == \
        "rotor 4 (rear-right) at 60 % thrust from 4 s after the SITL started"
    assert meta["fault_onset_s"] == "4"
    onset = header_onset_s(meta)
    assert onset is not None  # the autopilot's time at the mission's start was known
    print(f"onset on the mission's clock: {onset:.2f} s")
    assert (tmp_path / "hummingbird_paper-slalom_none_f2star-midflight.png").stat().st_size > 10_000
    assert (tmp_path / "paper-slalom_f2star-midflight_comparison.png").stat().st_size > 10_000
