"""The autopilot's clock as seen from the companion, so that a sample's age can be known.

The autopilot stamps its state messages with the time the estimate was valid (time_boot_ms,
its boot clock: simulated seconds on a SITL). To know how old a sample is, the companion needs
the autopilot's *current* time. MAVLink's TIMESYNC estimates the offset from round trips; here
the same offset is estimated one way, from the messages the autopilot stamps with its current
time when it sends them (SYSTEM_TIME; TIMESYNC requests it initiates): offset = autopilot time −
scale × local receive time, the largest of a recent window being the least delayed delivery
(an NTP-style minimum filter). What it cannot see is the link's minimum one-way latency (below a
millisecond on UDP loopback, a few on a serial link), so ages are low by that much.
"""

from __future__ import annotations

from collections import deque

import numpy as np

# Stamps kept: two seconds of TIMESYNC requests (10 Hz from PX4 and the SITL). The autopilot's
# rate is fitted over them: a SITL on a loaded machine runs slower than its speed factor says.
WINDOW = 20
MIN_SPAN_S = 0.5  # local seconds of stamps before the rate is fitted rather than assumed
MAX_AGE_S = 0.5  # an age beyond this is a clock glitch, not a sample (the link monitor acts first)


class AutopilotClock:
    """Maps this process's monotonic clock (s) to the autopilot's boot clock (s)."""

    def __init__(self, scale: float = 1.0) -> None:
        if not scale > 0:
            raise ValueError(f"the clock scale must be positive, got {scale}")
        self.scale = scale  # autopilot seconds per local second (a SITL's speed factor)
        self._stamps: deque[tuple[float, float]] = deque(maxlen=WINDOW)  # (local, autopilot)
        self._fit: tuple[float, float] | None = None  # (rate, offset) from the stamps

    @property
    def synced(self) -> bool:
        return bool(self._stamps)

    def stamp(self, autopilot_s: float, local_s: float) -> None:
        """The autopilot said its time was `autopilot_s` in a message received at `local_s`."""
        if self._stamps and autopilot_s < self._stamps[-1][1]:
            self._stamps.clear()  # the autopilot rebooted (or its clock jumped back)
            self._fit = None
        self._stamps.append((local_s, autopilot_s))
        # fitted here, at the stamps' 10 Hz, not at every control step that asks the time
        k = self.rate()
        self._fit = (k, max(a - k * t for t, a in self._stamps))

    def rate(self) -> float:
        """Autopilot seconds per local second: fitted over the stamps, within half and twice
        the nominal scale (a wild fit is a glitch), else the nominal scale."""
        if len(self._stamps) < 5 or self._stamps[-1][0] - self._stamps[0][0] < MIN_SPAN_S:
            return self.scale
        local = np.array([s[0] for s in self._stamps])
        auto = np.array([s[1] for s in self._stamps])
        slope = float(np.polyfit(local - local[0], auto - auto[0], 1)[0])
        return min(2.0 * self.scale, max(0.5 * self.scale, slope))

    def now(self, local_s: float) -> float | None:
        """The autopilot's time at local time `local_s`, None before the first stamp."""
        if self._fit is None:
            return None
        k, offset = self._fit  # the least delayed stamp gives the offset (a minimum filter)
        return offset + k * local_s

    def age(self, valid_s: float | None, local_s: float) -> float:
        """How old (autopilot seconds) a sample valid at `valid_s` is at local time `local_s`;
        0 where it cannot be known (no stamp yet, no timestamp, a clock glitch)."""
        now = self.now(local_s)
        if now is None or valid_s is None:
            return 0.0
        age = now - valid_s
        return age if 0.0 <= age <= MAX_AGE_S else 0.0
