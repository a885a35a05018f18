"""`companion fleet`: N SITL+companion pairs on one machine, flying one mission at once.

Vehicle i is `sitl run --instance k` (system id k+1; PX4's SITL ports: it sends to MAVSDK on
14540+k) and `companion fly --url udpin://0.0.0.0:14540+k --vehicle vehicle-k`, each its own
process, as on N real companion computers. Instance 10 is skipped: its MAVSDK port would be
14550, where every instance sends its ground-station link. The fleet reads each companion's
figures (--json), each SITL's pace (its last line) and reports them per vehicle.

A faults file gives each vehicle its faults, the list cycled when shorter than the fleet:

    vehicles:
      - faults: [{kind: thrust_loss, paper_propeller: 2, efficiency: 0.7}]
      - faults: []
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from companion.flight.fly import FlightError
from companion.flight.sitlproc import Pace, SitlProcess
from companion.missioncheck import load_checked
from mtcommon.yamlio import FileError, ParamsError, load_located
from sitl.faults import Fault, fault_spec, faults_from_located

GCS_PORT = 14550  # where every instance's ground-station link sends (PX4 SITL)
MAVSDK_BASE = 14540


@dataclass(frozen=True)
class FleetConfig:
    n: int
    mission: Path
    faults: tuple[tuple[Fault, ...], ...] = ((),)  # per vehicle, cycled
    method: str = "best"
    fc_profile: str = "px4"  # the SITLs' controller and the companions' gains
    first_instance: int = 1
    speed: float = 1.0  # 1: real time
    out: Path = Path("out/fleet")
    mqtt: str | None = None  # HOST[:PORT]: each companion publishes under its vehicle id
    mqtt_prefix: str = "meta-tracking"
    timeout_s: float | None = None  # per flight (default from the mission's duration)


@dataclass(frozen=True)
class VehicleResult:
    vehicle: str
    instance: int
    faults: str
    exit_code: int
    avg_dev_cm: float
    max_dev_cm: float
    relearns: int
    jitter_ms_p50: float  # |setpoint period - 50 ms|, wall time
    jitter_ms_p99: float
    sitl_factor: float  # simulated / wall seconds over the SITL's run
    sitl_max_lag_ms: float
    sitl_resyncs: int
    companion_cpu: float  # CPU share over the mission (1 = a core)
    sitl_cpu: float  # CPU share over the SITL's run
    error: str = ""

    @property
    def ok(self) -> bool:
        return self.exit_code == 0


def instances(first: int, n: int) -> list[int]:
    """n instance numbers from `first`, without the one whose MAVSDK port is the GCS port."""
    if first < 0:
        raise ValueError(f"--first-instance must be >= 0, got {first}")
    out: list[int] = []
    k = first
    while len(out) < n:
        if MAVSDK_BASE + k != GCS_PORT:
            out.append(k)
        k += 1
    if MAVSDK_BASE + out[-1] > 65535 - 40:
        raise ValueError(f"instances up to {out[-1]} run out of UDP ports")
    return out


def load_fleet_faults(path: str | Path) -> tuple[tuple[Fault, ...], ...]:
    """The faults file: `vehicles: [{faults: [...]}, ...]`, errors as file:line: key."""
    try:
        doc = load_located(path)
        entries = doc.data.get("vehicles") if isinstance(doc.data, dict) else None
        if not isinstance(entries, list) or not entries:
            raise ParamsError(f"{doc.path}:1: expected `vehicles:` with a list of "
                              "{faults: [...]}")
        for i, e in enumerate(entries):
            if not isinstance(e, dict) or set(e) - {"faults"}:
                raise ParamsError(f"{doc.where('vehicles', i)}: expected a mapping with faults")
        return tuple(tuple(faults_from_located(doc, "vehicles", i, "faults"))
                     for i in range(len(entries)))
    except ParamsError as exc:
        raise FileError(str(exc)) from None


def _label(faults: Sequence[Fault]) -> str:
    return ";".join(fault_spec(f) for f in faults) or "none"


def _companion_cmd(cfg: FleetConfig, instance: int, vehicle: str, result: Path,
                   faults: Sequence[Fault]) -> list[str]:
    cmd = [sys.executable, "-m", "companion", "fly", str(cfg.mission),
           "--url", f"udpin://0.0.0.0:{MAVSDK_BASE + instance}", "--method", cfg.method,
           "--fc", cfg.fc_profile, "--vehicle", vehicle,
           "--fault-label", "+".join(f.kind for f in faults) or "none",
           "--log", str(cfg.out / "logs"), "--json", str(result), "--speed", f"{cfg.speed:g}"]
    if cfg.mqtt:
        cmd += ["--mqtt", cfg.mqtt, "--mqtt-prefix", cfg.mqtt_prefix]
    return cmd


def fly_fleet(cfg: FleetConfig, progress: Callable[[str], None] = print) -> list[VehicleResult]:
    """Start every SITL, then every companion at once; wait for all; stop the SITLs."""
    if cfg.n < 1:
        raise ValueError(f"--n must be at least 1, got {cfg.n}")
    mission = load_checked(cfg.mission).mission  # refused before anything starts
    ks = instances(cfg.first_instance, cfg.n)
    vehicles = [f"vehicle-{k}" for k in ks]
    faults = [cfg.faults[i % len(cfg.faults)] for i in range(cfg.n)]
    timeout = cfg.timeout_s or 120.0 + 3.0 * mission.trajectory().duration / cfg.speed
    cfg.out.mkdir(parents=True, exist_ok=True)
    progress(f"fleet: {cfg.n} vehicles on instances {ks[0]}..{ks[-1]}, {mission.name} with "
             f"{cfg.method}, SITL {cfg.fc_profile} at {cfg.speed:g}x"
             + (f", MQTT {cfg.mqtt}" if cfg.mqtt else ""))
    sitls: list[SitlProcess] = []
    companions: list[subprocess.Popen[str]] = []
    try:
        sitls = [SitlProcess.start(instance=k, speed=cfg.speed, fc=cfg.fc_profile, faults=f,
                                   wait=False) for k, f in zip(ks, faults, strict=True)]
        for s in sitls:
            s.wait_ready()
        progress(f"fleet: {cfg.n} SITLs ready; starting {cfg.n} companions")
        results = [cfg.out / f"{v}.json" for v in vehicles]
        for r in results:
            r.unlink(missing_ok=True)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        companions = [subprocess.Popen(_companion_cmd(cfg, k, v, r, f), stdout=subprocess.PIPE,
                                       stderr=subprocess.STDOUT, text=True, env=env)
                      for k, v, r, f in zip(ks, vehicles, results, faults, strict=True)]
        outputs = _wait_all(companions, timeout)
        progress(f"fleet: all {cfg.n} companions done")
    finally:
        for c in companions:
            if c.poll() is None:
                c.kill()
        paces = [s.stop() for s in sitls]
    return [_vehicle_result(v, k, f, c.returncode, out, r, pace)
            for v, k, f, c, out, r, pace in zip(vehicles, ks, faults, companions, outputs, results,
                                                 paces, strict=True)]


def _wait_all(procs: list[subprocess.Popen[str]], timeout_s: float) -> list[str]:
    deadline = time.monotonic() + timeout_s
    outputs = []
    for p in procs:
        try:
            out, _ = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            out, _ = p.communicate()
            out += f"\n(killed: no end after {timeout_s:.0f} s)"
        outputs.append(out or "")
    return outputs


def _vehicle_result(vehicle: str, instance: int, faults: Sequence[Fault], code: int, output: str,
                    result: Path, pace: Pace | None) -> VehicleResult:
    nan = math.nan
    fig: dict[str, float] = {}
    if code == 0 and result.exists():
        fig = json.loads(result.read_text())
    error = "" if code == 0 else "\n".join(output.strip().splitlines()[-5:])
    return VehicleResult(vehicle, instance, _label(faults), code, fig.get("avg_dev_cm", nan),
                         fig.get("max_dev_cm", nan), int(fig.get("relearns", 0)),
                         fig.get("period_jitter_ms_p50", nan), fig.get("period_jitter_ms_p99", nan),
                         pace.factor if pace else nan, pace.max_lag_ms if pace else nan,
                         pace.resyncs if pace else -1, fig.get("cpu_share", nan),
                         pace.cpu_share if pace else nan, error)


def format_fleet(results: Sequence[VehicleResult]) -> str:
    head = (f"{'vehicle':<11} {'inst':>4} {'exit':>4} {'avg cm':>7} {'max cm':>7} {'relearns':>8} "
            f"{'jitter p50 ms':>13} {'p99 ms':>7} {'sitl pace':>9} {'lag ms':>7} {'cpu %':>5} "
            f"{'sitl %':>6}  faults")
    lines = [head, "-" * len(head)]
    for r in results:
        lines.append(f"{r.vehicle:<11} {r.instance:4d} {r.exit_code:4d} {r.avg_dev_cm:7.2f} "
                     f"{r.max_dev_cm:7.2f} {r.relearns:8d} {r.jitter_ms_p50:13.2f} "
                     f"{r.jitter_ms_p99:7.2f} {r.sitl_factor:9.3f} {r.sitl_max_lag_ms:7.1f} "
                     f"{100 * r.companion_cpu:5.1f} {100 * r.sitl_cpu:6.1f}  {r.faults}")
        if r.error:
            lines.extend(f"    {line}" for line in r.error.splitlines())
    return "\n".join(lines)


def check_fleet(results: Sequence[VehicleResult]) -> None:
    failed = [r.vehicle for r in results if not r.ok]
    if failed:
        raise FlightError(f"{len(failed)} of {len(results)} vehicles did not complete: "
                          + ", ".join(failed))
