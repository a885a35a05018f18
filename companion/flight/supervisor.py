"""How a flight ends: every kind of ending, the one safe action it commands, its exit code.

From arming to the end action, whatever goes wrong (an exception, a task that dies, the
control loop stalled, the flight log unwritable, the link lost, a signal, the vehicle taken
over or pushed off its path) ends through `Supervisor.end`: one commanded safe action, logged
and published on the ground link as an `ended` event with its reason, and the exit code of its
kind (`companion fly` returns it; the table is in docs/flight.md and `companion fly --help`).

Hold where the vehicle can hold (it is flying in Offboard under the companion), Land where it
cannot (the take-off or the offboard start failed half-way, the link to the flight controller
is unusable), and nothing at all when someone else has taken control: a pilot, a ground
station or the autopilot's own failsafe that switched the mode away from Offboard, or a
disarm, is obeyed, never fought, as PX4's offboard examples expect.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import itertools
import logging
import os
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from companion.flight.link import FCLink
    from companion.ground.mqtt import GroundLink

Array = npt.NDArray[np.float64]
log = logging.getLogger("companion.supervisor")
# A backstop only: MAVSDK answers TIMEOUT itself after its retries (about 1.7 s, measured), and a
# call abandoned before that deadlocks MAVSDK's teardown (the executor thread never returns).
COMMAND_TIMEOUT_S = 10.0
# wall s: a safe action is retried this long while telemetry arrives (its requests lost in a
# flood, not refused for good); MAVSDK's own retries take about 1.7 s per request, so 3-5 tries
SAFE_ACTION_BUDGET_S = 8.0
SAFE_ACTION_TRIES = 8  # requests at most, however fast they fail
RETRY_PAUSE_S = 0.1  # wall s between a failed request and the next: never a tight loop
SAFE_MODES = frozenset({"HOLD", "LAND"})  # MAVSDK's names: what Hold or Land would show
HEARTBEAT_WAIT_S = 1.3  # wall s: PX4 (and the SITL) send HEARTBEAT at 1 Hz of wall time
REASON_WINDOW_S = 5.0  # wall s: the autopilot's warnings this recent explain an ending
PRESSED_DOWN_M = 0.2  # m: a setpoint this far below a vehicle on the ground drove it there


@dataclass(frozen=True)
class Ending:
    kind: str
    exit_code: int
    action: str  # hold, land, none or "end action"
    meaning: str


ENDINGS = {e.kind: e for e in (
    Ending("completed", 0, "end action", "the mission flown, or ended early by a ground `land` "
           "or `hold` command; the end action done"),
    Ending("refused", 2, "none", "refused before arming (bad mission, model, parameters or log "
           "directory; no autopilot; arming denied): nothing flew"),
    Ending("ground-abort", 3, "hold", "aborted by a ground `abort` command"),
    Ending("outside-control", 4, "none", "a pilot, ground station or failsafe switched the mode "
           "away from Offboard (or, during the take-off, away from Takeoff and Hold), or "
           "disarmed: streaming stopped, nothing commanded"),
    Ending("corridor", 5, "hold", "the vehicle left the deviation corridor about the path "
           "(flight.corridor_m in params/companion.yaml)"),
    Ending("failure", 6, "hold", "the companion failed mid-flight: an exception, a task that "
           "died, the control loop stalled (watchdog), the flight log unwritable"),
    Ending("link-lost", 7, "land", "no telemetry from the flight controller (link_timeout_s)"),
    Ending("takeoff", 8, "land", "the take-off or the offboard start failed after arming"),
    Ending("ground-contact", 9, "land", "the vehicle touched the ground in Offboard (a path "
           "below the ground): Land there, and the autopilot disarms"),
    Ending("signal", 143, "hold", "SIGTERM or Ctrl-C mid-flight"),
)}


def exit_code_table() -> str:
    """The table for `companion fly --help` (docs/flight.md holds the same)."""
    return "\n".join(textwrap.fill(f"{e.exit_code:>5}  {e.kind:<15} {e.action:<10} "
                                   f"{e.meaning}", 96, subsequent_indent=" " * 35)
                     for e in ENDINGS.values())


class FlightError(RuntimeError):
    """The flight was refused or aborted; the message says why (exit code 2: refused)."""

    exit_code = 2


class FlightEnded(FlightError):  # noqa: N818 - an ending, not always an error
    """The flight ended early in a commanded safe state (or under outside control)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind
        self.exit_code = ENDINGS[kind].exit_code


class Breach(Exception):  # noqa: N818 - a condition met, not a programming error
    """Raised inside the flight's tasks: the flight must end as `kind`. `commanded` when the
    safe action was already taken (the watchdog's Hold, from its thread)."""

    def __init__(self, kind: str, reason: str, commanded: str | None = None) -> None:
        super().__init__(reason)
        self.kind, self.reason, self.commanded = kind, reason, commanded


def outside_control(fc: FCLink) -> str | None:
    """Someone else has the vehicle: what, in words; None while the companion has it. MAVSDK
    reads mode and arming from HEARTBEAT (1 Hz): a landing (Land, or Return's last phase) shows
    sooner in the landed state, which the companion never causes in Offboard."""
    c = fc.cells
    if not c.armed:
        return "outside control: disarmed"
    if c.flight_mode != "OFFBOARD":
        return f"outside control: mode {c.flight_mode}"
    if c.landed_state == "LANDING":
        return "outside control: landing"
    return None


def off_segment(p: Array, a: Array, b: Array) -> float:
    """Distance (m) of p from the segment a-b: the transfer leg's corridor."""
    ab = b - a
    span = float(ab @ ab)
    s = 0.0 if span == 0.0 else float(np.clip((p - a) @ ab / span, 0.0, 1.0))
    return float(np.linalg.norm(p - (a + s * ab)))


def check_log_dir(path: Path) -> None:
    """Before arming: the log directory exists (created) and takes a file, or FlightError."""
    probe = path / f".write-probe-{os.getpid()}"
    try:
        path.mkdir(parents=True, exist_ok=True)
        with probe.open("wb") as f:
            f.write(b"probe\n")
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        what = errno.errorcode.get(exc.errno or 0, "error")
        raise FlightError(f"refusing to take off: the flight log directory {path} is not "
                          f"writable ({what}: {exc.strerror or exc})") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()


class Supervisor:
    """Ends the flight once: `raise await sup.end(kind, reason)`."""

    def __init__(self, fc: FCLink, ground: GroundLink | None, link_timeout_s: float) -> None:
        self.fc, self.ground = fc, ground
        self.link_timeout_s = link_timeout_s  # wall s: telemetry this recent, the link works
        self.ended: FlightEnded | None = None

    async def end(self, kind: str, reason: str, commanded: str | None = None) -> FlightEnded:
        if self.ended is not None:  # one ending a flight: a second cause changes nothing
            log.warning("after the end (%s): %s", self.ended, reason)
            return self.ended
        if kind == "corridor" and await self._outside_soon():
            kind, reason = "outside-control", self._outside_now()
        if kind == "ground-contact" and not self._pressed_down() \
                and await self._outside_at_next_heartbeat():
            kind, reason = "outside-control", self._outside_now()
        ending = ENDINGS[kind]
        if ending.action == "none":
            self.fc.release_offboard()  # at once: MAVSDK's own re-sending stops too
            await self._outside_soon()  # then, commanding nothing, the next HEARTBEAT names it
            reason = self._outside_now() if reason == "outside control: landing" else reason
            # disarmed and left in Offboard (PX4 keeps the mode): not ours to change now; the
            # next flight switches to Hold before it arms (FCLink.leave_unarmable_mode)
            # (taken over during the take-off, before any setpoint: nothing to stop)
            done = "streaming stopped, nothing commanded" if self.fc.streamed \
                else "nothing commanded"
        else:
            if commanded is None:  # Hold and Land take over from the last setpoint (REST_S)
                await self.fc.come_to_rest()
            done = commanded or await self._command(ending.action)
        return self._record(kind, f"{reason}: {done}")

    async def _outside_soon(self) -> bool:
        """Whether the next HEARTBEAT shows someone else in control: a vehicle that left the
        corridor may have been switched to Land or Return a moment before, and the companion
        must not command it back to Hold."""
        c = self.fc.cells
        with contextlib.suppress(Exception):  # LinkError: timed out, no one else in sight
            await self.fc.wait_until("a HEARTBEAT", lambda: not c.armed
                                     or c.flight_mode != "OFFBOARD", HEARTBEAT_WAIT_S)
        return outside_control(self.fc) is not None

    def _pressed_down(self) -> bool:
        """On the ground with the companion's setpoint below it: the companion put it there
        (a path underground), so Land at once, before the autopilot disarms it in Offboard."""
        c = self.fc.cells
        return bool(self.fc.last_setpoint[2] > c.position[2] + PRESSED_DOWN_M)

    async def _outside_at_next_heartbeat(self) -> bool:
        """Whether the next HEARTBEAT shows someone else in control: a vehicle disarmed from
        outside in the air falls and lands before MAVSDK's 1 Hz HEARTBEAT says so."""
        c, since = self.fc.cells, time.monotonic()
        with contextlib.suppress(Exception):  # LinkError: no HEARTBEAT, judge by what is known
            await self.fc.wait_until("a HEARTBEAT", lambda: c.heartbeat_at > since,
                                     HEARTBEAT_WAIT_S)
        return outside_control(self.fc) is not None

    def _outside_now(self) -> str:
        return outside_control(self.fc) or "outside control"

    def signalled(self) -> FlightEnded:
        """SIGTERM or Ctrl-C: Hold from here, synchronously (the task is being cancelled)."""
        if self.ended is not None:
            return self.ended
        try:
            self.fc.hold_from_thread()
            done = "commanded Hold"
        except Exception as exc:  # the link may be gone as well
            done = f"Hold failed: {exc}"
        return self._record("signal", f"stopped by a signal mid-flight: {done}")

    def _record(self, kind: str, message: str) -> FlightEnded:
        why = self.fc.reasons(time.monotonic() - REASON_WINDOW_S)
        if why and why not in message:  # the autopilot's own words: a failsafe, a refusal
            message += f" (autopilot: {why})"
        self.ended = FlightEnded(kind, message)
        log.error("flight ended (%s, exit %d): %s", kind, self.ended.exit_code, message)
        if self.ground is not None:
            self.ground.event("ended", kind=kind, reason=message, exit_code=self.ended.exit_code)
        return self.ended

    async def _command(self, action: str) -> str:
        """Hold or Land, then the other, again and again while the autopilot is still heard,
        for at most SAFE_ACTION_BUDGET_S; what was done.

        An unanswered request is retried only while telemetry still arrives: then the link
        works and the request or its ack was lost (a flood of someone else's messages fills
        the autopilot's receive buffer, a lossy radio); from an autopilot that is silent, a
        second request would only wait as long again. A mode change whose ack was lost shows
        in the next HEARTBEAT: a vehicle that shows Hold or Land is not asked again."""
        from companion.flight.link import LinkError  # noqa: PLC0415 - link imports MAVSDK

        failed: dict[str, int] = {}  # each distinct failure and how often, in order
        refused: set[str] = set()  # answered with a refusal: not asked again
        deadline = time.monotonic() + SAFE_ACTION_BUDGET_S
        order = ("hold", "land") if action == "hold" else ("land", "hold")
        tries = 0
        for a in itertools.cycle(order):
            if a in refused:
                continue
            if tries:
                await asyncio.sleep(RETRY_PAUSE_S)
            tries += 1
            try:
                if a == "hold":
                    await self.fc.hold(request_timeout_s=COMMAND_TIMEOUT_S)
                else:
                    await self.fc.land(wait=False, request_timeout_s=COMMAND_TIMEOUT_S)
                return f"commanded {a.capitalize()}" + (f" ({_listed(failed)})" if failed else "")
            except Exception as exc:
                what = f"{a.capitalize()} failed: {exc}"
                failed[what] = failed.get(what, 0) + 1
                shown = self.fc.cells.flight_mode
                if shown in SAFE_MODES:  # the mode changed, its ack was lost
                    return f"commanded {a.capitalize()} ({_listed(failed)}); the autopilot " \
                           f"shows {shown}"
                unanswered = isinstance(exc, LinkError) and exc.unanswered
                if not unanswered:
                    refused.add(a)
                if len(refused) == 2 or (unanswered and not self._heard()) \
                        or time.monotonic() > deadline or tries >= SAFE_ACTION_TRIES:
                    break
        return f"no safe action could be commanded ({_listed(failed)})"

    def _heard(self) -> bool:
        """Whether the autopilot's position telemetry still arrives (the link is up)."""
        return time.monotonic() - self.fc.cells.position_at < self.link_timeout_s


def _listed(failed: dict[str, int]) -> str:
    """"Hold failed: ...; Land failed: ... (x2)": each failure once, with its count."""
    return "; ".join(w + (f" (x{n})" if n > 1 else "") for w, n in failed.items())
