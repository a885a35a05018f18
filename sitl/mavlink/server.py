"""The SITL server: one engine vehicle, its commander, two PX4-style UDP links, lockstep time."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl.config import load_sim_config
from sitl.engine import Engine
from sitl.estimate import IDEAL, EstimateProfile
from sitl.faults import Fault
from sitl.fcparams import load_fc
from sitl.mavlink.commander import Commander
from sitl.mavlink.handlers import Dispatcher
from sitl.mavlink.link import PARTNERS, Address, Link, Partner, open_socket
from sitl.mavlink.linkdelay import LinkDelay
from sitl.mavlink.params import load_param_table
from sitl.mavlink.signing import SigningKey
from sitl.mavlink.simparams import EstimateSwitch, bind_channels
from sitl.mavlink.telemetry import STREAMABLE, StreamSchedule, Telemetry
from sitl.mavlink.tlog import TlogWriter
from sitl.mavlink.truthlog import TruthLog
from sitl.vehicle import load_vehicle

log = logging.getLogger(__name__)

_BEHIND_RESYNC_S = 0.5  # wall seconds behind schedule before the clock stops catching up
# wall seconds the event loop ran late beyond its own schedule that mean the process stood still
# (SIGSTOP, a frozen container, a debugger): as much as makes the clock resync, so exactly the
# simulated time that is lost is counted (a shorter delay is caught up, the timers see it)
_STALL_S = _BEHIND_RESYNC_S


# One tlog per link: both links in one file interleave two sequence counters of the same
# system and component (and every message twice), which tools read as 95 % lost.
TLOG_LINKS = ("gcs", "offboard")


class PortInUseError(OSError):
    """A UDP port the instance needs is taken (most often: another instance with the same -i)."""


@dataclass
class ServerOptions:
    """How `sitl run` was asked to start; the defaults are PX4 SITL's port conventions."""

    instance: int = 0
    speed: float = 1.0
    fc: str = "px4"
    vehicle: str = "hummingbird"
    faults: Sequence[Fault] = ()
    tlog: Path | None = None
    tlog_link: str = "gcs"  # the link --tlog records: one link per file, as a GCS's tlog
    truth_log: Path | None = None  # the ground truth beside the estimate (truthlog.py)
    bind: str = "0.0.0.0"
    offboard_port: int | None = None  # default 14580 + instance
    offboard_remote: Address | None = None  # default 127.0.0.1:14540 + instance
    gcs_port: int | None = None  # default 18570 + instance
    gcs_remote: Address | None = None  # default 127.0.0.1:14550
    sim_config: Path | None = None
    param_file: Path | None = None
    param_values: Sequence[tuple[str, float]] = ()  # --param NAME=VALUE, as PX4's `param set`
    offboard_partner: Partner = "remote"  # PX4 with -t: the companion's address, fixed
    gcs_partner: Partner = "first"  # PX4's stock GCS link: the first ground station to write
    signing_key: Path | None = None  # PX4's key file; absent = signing off until SETUP_SIGNING
    link_delay_ms: float = 0.0  # emulated latency of the offboard link, ms
    link_jitter_ms: float = 0.0  # +/- around it, ms
    link_seed: int | None = None  # default: the instance
    link_delay_in: bool = False  # delay what the companion sends as well (independent draws)
    estimate: EstimateProfile = IDEAL  # what the controller and the telemetry see
    estimate_seed: int | None = None  # the estimate's noise stream (default: the instance)

    def __post_init__(self) -> None:
        if not 0 <= self.instance <= 253:
            raise ValueError(f"instance must lie in 0..253 (system id = instance + 1), "
                             f"got {self.instance}")
        if not (math.isfinite(self.speed) and 0.05 <= self.speed <= 1000):
            raise ValueError(f"speed must lie in [0.05, 1000], got {self.speed}")
        for name, partner in (("offboard", self.offboard_partner), ("gcs", self.gcs_partner)):
            if partner not in PARTNERS:
                raise ValueError(f"{name} partner must be one of {', '.join(PARTNERS)}, "
                                 f"got {partner!r}")
        if self.link_delay_ms or self.link_jitter_ms:
            self.link_delay()  # range checks with the reason
        if self.tlog_link not in TLOG_LINKS:
            raise ValueError(f"tlog link must be one of {', '.join(TLOG_LINKS)}, "
                             f"got {self.tlog_link!r}")
        ports = self.ports
        if ports["offboard"][0] == ports["gcs"][0]:
            raise ValueError(f"offboard and gcs links would share UDP port {ports['gcs'][0]}")

    @property
    def ports(self) -> dict[str, tuple[int, Address]]:
        """link -> (local port it listens on, address it sends to until someone writes)."""
        i = self.instance
        return {
            "offboard": (self.offboard_port or 14580 + i,
                         self.offboard_remote or ("127.0.0.1", 14540 + i)),
            "gcs": (self.gcs_port or 18570 + i, self.gcs_remote or ("127.0.0.1", 14550)),
        }

    def link_delay(self, incoming: bool = False) -> LinkDelay | None:
        """The offboard link's emulated latency one way, or None without one."""
        if not (math.isfinite(self.link_delay_ms) and math.isfinite(self.link_jitter_ms)):
            raise ValueError(f"link delay and jitter must be finite, got {self.link_delay_ms} "
                             f"and {self.link_jitter_ms} ms")
        if (self.link_delay_ms == 0 and self.link_jitter_ms == 0) or (
                incoming and not self.link_delay_in):
            return None
        seed = (self.instance if self.link_seed is None else self.link_seed) * 2 + incoming
        return LinkDelay(self.link_delay_ms / 1e3, self.link_jitter_ms / 1e3, seed)


class SitlServer:
    """A PX4-compatible autopilot on MAVLink 2 over UDP, flying the engine with N = 1."""

    def __init__(self, options: ServerOptions) -> None:
        o = options
        self.options = o
        self.system_id = o.instance + 1
        self.vehicle = load_vehicle(o.vehicle)
        self.fc = load_fc(o.fc)
        self.config = load_sim_config(o.sim_config, known_messages=STREAMABLE)
        self.params = load_param_table(o.param_file)
        self.engine = Engine(self.vehicle, self.fc, n=1, physics_rate_hz=self.config.physics_rate_hz)
        self.engine.reset_on_ground(np.zeros(3))
        self.engine.warm_up()  # compile before listening: the first heartbeat means "ready"
        self.engine.set_faults(o.faults)
        self.estimate_seed = o.instance if o.estimate_seed is None else o.estimate_seed
        self.engine.set_estimate(o.estimate, seed=self.estimate_seed)
        self.params.force("MAV_SYS_ID", self.system_id)
        self.params.force("BAT_N_CELLS", self.vehicle.battery_cells)
        bind_channels(self.params, self.engine, o.faults, seed=o.instance)
        self.estimate_switch = EstimateSwitch(self.params, self.engine, self.estimate_seed,
                                              self.statustext)
        self.estimate_switch.show(o.estimate)
        for name, value in o.param_values:  # last: a start-up `param set` wins, hooks included
            reason = self.params.set(name, value)
            if reason is not None:
                raise ValueError(f"--param {name}={value:g}: {reason}")
        self.estimate_switch.bind(o.estimate)
        self.commander = Commander(self.engine, self.params, self.statustext,
                                   self.config.land_detect_s, self.config.home.altitude_m)
        self.telemetry = Telemetry(self.engine, self.commander, self.config, self.vehicle,
                                   o.instance)
        self.dispatcher = Dispatcher(self)
        self.tlog = TlogWriter(o.tlog) if o.tlog is not None else None
        self.truth_log = TruthLog(o.truth_log) if o.truth_log is not None else None
        self.signing = SigningKey(o.signing_key)  # one key for both links, as PX4
        self.links: dict[str, Link] = {}
        self.stalls = 0  # times the process was found to have stood still
        self._loop: asyncio.AbstractEventLoop | None = None
        self._awake: float | None = None  # loop time the simulation last ran or is due to run
        self.clock_resyncs = 0
        self.max_lag_s = 0.0  # the furthest the simulation fell behind the wall clock
        self.paced_from: tuple[float, float] | None = None  # (loop time, simulated time)
        self.paced_until: tuple[float, float] | None = None  # the same when pacing stopped
        self.started_wall: float | None = None

    # ------------------------------------------------------------------ helpers for handlers
    def message_name(self, msg_id: float) -> str | None:
        if not math.isfinite(msg_id):
            return None
        cls = mav.mavlink_map.get(int(msg_id))
        return None if cls is None else str(cls.msgname)

    def send_now(self, link: Link, name: str) -> None:
        link.send(self.telemetry.builders[name]())

    def statustext(self, severity: int, text: str) -> None:
        log.log(logging.WARNING if severity <= mav.MAV_SEVERITY_WARNING else logging.INFO,
                "STATUSTEXT %s", text)
        message = self.telemetry.statustext(severity, text)
        for link in self.links.values():
            link.send(message)

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        """Open both UDP links; raises PortInUseError naming the port if one is taken."""
        self._loop = asyncio.get_running_loop()
        partners = {"offboard": self.options.offboard_partner, "gcs": self.options.gcs_partner}
        for link_id, (name, (port, remote)) in enumerate(self.options.ports.items()):
            link = Link(name, self.system_id, link_id, remote, partners[name],
                        StreamSchedule(self.config.streams[name]), self.dispatcher.handle,
                        self.tlog if name == self.options.tlog_link else None, self.signing,
                        self.options.link_delay() if name == "offboard" else None,
                        self.options.link_delay(incoming=True) if name == "offboard" else None)
            link.stall_check = self._stall_check
            try:
                await link.open(open_socket(self.options.bind, port))
            except OSError as exc:
                self.close()
                raise PortInUseError(
                    f"cannot listen on UDP {self.options.bind}:{port} for the {name} link: "
                    f"{exc.strerror or exc} (another sitl with --instance "
                    f"{self.options.instance} running?)") from exc
            self.links[name] = link

    async def run(self, stop: asyncio.Event) -> None:
        """Simulate and serve until `stop` is set."""
        self.started_wall = asyncio.get_running_loop().time()
        tasks = [asyncio.create_task(self._simulate(stop), name="sitl-simulate"),
                 asyncio.create_task(self._heartbeats(stop), name="sitl-heartbeat")]
        try:
            await stop.wait()
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self.close()

    def close(self) -> None:
        for link in self.links.values():
            link.close()
        if self.tlog is not None:
            self.tlog.close()
        if self.truth_log is not None:
            self.truth_log.close()

    # ------------------------------------------------------------------ the two clocks
    async def _heartbeats(self, stop: asyncio.Event) -> None:
        """HEARTBEAT at 1 Hz of wall-clock time at any speed (MAVSDK drops a link after 3 s)."""
        loop = asyncio.get_running_loop()
        due = loop.time()
        while not stop.is_set():
            message = self.telemetry.heartbeat()
            for link in self.links.values():
                link.send(message)
            due += 1.0
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=max(0.0, due - loop.time()))

    async def _simulate(self, stop: asyncio.Event) -> None:
        """Lockstep: commander, physics and streams advance in simulated time, paced to the wall."""
        loop = asyncio.get_running_loop()
        n_sub = self.config.commander_substeps
        wall0, sim0 = loop.time(), self.engine.t
        speed = self.options.speed
        self.paced_from = (wall0, sim0)
        try:
            while not stop.is_set():
                self._stall_check()
                self.step(n_sub)
                lag = loop.time() - (wall0 + (self.engine.t - sim0) / speed)
                self.max_lag_s = max(self.max_lag_s, lag)
                if lag < 0:
                    self._alive_until(loop.time() - lag)
                    await asyncio.sleep(-lag)
                    continue
                if lag > _BEHIND_RESYNC_S:  # overloaded machine: slow down instead of bursting
                    self.clock_resyncs += 1
                    if self.clock_resyncs in (1, 10, 100):
                        log.warning("simulation %.2f s behind the wall clock at %gx; resyncing "
                                    "(%d times so far)", lag, speed, self.clock_resyncs)
                    wall0, sim0 = loop.time(), self.engine.t
                self._alive_until(loop.time())
                await asyncio.sleep(0)  # let datagrams in
        finally:  # run() cancels this task at the stop: mark where pacing ended either way
            self.paced_until = (loop.time(), self.engine.t)

    def _alive_until(self, due: float) -> None:
        """The loop ran until now and is due again at `due`; a stop since it last said so (in
        the step itself, say) is looked for first, or the new mark would hide it."""
        self._stall_check()
        self._awake = due

    def _stall_check(self, link: Link | None = None, data: bytes = b"",
                     addr: Address = ("", 0)) -> bool:
        """After the process stood still: no replay of the setpoints that queued up meanwhile.

        Called by the simulation loop and by each link before it handles a datagram (which then
        is the first of the queued ones). Everything queued is read at once; commands and the
        rest are handled, setpoints are not flown in a burst: the pause counts against the
        offboard timeout, and only if it was shorter than COM_OF_LOSS_T is the newest setpoint
        applied. True if a stall was found (the datagram has then been handled).
        """
        if self._loop is None or self._awake is None:
            return False
        now = self._loop.time()
        gap = now - self._awake
        if gap < _STALL_S:
            return False
        self._awake = now
        self.stalls += 1
        # Counted in wall seconds, as a real autopilot's timer counts them: at a speed factor the
        # companion streams in wall time too, so a hiccup of a loaded machine (0.5 s at --speed 4)
        # must not become 2 s of lost setpoints and an offboard failsafe; a real pause still is.
        stalled_s = gap
        datagrams, newest = 0, []
        for each in self.links.values():
            count, setpoint = each.drain((data, addr) if each is link else None)
            datagrams += count
            if setpoint is not None:
                newest.append((each, setpoint))
        self.commander.stalled(stalled_s)
        fresh = stalled_s < self.params["COM_OF_LOSS_T"]
        for each, setpoint in newest:
            if fresh:
                each.dispatch(setpoint)
            else:
                each.stale_setpoints += 1
        # the drain was work, not a pause: counted as one it is found as the next stall, as long
        # as itself, and under a flood on a loaded machine (10,000 datagrams at ~0.1 ms each,
        # before DRAIN_BUDGET_S) that came near COM_OF_LOSS_T: an offboard failsafe PX4 would
        # not have, since the flood's own setpoints never stopped arriving
        self._awake = self._loop.time()
        dropped = sum(each.stale_setpoints for each in self.links.values())
        log.warning("the process stood still for %.2f s; %d datagrams had queued up, %d "
                    "setpoints dropped so far (stall %d)", gap, datagrams, dropped, self.stalls)
        return True

    def pace(self) -> tuple[float, float]:
        """Simulated seconds served and the wall seconds they took, since pacing began."""
        if self.paced_from is None or self.paced_until is None:
            return 0.0, 0.0
        (wall0, sim0), (wall1, sim1) = self.paced_from, self.paced_until
        return sim1 - sim0, wall1 - wall0

    def step(self, n_sub: int) -> None:
        """One commander period: setpoint, physics, telemetry due at the new time."""
        self.commander.update()
        self.engine.advance(n_sub)
        if not np.isfinite(self.engine.state.x).all():  # never seen; if it happens, fail safe
            log.error("non-finite vehicle state at t=%.3f; resetting the vehicle", self.engine.t)
            self.commander.disarm(force=True, reason="emulator fault")
            self.engine.reset_on_ground(self.commander.home)
        t = self.engine.t
        if self.truth_log is not None:
            self.truth_log.write(t, self.engine.sensed_position[0], self.engine.position[0])
        home = self.commander.home_changed
        self.commander.home_changed = False
        for link in self.links.values():
            for name in link.streams.take_due(t):
                link.send(self.telemetry.builders[name]())
            if home:
                link.send(self.telemetry.home_position())
