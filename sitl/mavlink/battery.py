"""The simulated battery: a charge that drains while armed, and the pack's electrics from it.

SIM_BAT_DRAIN (s from full to empty while armed) and SIM_BAT_MIN_PCT (where draining stops)
set the drain; BAT_LOW_THR and BAT_CRIT_THR the warning levels. The voltage follows the
charge and the current the thrust being produced; both are indicative only.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mav

from sitl.mavlink.params import ParamTable
from sitl.vehicle import Vehicle

_HOVER_POWER_W_PER_KG = 170.0  # typical multirotor hover power; the current is indicative only
OK, LOW, CRITICAL = 0, 1, 2  # warning levels


class Battery:
    """The charge of vehicle 0's pack and the charge drawn from it (mAh), in simulated time."""

    def __init__(self, params: ParamTable, vehicle: Vehicle, t: float) -> None:
        self.params = params
        self.vehicle = vehicle
        self.remaining = 1.0  # fraction
        self.consumed_mah = 0.0
        self._last_t = t  # when the electrics were last integrated

    @property
    def level(self) -> int:
        """OK, LOW (below BAT_LOW_THR) or CRITICAL (below BAT_CRIT_THR)."""
        return CRITICAL if self.remaining < self.params["BAT_CRIT_THR"] else (
            LOW if self.remaining < self.params["BAT_LOW_THR"] else OK)

    @property
    def charge_state(self) -> int:
        """BATTERY_STATUS's MAV_BATTERY_CHARGE_STATE."""
        level = self.level
        return int(mav.MAV_BATTERY_CHARGE_STATE_CRITICAL if level == CRITICAL
                   else mav.MAV_BATTERY_CHARGE_STATE_LOW if level == LOW
                   else mav.MAV_BATTERY_CHARGE_STATE_OK)

    def drain(self, dt: float, armed: bool) -> None:
        """`dt` seconds passed: armed, the charge drains, down to SIM_BAT_MIN_PCT."""
        floor = self.params["SIM_BAT_MIN_PCT"] / 100.0
        if armed and self.remaining > floor:
            self.remaining = max(floor, self.remaining - dt / self.params["SIM_BAT_DRAIN"])

    def electrics(self, t: float, armed: bool, mean_motor_command: float) -> tuple[float, float]:
        """Pack voltage (V) and current (A) at time `t` from the charge and the mean motor
        command (fraction of maximum thrust); the current since the last call is counted in
        consumed_mah."""
        v = self.vehicle
        volts = v.battery_cells * (3.5 + 0.7 * self.remaining)
        rel = mean_motor_command / v.hover_thrust
        watts = _HOVER_POWER_W_PER_KG * v.mass * max(rel, 0.0) ** 1.5
        amps = watts / volts if armed else 0.0
        self.consumed_mah += amps * max(0.0, t - self._last_t) / 3.6
        self._last_t = t
        return volts, amps
