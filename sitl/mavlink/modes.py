"""PX4 flight modes and their HEARTBEAT encoding (custom_mode = main << 16 | sub << 24)."""

from __future__ import annotations

from enum import Enum

from pymavlink.dialects.v20 import common as mav


class FlightMode(Enum):
    """PX4 main/sub modes. Values are (main, sub)."""

    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_READY = (4, 1)
    AUTO_TAKEOFF = (4, 2)
    AUTO_LOITER = (4, 3)  # "Hold"
    AUTO_MISSION = (4, 4)
    AUTO_RTL = (4, 5)
    AUTO_LAND = (4, 6)
    ACRO = (5, 0)
    OFFBOARD = (6, 0)
    STABILIZED = (7, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> FlightMode | None:
        for mode in cls:
            if mode.value == (main, sub):
                return mode
        if main == 4 and sub == 0:  # PX4 treats AUTO without a sub mode as Hold
            return cls.AUTO_LOITER
        return None

    @property
    def main_mode(self) -> int:
        return int(self.value[0])

    @property
    def is_auto(self) -> bool:
        return self.main_mode == 4

    def base_mode(self, armed: bool) -> int:
        """HEARTBEAT base_mode as a PX4 SITL reports it (Hold disarmed 0x1D, OFFBOARD armed 0x91)."""
        flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.is_auto:
            flags |= mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
        elif self in (FlightMode.MANUAL, FlightMode.ALTCTL, FlightMode.POSCTL, FlightMode.ACRO,
                      FlightMode.STABILIZED):
            flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if armed:
            flags |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return int(flags)


# Modes that need a pilot's sticks; this emulator has no RC, so PX4 would refuse them.
NEEDS_RC = frozenset({FlightMode.MANUAL, FlightMode.ALTCTL, FlightMode.POSCTL, FlightMode.ACRO,
                      FlightMode.STABILIZED})
