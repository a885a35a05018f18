"""Datasets: the SITL batch mode flies every training reference under every training fault.

A dataset directory holds `data.npz` (per-step arrays of all flights, concatenated) and
`meta.json` (dt, tasks with their faults, controller profile, vehicle, seed, code revision).
Arrays, S samples over F flights, NED, SI units:
  flight_offsets (F+1,)  sample range of flight f: [offsets[f], offsets[f+1])
  flight_task    (F,)    task index of flight f
  t (S,) s; p, v (S,3) m, m/s; q (S,4) attitude [w,x,y,z]; w (S,3) body rates rad/s
  sp, sp_v (S,3)         setpoint sent at step k (it targets k+1); NaN on a flight's last step
  ref_p, ref_v, ref_a    the desired trajectory at k+1 (sp without the perturbation)
"""

from __future__ import annotations

import datetime as dt_
import json
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from companion.bounded import BoundError, check_zip, read_json
from companion.learning.airframes import AirframeDistribution, load_distribution
from companion.learning.features import FeatureSet, flight_samples
from companion.learning.tasks import Task, listed_tasks, random_tasks
from companion.learning.training_sets import FlightPlan, TrajectorySet
from mtcommon.data import data_path
from mtcommon.yamlio import ParamsError, load_located
from sitl.batch import Setpoints, fly, make_engine
from sitl.engine import Engine
from sitl.estimate import parse_estimate
from sitl.faults import Fault
from sitl.fcparams import FCProfile, load_fc
from sitl.vehicle import Vehicle, load_vehicle

Array = npt.NDArray[np.float64]
FORMAT = "meta-tracking-dataset"
VERSION = 1
# A dataset may come from elsewhere: data.npz is refused from its zip directory if it would
# inflate past MAX_DATA_BYTES (a generated one is tens of MB) or a member over 16 MiB by more
# than MAX_DATA_RATIO (float samples deflate 1.1-3-fold); meta.json is bounded like any JSON.
MAX_DATA_BYTES = 1024 * 1024 * 1024
MAX_DATA_RATIO = 200.0
MAX_META_BYTES, MAX_META_DEPTH = 16 * 1024 * 1024, 32
PER_SAMPLE = ("t", "p", "v", "q", "w", "sp", "sp_v", "ref_p", "ref_v", "ref_a")
WIDTH = {"t": 0, "p": 3, "v": 3, "q": 4, "w": 3, "sp": 3, "sp_v": 3, "ref_p": 3, "ref_v": 3,
         "ref_a": 3}


class DatasetError(ValueError):
    """A dataset is missing, corrupt or inconsistent; the message says what and where."""


@dataclass(frozen=True)
class DatasetSpec:
    name: str
    vehicle: str
    fc: str
    setpoint_rate_hz: float
    seed: int
    trajectories: TrajectorySet
    tasks: list[Task]
    source: Path
    # estimate profiles the flights are recorded through (each flight draws one): the samples
    # are then the estimate as a vehicle records it, not the truth
    estimates: tuple[str, ...] = ("ideal",)
    # vehicles and controller gains drawn per task (None: every task flies `vehicle` on `fc`)
    distribution: AirframeDistribution | None = None


def load_spec(path: str | Path, root: Path | None = None) -> DatasetSpec:
    doc = load_located(path)
    d = doc.mapping("name", "vehicle", "fc", "setpoint_rate_hz", "trajectories")
    if ("tasks" in d) == ("random_tasks" in d):
        raise ParamsError(f"{doc.path}: give exactly one of tasks (a list) or random_tasks")
    # `missions/training/x.yaml` where the locator finds the shipped missions (or under `root`)
    traj_path = Path(d["trajectories"])
    traj = TrajectorySet(root / traj_path if root is not None and not traj_path.is_absolute()
                         else data_path(traj_path))
    tasks = listed_tasks(doc) if "tasks" in d else random_tasks(doc)
    estimates = d.get("estimates", ["ideal"])
    if not isinstance(estimates, list) or not estimates:
        raise ParamsError(f"{doc.where('estimates')}: expected a list of estimate profiles "
                          "(ideal, mocap, vision, gnss or files)")
    for i, name in enumerate(estimates):
        try:
            parse_estimate(str(name))
        except ParamsError as exc:
            raise ParamsError(f"{doc.where('estimates', i)}: {exc}") from None
    return DatasetSpec(str(d["name"]), str(d["vehicle"]), str(d["fc"]),
                       float(d["setpoint_rate_hz"]), int(d.get("seed", 0)), traj, tasks,
                       Path(path), tuple(str(e) for e in estimates), load_distribution(doc))


def code_revision() -> str:
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True,
                             text=True, check=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, check=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("-dirty" if dirty else "")


@dataclass
class Dataset:
    arrays: dict[str, Array]
    meta: dict[str, Any]
    cleaning: list[str] = field(default_factory=list)  # what was dropped on load, and why

    @property
    def dt(self) -> float:
        return float(self.meta["dt"])

    @property
    def task_names(self) -> list[str]:
        return [t["name"] for t in self.meta["tasks"]]

    @property
    def n_flights(self) -> int:
        return len(self.arrays["flight_task"])

    def flight(self, f: int) -> dict[str, Array]:
        a, b = self.arrays["flight_offsets"][f], self.arrays["flight_offsets"][f + 1]
        return {k: self.arrays[k][a:b] for k in PER_SAMPLE}

    def samples(self, fs: FeatureSet) -> list[list[tuple[Array, Array]]]:
        """Per task, per flight: (x, y) of every valid step; rows with NaN are dropped and
        reported in `cleaning` (never silently used)."""
        out: list[list[tuple[Array, Array]]] = [[] for _ in self.task_names]
        for f in range(self.n_flights):
            fl = self.flight(f)
            x, y = flight_samples(fs, fl["p"], fl["v"], fl["sp"], fl["sp_v"], fl["ref_a"], self.dt)
            ok = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
            if not ok.all():
                task = self.task_names[int(self.arrays["flight_task"][f])]
                self.cleaning.append(f"flight {f} (task {task}): dropped {int((~ok).sum())} of "
                                     f"{ok.size} samples with NaN or infinite values")
            out[int(self.arrays["flight_task"][f])].append((x[ok], y[ok]))
        return out

    def save(self, directory: str | Path) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(d / "data.npz", **cast(dict[str, Any], self.arrays))
        (d / "meta.json").write_text(json.dumps(self.meta, indent=2) + "\n")
        return d


def load_dataset(directory: str | Path) -> Dataset:
    d = Path(directory)
    for name in ("data.npz", "meta.json"):
        if not (d / name).is_file():
            raise DatasetError(f"{d}: missing {name} (not a dataset directory?)")
    try:
        meta = read_json(d / "meta.json", max_bytes=MAX_META_BYTES, max_depth=MAX_META_DEPTH)
        check_zip(d / "data.npz", max_total_bytes=MAX_DATA_BYTES, max_ratio=MAX_DATA_RATIO,
                  max_members=4 * len(PER_SAMPLE), ratio_from_bytes=16 << 20)
    except BoundError as exc:
        raise DatasetError(str(exc)) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise DatasetError(f"{d / 'meta.json'}: not a {FORMAT} version {VERSION} file")
    try:
        with np.load(d / "data.npz", allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except Exception as exc:  # a damaged zip raises many kinds
        raise DatasetError(f"{d / 'data.npz'}: cannot read: {exc}") from None
    for key in ("flight_offsets", "flight_task", *PER_SAMPLE):
        if key not in arrays:
            raise DatasetError(f"{d / 'data.npz'}: missing array {key!r}")
    offsets, task = arrays["flight_offsets"], arrays["flight_task"]
    n_tasks = len(meta.get("tasks", []))
    if len(offsets) != len(task) + 1 or offsets[0] != 0 or (np.diff(offsets) < 0).any():
        raise DatasetError(f"{d}: flight_offsets do not describe {len(task)} flights")
    if len(task) and (task.min() < 0 or task.max() >= n_tasks):
        raise DatasetError(f"{d}: flight_task refers to tasks outside the {n_tasks} in meta.json")
    n = int(offsets[-1])
    for key in PER_SAMPLE:
        want = (n,) if WIDTH[key] == 0 else (n, WIDTH[key])
        if arrays[key].shape != want:
            raise DatasetError(f"{d / 'data.npz'}: {key} has shape {arrays[key].shape}, "
                               f"expected {want} (arrays of different lengths)")
        arrays[key] = arrays[key].astype(np.float64)
    if not 0 < float(meta.get("dt", 0)) < 1:
        raise DatasetError(f"{d / 'meta.json'}: dt {meta.get('dt')!r} is not a setpoint period")
    return Dataset(arrays, meta)


def _setpoints(plans: list[FlightPlan], period: float, n_steps: int) -> dict[str, Array]:
    """Per step k and flight: the setpoint (targets t_{k+1}) and the unperturbed reference."""
    t_next = (np.arange(n_steps, dtype=np.float64) + 1.0) * period
    shape = (n_steps, len(plans), 3)
    out = {k: np.empty(shape) for k in ("sp", "sp_v", "ref_p", "ref_v", "ref_a")}
    for f, plan in enumerate(plans):
        p, v, a = plan.trajectory.sample(t_next)
        out["ref_p"][:, f], out["ref_v"][:, f], out["ref_a"][:, f] = p, v, a
        if plan.perturbation is not None:
            d, dd = plan.perturbation.offset(t_next)
            p, v = p + d, v + dd
        out["sp"][:, f], out["sp_v"][:, f] = p, v
    return out


def _draw_estimates(spec: DatasetSpec, engine: Engine,
                    entropy: tuple[int, ...]) -> npt.NDArray[np.int64] | None:
    """Each flight's estimate profile (index into spec.estimates), drawn from the seed; None
    when every flight records the truth."""
    profiles = [parse_estimate(e) for e in spec.estimates]
    if all(p.ideal for p in profiles):
        return None
    rng = np.random.default_rng([*entropy, 0xE57])
    drawn = rng.integers(0, len(profiles), engine.n)
    for f, j in enumerate(drawn):
        if not profiles[j].ideal:
            engine.set_estimate(profiles[j], rows=[f], seed=int(rng.integers(0, 2**40)))
    return drawn.astype(np.int64)


@dataclass(frozen=True)
class _Group:
    """Flights flown in one batch: on one vehicle and controller."""

    vehicle: Vehicle
    fc: FCProfile
    flights: list[int]  # indices into the dataset's flights
    entropy: tuple[int, ...]  # of the estimate draws


def _fly_group(spec: DatasetSpec, plans: list[FlightPlan], faults: list[tuple[Fault, ...]],
               group: _Group) -> tuple[list[dict[str, Array]], npt.NDArray[np.int64] | None, float]:
    """One batch of flights on one vehicle and controller: per flight its recorded arrays,
    each flight's estimate profile (None: all the truth), and the physics rate (Hz)."""
    period = 1.0 / spec.setpoint_rate_hz
    lengths = [round(p.duration / period) + 1 for p in plans]  # samples per flight
    n_steps = max(lengths) - 1
    starts = np.array([p.trajectory.position(0.0) for p in plans])
    engine = make_engine(faults, vehicle=group.vehicle, fc=group.fc, start=starts)
    engine.velocity[:] = np.array([p.start_velocity for p in plans])
    drawn = _draw_estimates(spec, engine, group.entropy)
    sp = _setpoints(plans, period, n_steps)

    def steer(k: int, _engine: Engine) -> Setpoints:
        return Setpoints(position=sp["sp"][k], velocity=sp["sp_v"][k])

    h = fly(engine, steer, duration_s=n_steps * period, setpoint_rate_hz=spec.setpoint_rate_hz)
    nan3 = np.full((1, 3), np.nan)
    p_rec, v_rec, q_rec = h.position, h.velocity, h.quaternion
    if drawn is not None:  # as the vehicle records it: its estimator's output
        assert h.estimate_position is not None
        assert h.estimate_velocity is not None
        assert h.estimate_quaternion is not None
        p_rec, v_rec, q_rec = h.estimate_position, h.estimate_velocity, h.estimate_quaternion
    flights = []
    for f, n in enumerate(lengths):
        rec = {"t": h.t[:n], "p": p_rec[:n, f], "v": v_rec[:n, f], "q": q_rec[:n, f],
               "w": h.body_rates[:n, f]}
        for key in ("sp", "sp_v", "ref_p", "ref_v", "ref_a"):
            rec[key] = np.vstack([sp[key][: n - 1, f], nan3])
        flights.append(rec)
    return flights, drawn, engine.physics_rate_hz


def generate(spec: DatasetSpec, *, fc: str | None = None, vehicle: str | None = None,
             seed: int | None = None) -> Dataset:
    """Fly every task's flights, in one batch per vehicle (one batch without an airframe
    distribution); return the dataset (not yet saved)."""
    seed = spec.seed if seed is None else seed
    rng = np.random.default_rng(seed)
    plans: list[FlightPlan] = []
    owner: list[int] = []
    for i in range(len(spec.tasks)):
        for plan in spec.trajectories.plans(rng):
            plans.append(plan)
            owner.append(i)
    period = 1.0 / spec.setpoint_rate_hz
    base_vehicle, base_fc = load_vehicle(vehicle or spec.vehicle), load_fc(fc or spec.fc)
    dist = spec.distribution
    draws = dist.draws(base_vehicle, base_fc) if dist is not None else []
    groups = ([_Group(base_vehicle, base_fc, list(range(len(plans))), (seed,))] if dist is None
              else [_Group(d.vehicle, d.fc,
                           [f for f in range(len(plans)) if owner[f] % dist.count == j], (seed, j))
                    for j, d in enumerate(draws)])
    recorded: list[dict[str, Array]] = [{} for _ in plans]
    estimate_of = np.zeros(len(plans), dtype=np.int64)
    any_estimates = False
    physics_rate_hz = 0.0
    for g in groups:
        if not g.flights:
            continue
        out, drawn, physics_rate_hz = _fly_group(spec, [plans[f] for f in g.flights],
                                                 [spec.tasks[owner[f]].faults for f in g.flights],
                                                 g)
        for f, rec in zip(g.flights, out, strict=True):
            recorded[f] = rec
        if drawn is not None:
            estimate_of[g.flights] = drawn
            any_estimates = True
    lengths = [len(rec["t"]) for rec in recorded]
    arrays = {k: np.concatenate([rec[k] for rec in recorded]) for k in PER_SAMPLE}
    arrays["flight_offsets"] = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    arrays["flight_task"] = np.array(owner, dtype=np.int64)
    tasks: list[dict[str, Any]] = [{"name": t.name, "faults": t.describe()} for t in spec.tasks]
    if dist is not None:
        for i, t in enumerate(tasks):
            t["airframe"] = i % dist.count
    meta = {
        "format": FORMAT, "version": VERSION, "name": spec.name, "dt": period,
        "setpoint_rate_hz": spec.setpoint_rate_hz, "vehicle": vehicle or spec.vehicle,
        "fc": fc or spec.fc, "seed": seed, "code_revision": code_revision(),
        "created": dt_.datetime.now(dt_.UTC).isoformat(timespec="seconds"),
        "spec": str(spec.source), "trajectories": spec.trajectories.name,
        "physics_rate_hz": physics_rate_hz, "flights": len(plans),
        "simulated_s": float(sum(p.duration for p in plans)),
        "tasks": tasks,
        "estimates": list(spec.estimates),
    }
    if dist is not None:  # what each drawn vehicle was, for the model's provenance
        meta["airframes"] = [{"vehicle": d.vehicle.name, "fc": d.fc.name, "drawn": d.values}
                             for d in draws]
    if any_estimates:
        arrays["flight_estimate"] = estimate_of
    return Dataset(arrays, meta)
