"""The sim-to-real gap: the same missions, methods and faults flown by the unchanged companion
(`companion fly`, a subprocess) on PX4 SIH and on our SITL, scored on each one's ground truth.

Every flight: boot the autopilot, set the condition's "before take-off" parameters over the GCS
link, fly, set its "from the mission's start" parameters when the companion says it is flying,
stop the autopilot, then score the companion's log against the truth (PX4: the ULog; our SITL:
its --truth-log) and against the estimate it flew on. A flight whose truth never climbed (PX4
SIH's rare phantom take-off: EKF2 believes it flew, the vehicle stayed down) is flown again.
"""

from __future__ import annotations

import contextlib
import math
import statistics
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.evaluation.ulog_truth import TruthScore, UlogError, load_track, newest_ulog, score_on_truth
from companion.flight.flightlog import read_log
from companion.flight.px4sih import RTK_GNSS, GroundStation, Px4Sih, Px4SihError
from companion.flight.sitlproc import SitlProcess
from companion.metrics import path_deviation
from companion.mission import load_mission
from companion.modes import METHOD_CHOICES, fly_estimates

PHANTOM_M = 0.5  # m: a truth that climbed less than this never took off
TRIES = 3
# m: wider than the product's 1 m, which PX4's stock GNSS (estimates decimetres off, faults on)
# trips; a comparison needs the whole flight of each method. Said in the table's header.
CORRIDOR_M = 2.0
SITL_SPEED = 1.0  # real time, as PX4 SIH: at 2x a loaded machine starved its 1 s offboard timeout


@dataclass(frozen=True)
class Condition:
    """A fault as each autopilot offers it. `rotor_efficiency` on rotor 3 (PX4 index 2): PX4
    scales CA_ROTOR2_CT by 1/efficiency (the allocator over-estimates the rotor: to the
    controller a rotor at that efficiency), our SITL sets SIM_THR_EFF3. `imu_x_deg`:
    SENS_BOARD_X_OFF on both (a rotated IMU as the estimator sees it)."""

    name: str
    rotor_efficiency: float = 1.0
    imu_x_deg: float = 0.0
    at_mission_start: bool = True  # else set before take-off

    def params(self, autopilot: str, read: Callable[[str], float]) -> dict[str, float]:
        out: dict[str, float] = {}
        if self.rotor_efficiency != 1.0:
            if autopilot.startswith("px4"):
                out["CA_ROTOR2_CT"] = read("CA_ROTOR2_CT") / self.rotor_efficiency
            else:
                out["SIM_THR_EFF3"] = self.rotor_efficiency
        if self.imu_x_deg:
            out["SENS_BOARD_X_OFF"] = self.imu_x_deg
        return out


CONDITIONS = {c.name: c for c in (
    Condition("no fault"),
    Condition("rotor 3 at 70 %, from the mission's start", rotor_efficiency=0.7),
    Condition("rotor 3 at 70 %, set before take-off", rotor_efficiency=0.7,
              at_mission_start=False),
    Condition("IMU rotated -8 deg, from the mission's start", imu_x_deg=-8.0),
)}
AUTOPILOTS = ("px4-stock", "px4-rtk", "sitl")
# what each autopilot's estimate is like, so that the companion flies the gains tuned under it
# (`fly --estimate`): EKF2 on PX4's stock GNSS, EKF2 on RTK-grade GNSS (about a centimetre,
# correlated: `vision`), our SITL (the truth unless --sitl-args gives it an --estimate).
# Not `px4-sih` for px4-rtk, though that profile is EKF2's error as measured there: the gains
# tuned under it (kp 2, ki 0.1) flew PX4 SIH worse than vision's (kp 3, ki 0.5): best's
# estimate avg 8.1 / 9.0 against 6.4 / 6.3 cm, 3 boots a cell (docs/results/px4-gains-sih.md),
# while our SITL under px4-sih flew the two about alike: the profile has EKF2's error
# statistics but not what PX4's response to these gains depends on
ESTIMATE_OF = {"px4-stock": "gnss", "px4-rtk": "vision", "sitl": "ideal"}
# our SITL's profiles that stand in for an autopilot's estimate fly that autopilot's gains
STANDS_FOR = {"px4-sih": "px4-rtk"}
METHODS = METHOD_CHOICES


@dataclass(frozen=True)
class Flight:
    autopilot: str
    condition: str
    method: str
    truth: TruthScore
    est_avg_dev_cm: float
    est_max_dev_cm: float
    relearns: int
    home_z_m: float  # where home lay in the autopilot's local frame
    failed: str = ""  # why no flight of this cell was believed (then the figures are NaN)


@dataclass
class Autopilot:
    """One boot of PX4 SIH or of our SITL, for one flight."""

    kind: str
    work: Path
    instance: int
    px4_script: Path | None
    sitl_args: Sequence[str] = ()
    _px4: Px4Sih | None = None
    _sitl: SitlProcess | None = None
    booted: int = 0
    truth_csv: Path | None = None  # our SITL's truth log of the current boot

    @property
    def estimate(self) -> str:
        """The estimate the companion is told it flies on: our SITL's `--estimate PROFILE`
        (its profile name, a delay suffix dropped; one that stands for an autopilot's: that
        autopilot's; a profile file: ideal), else the kind's."""
        args = list(self.sitl_args)
        if self.kind == "sitl" and "--estimate" in args[:-1]:
            name = args[args.index("--estimate") + 1].split("@", 1)[0]
            if name in STANDS_FOR:
                return ESTIMATE_OF[STANDS_FOR[name]]
            return name if name in fly_estimates() else "ideal"
        return ESTIMATE_OF[self.kind]

    def start(self, run: int = 0) -> None:
        """Boot it for run `run` of a cell: our SITL draws its estimate's errors from the run
        (the same draw for every method and condition of that run, another for each run:
        the flights pair as the evaluator's runs do), unless --sitl-args gives a seed."""
        if self.kind.startswith("px4"):
            if self.px4_script is None:
                raise Px4SihError("PX4 SIH not found: give --px4-sih or set PX4_SIH")
            self._px4 = Px4Sih(self.px4_script, self.instance, self.work / "px4-sih")
            # fresh every boot: a fault set in one flight must not carry into the next (PX4
            # saves every parameter set; CA_ROTOR2_CT would be scaled twice)
            self._px4.start(fresh=True)
        else:
            self.truth_csv = self.work / f"truth-{self.booted}.csv"
            self._sitl = SitlProcess.start(
                instance=self.instance, speed=SITL_SPEED, fc="px4",
                args=["--truth-log", str(self.truth_csv), *self.sitl_args_for(run)])
        self.booted += 1

    def sitl_args_for(self, run: int) -> list[str]:
        """Our SITL's arguments for run `run`: the user's, and the run's estimate seed."""
        seeded = "--estimate-seed" in self.sitl_args
        return [*self.sitl_args, *(() if seeded else ("--estimate-seed", str(run)))]

    @property
    def url(self) -> str:
        return (self._px4 or self._sitl).mavsdk_url  # type: ignore[union-attr]

    @property
    def time_scale(self) -> float:
        return 1.0 if self._px4 is not None else SITL_SPEED

    def ground(self) -> GroundStation:
        target = self._px4 or self._sitl
        assert target is not None
        return GroundStation(target.gcs_port, target.system_id)

    def stop(self) -> Path:
        """Stop it; the file that holds this boot's truth."""
        if self._px4 is not None:
            self._px4.stop()
            return newest_ulog(self._px4.log_dir)
        assert self._sitl is not None
        assert self.truth_csv is not None
        self._sitl.stop()
        return self.truth_csv


def fly_once(ap: Autopilot, condition: Condition, method: str, mission: Path,
             log_dir: Path, fly_args: Sequence[str] = (), run: int = 0) -> tuple[Path, Path]:
    """One boot, one `companion fly`: its log and the truth file."""
    ap.start(run)
    try:
        with ap.ground() as gcs:
            before = dict(RTK_GNSS) if ap.kind == "px4-rtk" else {}
            fault = condition.params(ap.kind, gcs.get)
            if not condition.at_mission_start:
                before.update(fault)
            if before:
                gcs.set(before)
            cmd = [sys.executable, "-m", "companion", "fly", str(mission), "--url", ap.url,
                   "--fc", "px4", "--method", method, "--log", str(log_dir),
                   "--estimate", ap.estimate,
                   "--speed", f"{ap.time_scale:g}", "--corridor-m", f"{CORRIDOR_M:g}",
                   *(fly_args if method == "best" else ())]
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True)
            assert proc.stdout is not None
            output = []
            for line in proc.stdout:
                output.append(line)
                if condition.at_mission_start and fault and line.startswith("companion: flying"):
                    threading.Thread(target=gcs.set, args=(fault,), daemon=True).start()
            code = proc.wait()
        if code != 0:
            last = output[-1].strip() if output else ""
            raise RuntimeError(f"companion fly exited {code} ({last})\n{''.join(output[-8:])}")
    finally:
        truth = ap.stop()
    logs = sorted(log_dir.glob(f"*_{method}_*.csv"), key=lambda f: f.stat().st_mtime)
    return logs[-1], truth


def score_flight(log: Path, truth_file: Path, mission: Path) -> tuple[TruthScore, float, float,
                                                                      int, float]:
    meta, cols = read_log(log)
    p = np.stack([cols["p_x"], cols["p_y"], cols["p_z"]], axis=1)
    home = np.array([float(x) for x in meta["home_local_ned_m"].split()])
    traj = load_mission(mission).trajectory()
    # the autopilot's own stamp of each sample where it sent one (our SITL's simulated seconds
    # do not follow the wall clock on a loaded machine); else the wall clock, scaled
    clock = cols["fc_time_s"]
    if not np.isfinite(clock).all():
        clock = cols["wall_s"] * float(meta.get("time_scale", "1"))
    truth = score_on_truth(load_track(truth_file), traj, clock, p, home)
    ok = np.isfinite(p).all(axis=1)
    dev = path_deviation(traj, p[ok])
    return (truth, 100 * float(dev.mean()), 100 * float(dev.max()),
            int(np.nansum(cols["relearn"])), float(home[2]))


def compare(autopilots: Sequence[str], conditions: Sequence[str], methods: Sequence[str],
            runs: int, mission: Path, instance: int, px4_script: Path | None,
            sitl_args: Sequence[str] = (), say: Callable[[str], None] = print, *,
            fly_args: Sequence[str] = (), keep: Path | None = None) -> list[Flight]:
    """Every cell's flights. `fly_args` go to `companion fly` of `best` (a `--model`); with
    `keep`, the flight logs and truth files stay there (a dataset of them: `companion dataset
    --from-log`), else in a directory removed at the end."""
    flights: list[Flight] = []
    with contextlib.ExitStack() as stack:
        tmp = str(keep) if keep is not None else \
            stack.enter_context(tempfile.TemporaryDirectory(prefix="px4-compare-"))
        for kind in autopilots:
            ap = Autopilot(kind, Path(tmp) / kind, instance, px4_script, sitl_args)
            for cname in conditions:
                for method in methods:
                    for run in range(runs):
                        work = Path(tmp) / kind / f"{len(flights)}-{run}"
                        flights.append(_believed(ap, CONDITIONS[cname], method, mission, work,
                                                 say, fly_args, run))
    return flights


def _believed(ap: Autopilot, condition: Condition, method: str, mission: Path, work: Path,
              say: Callable[[str], None], fly_args: Sequence[str] = (), run: int = 0) -> Flight:
    why = ""
    for attempt in range(TRIES):
        try:
            log, truth_file = fly_once(ap, condition, method, mission, work / str(attempt),
                                       fly_args, run)
        except (RuntimeError, OSError, IndexError) as exc:  # incl. Px4SihError, FlightError
            why = str(exc).splitlines()[0]
            say(f"{ap.kind} / {condition.name} / {method}: the flight failed ({exc}); again")
            continue
        try:
            truth, est, est_max, relearns, home_z = score_flight(log, truth_file, mission)
        except UlogError as exc:
            why = str(exc)
            say(f"{ap.kind} / {condition.name} / {method}: not scored ({exc}); again")
            continue
        if truth.climbed_m < PHANTOM_M:
            why = f"the truth climbed {truth.climbed_m:.2f} m (a phantom take-off)"
            say(f"{ap.kind} / {condition.name} / {method}: {why}; again")
            continue
        flight = Flight(ap.kind, condition.name, method, truth, est, est_max, relearns, home_z)
        from_home = ("" if math.isnan(truth.avg_dev_from_home_cm) else
                     f" (from the estimated home {truth.avg_dev_from_home_cm:.1f})")
        say(f"{ap.kind} / {condition.name} / {method}: truth {truth.avg_dev_cm:.1f} / "
            f"{truth.max_dev_cm:.1f} cm{from_home}, estimate {est:.1f} / {est_max:.1f} cm (its own error p50 "
            f"{truth.est_error_p50_cm:.1f}), {relearns} "
            f"relearns, home z {home_z:+.2f} m")
        return flight
    say(f"{ap.kind} / {condition.name} / {method}: {TRIES} flights not believed (last: {why})")
    nan = math.nan
    return Flight(ap.kind, condition.name, method, TruthScore(nan, nan, nan, nan, nan, nan, nan),
                  nan, nan, 0, nan, failed=why)


COLUMNS = 5  # per autopilot in the table


def _cm(value: float) -> str:
    """A table cell; "-" where the figure does not exist (from the estimated home on PX4)."""
    return "-" if math.isnan(value) else f"{value:.1f}"


def table(flights: Sequence[Flight], autopilots: Sequence[str]) -> str:
    """Markdown: per condition and method, per autopilot, the median over runs of the truth's
    average / max deviation (cm), the truth's average from the estimated home (the evaluator's
    frame, companion/evaluation/ulog_truth.py TruthScore; "-" on PX4, whose estimate and truth
    frames differ), the estimate's average (cm), the
    estimate's own error (the median over the mission of |estimate - truth|, both from home, cm:
    what no companion flying on the estimate sees, so about a floor under the truth's figures)
    and the relearns."""
    head = "| condition | method | " + " | ".join(
        f"{a} truth avg / max | {a} truth from est. home avg | {a} est avg | "
        f"{a} est error p50 | {a} relearns" for a in autopilots) + " |"
    lines = [head, "|" + "---|" * (2 + COLUMNS * len(autopilots))]
    keys = dict.fromkeys((f.condition, f.method) for f in flights)
    for cond, method in keys:
        cells = []
        for a in autopilots:
            cell = [f for f in flights if (f.condition, f.method, f.autopilot) == (cond, method, a)]
            got = [f for f in cell if not f.failed]
            if not got:
                cells += ["failed: " + cell[0].failed[:60] if cell else ""] + [""] * (COLUMNS - 1)
                continue
            med = statistics.median
            cells += [f"{med(f.truth.avg_dev_cm for f in got):.1f} / "
                      f"{med(f.truth.max_dev_cm for f in got):.1f}",
                      _cm(med(f.truth.avg_dev_from_home_cm for f in got)),
                      f"{med(f.est_avg_dev_cm for f in got):.1f}",
                      f"{med(f.truth.est_error_p50_cm for f in got):.1f}",
                      f"{med(f.relearns for f in got):g}"]
        lines.append(f"| {cond} | {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
