"""The real MAVSDK client (mavsdk 4.x, mavsdk.asyncio) against `sitl run` over UDP loopback."""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync

from tests.support import OFFBOARD_LOSS_WALL_S, SitlProcess, sitl_process

pytestmark = pytest.mark.mavlink
T = TypeVar("T")


async def first(stream: AsyncIterator[T], pred: Callable[[T], object], within_s: float) -> T:
    """The first item of a MAVSDK subscription that satisfies pred, within within_s seconds."""
    async def scan() -> T:
        async for item in stream:
            if pred(item):
                return item
        raise AssertionError("stream ended")
    return await asyncio.wait_for(scan(), within_s)


@dataclass
class Watch:
    """Latest telemetry from one subscription task per stream (as a companion would hold it)."""

    tel: TelemetryAsync
    positions: list[tuple[float, float, float, float]] = field(default_factory=list)
    modes: list[Any] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    tasks: list[asyncio.Task[None]] = field(default_factory=list)

    def start(self) -> None:
        async def pos() -> None:
            async for pv in self.tel.subscribe_position_velocity_ned():
                p = pv.position
                self.positions.append((time.monotonic(), p.north_m, p.east_m, p.down_m))

        async def mode() -> None:
            async for m in self.tel.subscribe_flight_mode():
                if not self.modes or self.modes[-1] != m:
                    self.modes.append(m)

        async def text() -> None:
            async for s in self.tel.subscribe_status_text():
                self.texts.append(s.text)

        self.tasks = [asyncio.create_task(c()) for c in (pos, mode, text)]

    async def stop(self) -> None:
        for t in self.tasks:
            t.cancel()
        await asyncio.gather(*self.tasks, return_exceptions=True)

    @property
    def position(self) -> np.ndarray:
        return np.array(self.positions[-1][1:])


async def connect(sitl: SitlProcess, m: Mavsdk) -> Any:
    await m.add_any_connection(sitl.mavsdk_url)
    system = await m.first_autopilot(timeout_s=30.0)
    assert system is not None, "no autopilot heartbeat within 30 s"
    return system


def _square_reference(t: float, side: float, speed: float, z: float) -> tuple[list[float], list[float]]:
    """A side x side square from the origin, north then east then south then west."""
    corners = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
    leg_time = side / speed
    k = min(int(t // leg_time), 3)
    s = min(t - k * leg_time, leg_time) * speed
    (x0, y0), (x1, y1) = corners[k], corners[k + 1]
    d = ((x1 - x0) / side, (y1 - y0) / side)
    if t >= 4 * leg_time:
        return [0.0, 0.0, z], [0.0, 0.0, 0.0]
    return [x0 + d[0] * s, y0 + d[1] * s, z], [d[0] * speed, d[1] * speed, 0.0]


def _distance_to_square(p: np.ndarray, side: float) -> float:
    x, y = float(p[0]), float(p[1])
    segments = [((0, 0), (side, 0)), ((side, 0), (side, side)), ((side, side), (0, side)),
                ((0, side), (0, 0))]
    best = math.inf
    for (ax, ay), (bx, by) in segments:
        dx, dy = bx - ax, by - ay
        u = max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)))
        best = min(best, math.hypot(x - ax - u * dx, y - ay - u * dy))
    return best


async def test_mavsdk_flies_a_square_then_sees_the_offboard_failsafe_and_lands() -> None:
    """Telemetry, arm, takeoff, offboard 4 m square, stop, offboard loss, land, auto-disarm."""
    speed = 2.0
    with sitl_process(speed=speed) as sitl:
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as m:
            system = await connect(sitl, m)
            tel, action, param = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
            offboard = OffboardAsync(system)
            watch = Watch(tel)
            watch.start()
            await first(tel.subscribe_health_all_ok(), bool, 20.0)
            battery = await first(tel.subscribe_battery(), lambda b: b.voltage_v > 0, 10.0)
            assert battery.remaining_percent > 90
            home = await first(tel.subscribe_home(), lambda h: True, 10.0)
            assert home.latitude_deg == pytest.approx(47.397742, abs=1e-6)

            await action.set_takeoff_altitude(3.0)
            assert await param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(3.0)
            await param.set_param_int("COM_OBL_RC_ACT", 4)  # offboard loss -> Land
            await action.arm()
            await action.takeoff()
            await first(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD and
                        watch.positions and watch.positions[-1][3] < -2.7, 30.0)
            assert watch.position[2] == pytest.approx(-3.0, abs=0.3)

            # offboard: the first setpoint, start within MAVSDK's 3 s window, then stream
            side, v, z = 4.0, 1.0, -3.0
            p0, v0 = _square_reference(0.0, side, v, z)
            await offboard.set_position_velocity_ned(PositionNedYaw(*p0, 0.0), VelocityNedYaw(*v0, 0.0))
            await offboard.start()
            t0 = time.monotonic()
            period = 0.05  # s of wall time: 20 Hz, on a monotonic deadline
            n_flown = 0
            deadline = t0
            duration = 4 * side / v + 2.0  # s of simulated time
            sq_start = len(watch.positions)
            while (time.monotonic() - t0) * speed < duration:
                p, vel = _square_reference((time.monotonic() - t0) * speed, side, v, z)
                await offboard.set_position_velocity_ned(PositionNedYaw(*p, 0.0),
                                                         VelocityNedYaw(*vel, 0.0))
                n_flown += 1
                deadline += period
                await asyncio.sleep(max(0.0, deadline - time.monotonic()))
            track = np.array([q[1:] for q in watch.positions[sq_start:]])
            cross = max(_distance_to_square(p, side) for p in track)
            corners_reached = [min(np.hypot(*(track[:, :2] - c).T)) for c in
                               ((side, 0.0), (side, side), (0.0, side))]
            assert cross < 0.6, f"max distance from the square {cross:.2f} m"
            assert max(corners_reached) < 0.6
            assert abs(track[:, 2] - z).max() < 0.3
            assert np.hypot(*watch.position[:2]) < 0.3  # back at the start

            await offboard.stop()
            await first(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD, 5.0)

            # offboard again, then the companion "dies": its setpoint stream stops
            await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, z, 0.0))
            await offboard.start()
            await first(tel.subscribe_flight_mode(), lambda f: f == FlightMode.OFFBOARD, 5.0)
            offboard.destroy()  # stops MAVSDK's 20 Hz resend without any mode command
            stopped = time.monotonic()
            await first(tel.subscribe_flight_mode(), lambda f: f == FlightMode.LAND, 6.0)
            failsafe_after = (time.monotonic() - stopped) * speed
            # COM_OF_LOSS_T (tests/support: 1 wall s, 2 sim s here) + a 1 Hz heartbeat, sim s
            assert failsafe_after < OFFBOARD_LOSS_WALL_S * speed + 3.0
            await first(tel.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, 30.0)
            await first(tel.subscribe_armed(), lambda a: not a, 10.0)  # auto-disarm
            assert any("Failsafe activated" in t for t in watch.texts), watch.texts
            assert watch.position[2] == pytest.approx(0.0, abs=0.01)
            await watch.stop()
            for plugin in (tel, action, param):
                plugin.destroy()


async def test_a_fault_set_as_a_parameter_mid_flight_changes_the_flight() -> None:
    """MAVSDK's Param plugin sets SIM_THR_EFF3 = 0.6 in a PD-controlled hover: it sags and drifts."""
    with sitl_process("--fc", "pd", speed=2.0) as sitl:
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as m:
            system = await connect(sitl, m)
            tel, action, param = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
            watch = Watch(tel)
            watch.start()
            await first(tel.subscribe_health_all_ok(), bool, 20.0)
            await action.set_takeoff_altitude(2.0)
            await action.arm()
            await action.takeoff()
            await first(tel.subscribe_flight_mode(), lambda f: f == FlightMode.HOLD, 30.0)
            await asyncio.sleep(2.0)
            before = watch.position.copy()
            await param.set_param_float("SIM_THR_EFF3", 0.6)
            assert await param.get_param_float("SIM_THR_EFF3") == pytest.approx(0.6)
            await asyncio.sleep(3.0)
            after = watch.position.copy()
            shift = float(np.linalg.norm(after - before))
            assert shift > 0.15, f"the vehicle moved only {shift:.3f} m"
            with pytest.raises(Exception, match=r"WRONG_TYPE|wrong|Wrong"):
                await param.set_param_int("SIM_THR_EFF3", 1)  # a float parameter
            await action.land()
            await first(tel.subscribe_armed(), lambda a: not a, 40.0)
            await watch.stop()
            for plugin in (tel, action, param):
                plugin.destroy()
