"""Engine throughput: one vehicle against the wall clock, and a batch in vehicle-seconds/second."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl import layout as L
from sitl.batch import Setpoints, fly, make_engine
from sitl.engine import Engine
from sitl.estimate import parse_estimate
from sitl.faults import ThrustLoss
from sitl.fcparams import load_fc
from sitl.mavlink.server import ServerOptions, SitlServer
from sitl.vehicle import load_vehicle


def best_of(repeats: int, fn: Callable[[], float]) -> float:
    return min(fn() for _ in range(repeats))


def single_vehicle(sim_s: float, steps_per_call: int) -> float:
    """Simulated seconds per wall second for one vehicle at the shipped 500 Hz physics rate."""
    e = Engine(load_vehicle("hummingbird"), load_fc("px4"))
    e.reset_hover([0.0, 0.0, -2.0])
    e.set_faults([ThrustLoss(rotor=3, efficiency=0.7)])
    e.set_setpoint(position=[1.0, 0.0, -2.0])
    e.advance(steps_per_call)
    calls = round(sim_s * e.physics_rate_hz / steps_per_call)

    def once() -> float:
        t = time.perf_counter()
        for _ in range(calls):
            e.advance(steps_per_call)
        return time.perf_counter() - t

    return sim_s / best_of(3, once)


def server_step(sim_s: float) -> float:
    """The server's whole loop body without sockets: commander, engine, and building plus
    encoding the offboard link's default streams."""
    server = SitlServer(ServerOptions(faults=[ThrustLoss(rotor=3, efficiency=0.7)]))
    encoder = mav.MAVLink(None, 1, 1)
    n_sub = server.config.commander_substeps
    steps = round(sim_s * server.config.commander_rate_hz)
    rates = server.config.streams["offboard"]
    builders = server.telemetry.builders

    def once() -> float:
        due = dict.fromkeys(rates, server.engine.t)
        t = time.perf_counter()
        for _ in range(steps):
            server.step(n_sub)
            now = server.engine.t
            for name, hz in rates.items():
                if due[name] <= now:
                    builders[name]().pack(encoder)
                    due[name] += 1.0 / hz
        return time.perf_counter() - t

    return sim_s / best_of(3, once)


def _batch_once(n: int, sim_s: float, threads: int, estimate: str = "ideal",
                draws: bool = True) -> tuple[float, float]:
    """One flight of n faulty vehicles along a line at 20 Hz setpoints, on estimates of
    `estimate` (ideal: the truth): its wall and CPU seconds. Without `draws` the estimator's
    updates (the noise stream) are off and the estimate is formed from the errors it started with."""
    def line(t: float) -> Setpoints:
        return Setpoints(position=[0.5 * t, 0.0, -1.0], velocity=[0.5, 0.0, 0.0])

    faults = [[ThrustLoss(rotor=1 + i % 4, efficiency=0.5 + 0.5 * (i % 7) / 7)] for i in range(n)]
    e = make_engine(faults, fc="px4")
    e.threads = threads
    if estimate != "ideal":
        e.set_estimate(parse_estimate(estimate), seed=np.arange(n))
        if not draws:  # the estimate path without its noise updates; the 1 mm origin keeps
            e.state.est_p[:, L.EP_ON] = 0.0  # it on (an estimate equal to the truth skips it)
            e.state.est_p[:, L.EP_ORIGIN] = 0.001
    wall, cpu = time.perf_counter(), time.process_time()
    fly(e, reference=line, duration_s=sim_s, setpoint_rate_hz=20.0)
    return time.perf_counter() - wall, time.process_time() - cpu


def batch(n: int, sim_s: float, threads: int, estimate: str = "ideal", draws: bool = True) -> float:
    """Vehicle-seconds per wall second, the best of 3 flights."""
    return n * sim_s / best_of(3, lambda: _batch_once(n, sim_s, threads, estimate, draws)[0])


def cpu_ratios(n: int, sim_s: float, variants: dict[str, tuple[str, bool]],
               repeats: int = 5) -> dict[str, float]:
    """Each variant's throughput over the truth's (one thread, CPU seconds, the best of
    `repeats`), the variants flown in turn within each repeat: a neighbour's load on the shared
    machine then falls on all of them alike instead of on whichever ran during it."""
    best = dict.fromkeys(["ideal", *variants], math.inf)
    for _ in range(repeats):
        best["ideal"] = min(best["ideal"], _batch_once(n, sim_s, 1)[1])
        for key, (estimate, draws) in variants.items():
            best[key] = min(best[key], _batch_once(n, sim_s, 1, estimate, draws)[1])
    return {key: best["ideal"] / best[key] for key in variants}


def run(quick: bool = False) -> dict[str, float]:
    scale = 0.2 if quick else 1.0
    out = {
        "single_x_realtime_25_steps_per_call": single_vehicle(60.0 * scale, 25),
        "single_x_realtime_5_steps_per_call": single_vehicle(60.0 * scale, 5),
        "server_step_x_realtime": server_step(20.0 * scale),
        "batch_1000_vehicle_s_per_s_1_thread": batch(1000, 10.0 * scale, 1),
        "batch_1000_vehicle_s_per_s_2_threads": batch(1000, 10.0 * scale, 2),
        "batch_1000_vision_vehicle_s_per_s_1_thread": batch(1000, 10.0 * scale, 1, "vision"),
        "batch_1000_vision_50ms_vehicle_s_per_s_1_thread": batch(1000, 10.0 * scale, 1,
                                                                 "vision@50ms"),
    }
    # issue 12: within 20 % of the truth-only engine, compared within one run (shared machine)
    ratios = cpu_ratios(1000, 10.0 * scale, {"vision": ("vision", True),
                                              "vision_50ms": ("vision@50ms", True),
                                              "vision_no_draws": ("vision", False)})
    out["batch_vision_vs_ideal"] = ratios["vision"]
    out["batch_vision_50ms_vs_ideal"] = ratios["vision_50ms"]
    out["batch_vision_no_draws_vs_ideal"] = ratios["vision_no_draws"]
    out["batch_thread_scaling"] = (out["batch_1000_vehicle_s_per_s_2_threads"]
                                   / out["batch_1000_vehicle_s_per_s_1_thread"])
    print("engine (500 Hz physics, hummingbird, px4 profile, one weak rotor):")
    rows = [
        ("one vehicle, 25 steps per call (batch mode)", "single_x_realtime_25_steps_per_call", "x real time"),
        ("one vehicle, 5 steps per call (server)", "single_x_realtime_5_steps_per_call", "x real time"),
        ("server step with telemetry, no sockets", "server_step_x_realtime", "x real time"),
        ("batch of 1000, 1 thread", "batch_1000_vehicle_s_per_s_1_thread", "vehicle-s/s"),
        ("batch of 1000, 2 threads", "batch_1000_vehicle_s_per_s_2_threads", "vehicle-s/s"),
        ("thread scaling, 2 vs 1", "batch_thread_scaling", "x"),
        ("batch of 1000 on vision estimates, 1 thread", "batch_1000_vision_vehicle_s_per_s_1_thread",
         "vehicle-s/s"),
        ("  ... with a 50 ms output delay", "batch_1000_vision_50ms_vehicle_s_per_s_1_thread",
         "vehicle-s/s"),
        ("vision / ideal throughput (CPU, in turn, best of 5)", "batch_vision_vs_ideal", "x"),
        ("vision@50ms / ideal throughput", "batch_vision_50ms_vs_ideal", "x"),
        ("vision without its noise draws / ideal", "batch_vision_no_draws_vs_ideal", "x"),
    ]
    for label, key, unit in rows:
        print(f"  {label:46} {out[key]:9.2f} {unit}", flush=True)
    return out
