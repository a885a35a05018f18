"""The supervisor's safe action when requests fail: which it retries, which it gives up on.

The autopilot here is a scripted stand-in (each request answers as the script says): a real
one that loses exactly the first two requests while its telemetry still flows cannot be
arranged; tests/test_flight_supervisor.py floods a real SITL for the same path end to end."""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import pytest

from companion.flight import supervisor as sup
from companion.flight.link import LinkError

LOST = LinkError("offboard stop (hold) refused: TIMEOUT", unanswered=True)
DENIED = LinkError("offboard stop (hold) refused: DENIED")


@dataclass
class Cells:
    flight_mode: str = "OFFBOARD"
    position_at: float = field(default_factory=time.monotonic)


class ScriptedFC:
    """hold() and land() answer from their scripts in turn (None: accepted); `heard` keeps
    the position telemetry fresh; `mode_after` is the mode a lost request still switched to."""

    def __init__(self, hold: list[Exception | None], land: list[Exception | None],
                 heard: bool = True, mode_after: str | None = None) -> None:
        self.cells = Cells(position_at=time.monotonic() if heard else time.monotonic() - 60.0)
        self.scripts = {"hold": deque(hold), "land": deque(land)}
        self.calls: list[str] = []
        self.heard, self.mode_after = heard, mode_after

    async def _answer(self, what: str) -> None:
        self.calls.append(what)
        if self.heard:
            self.cells.position_at = time.monotonic()
        script = self.scripts[what]
        answer = script.popleft() if len(script) > 1 else script[0]  # the last one repeats
        if answer is not None and self.mode_after is not None:
            self.cells.flight_mode = self.mode_after
        if answer is not None:
            raise answer

    async def hold(self, request_timeout_s: float) -> None:
        await self._answer("hold")

    async def land(self, wait: bool, request_timeout_s: float) -> None:
        await self._answer("land")


async def command(fc: ScriptedFC, action: str = "hold") -> str:
    fake: Any = fc  # the supervisor reads only what the stand-in has
    return await sup.Supervisor(fake, None, link_timeout_s=1.5)._command(action)


async def test_lost_requests_are_retried_while_the_autopilot_is_heard() -> None:
    fc = ScriptedFC(hold=[LOST, None], land=[LOST])
    done = await command(fc)
    assert fc.calls == ["hold", "land", "hold"]
    assert done == ("commanded Hold (Hold failed: offboard stop (hold) refused: TIMEOUT; "
                    "Land failed: offboard stop (hold) refused: TIMEOUT)")


async def test_a_silent_autopilot_is_asked_once() -> None:
    fc = ScriptedFC(hold=[LOST], land=[None], heard=False)
    done = await command(fc)
    assert fc.calls == ["hold"]
    assert done == "no safe action could be commanded (Hold failed: offboard stop (hold) " \
                   "refused: TIMEOUT)"


async def test_a_refusal_is_not_asked_again_and_the_other_action_follows() -> None:
    fc = ScriptedFC(hold=[DENIED], land=[LOST, None])
    done = await command(fc)
    assert fc.calls == ["hold", "land", "land"]
    assert done.startswith("commanded Land (Hold failed: offboard stop (hold) refused: DENIED;")


async def test_both_refused_ends_without_a_safe_action() -> None:
    fc = ScriptedFC(hold=[DENIED], land=[DENIED])
    done = await command(fc, action="land")
    assert fc.calls == ["land", "hold"]
    assert done.startswith("no safe action could be commanded (Land failed:")


async def test_a_lost_ack_of_a_mode_change_is_taken_from_the_heartbeat() -> None:
    fc = ScriptedFC(hold=[LOST], land=[None], mode_after="HOLD")
    done = await command(fc)
    assert fc.calls == ["hold"]
    assert done.endswith("; the autopilot shows HOLD")


async def test_retries_end_with_the_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sup, "SAFE_ACTION_BUDGET_S", -1.0)  # the first failure is past it
    fc = ScriptedFC(hold=[LOST], land=[LOST])
    done = await command(fc)
    assert fc.calls == ["hold"]
    assert done.startswith("no safe action could be commanded")
    monkeypatch.setattr(sup, "SAFE_ACTION_BUDGET_S", 60.0)
    fc = ScriptedFC(hold=[LOST], land=[LOST])
    done = await command(fc)
    assert len(fc.calls) == sup.SAFE_ACTION_TRIES  # however fast they fail
    assert done == ("no safe action could be commanded (Hold failed: offboard stop (hold) "
                    "refused: TIMEOUT (x4); Land failed: offboard stop (hold) refused: TIMEOUT (x4))")
