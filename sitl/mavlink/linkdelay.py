"""An emulated link latency: what a serial or UDP link to the companion adds, seeded and in order."""

from __future__ import annotations

import asyncio
import random
from collections import deque
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")

MAX_DELAY_S = 5.0  # s; a link slower than this is a lost link, which the failsafes cover
MAX_QUEUED = 4096  # packets in flight; beyond it the newest are dropped (PX4 counts overruns)


class LinkDelay:
    """Delay D +/- J for packets sent at wall time t, first in, first out.

    The delay wanders between D - J and D + J: a new target drawn uniformly every 2 J (at least
    10 ms), followed linearly. It then changes by at most 1 s per s, so packets never overtake
    one another (a link is a queue) and the mean stays D; a per-packet draw would have to be
    clamped to keep the order, which skews the delay towards D + J at telemetry rates.
    """

    def __init__(self, delay_s: float, jitter_s: float = 0.0, seed: int = 0) -> None:
        if not 0.0 <= delay_s <= MAX_DELAY_S:
            raise ValueError(f"link delay must lie in [0, {MAX_DELAY_S * 1e3:g}] ms, "
                             f"got {delay_s * 1e3:g}")
        if not 0.0 <= jitter_s <= delay_s:
            raise ValueError(f"link jitter must lie in [0, delay] = [0, {delay_s * 1e3:g}] ms, "
                             f"got {jitter_s * 1e3:g}")
        self.delay_s = delay_s
        self.jitter_s = jitter_s
        self._rng = random.Random(seed)
        self._period = max(2.0 * jitter_s, 0.01)
        self._t0: float | None = None
        self._a = self._b = delay_s  # the delay at the start and end of the current period
        self._last_due = float("-inf")

    def _delay_at(self, t: float) -> float:
        if self.jitter_s == 0.0:
            return self.delay_s
        if self._t0 is None:
            self._t0 = t
            self._b = self._draw()
        if t >= self._t0 + 2.0 * self._period:  # idle (or paused) for a while: start afresh
            self._t0, self._a, self._b = t, self._draw(), self._draw()
        elif t >= self._t0 + self._period:
            self._t0 += self._period
            self._a, self._b = self._b, self._draw()
        return self._a + (self._b - self._a) * (t - self._t0) / self._period

    def _draw(self) -> float:
        return self.delay_s + self._rng.uniform(-self.jitter_s, self.jitter_s)

    def due(self, t: float) -> float:
        """When a packet sent at wall time t (s) arrives; never before the one sent before it."""
        self._last_due = max(self._last_due, t + self._delay_at(t))
        return self._last_due


class DelayedQueue(Generic[T]):
    """Items handed on `delay` after they were put, in order, on the event loop; bounded."""

    def __init__(self, delay: LinkDelay, loop: asyncio.AbstractEventLoop,
                 deliver: Callable[[T], None]) -> None:
        self.delay = delay
        self.dropped = 0  # items refused because MAX_QUEUED were already in flight
        self._loop = loop
        self._deliver = deliver
        self._items: deque[tuple[float, T]] = deque()
        self._timer: asyncio.TimerHandle | None = None

    def put(self, item: T) -> None:
        if len(self._items) >= MAX_QUEUED:
            self.dropped += 1
            return
        due = self.delay.due(self._loop.time())
        self._items.append((due, item))
        if self._timer is None:
            self._timer = self._loop.call_at(due, self._flush)

    def take_all(self) -> list[T]:
        """Everything still in flight, oldest first, now (the queue is left empty)."""
        items = [item for _, item in self._items]
        self._items.clear()
        return items

    def _flush(self) -> None:
        self._timer = None
        now = self._loop.time()
        while self._items and self._items[0][0] <= now:
            self._deliver(self._items.popleft()[1])
        if self._items:
            self._timer = self._loop.call_at(self._items[0][0], self._flush)

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
