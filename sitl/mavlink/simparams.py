"""What the SIM_* parameters (and PX4's SENS_BOARD_*_OFF) do to the engine: their one owner.

params/mavlink.yaml is the table of their names, types, ranges, defaults and units (what a
ground station sees); this module says what each means: the engine fault channel it drives
(sitl/layout.py) and the scaling from the parameter's unit to the channel's, the hook that
applies a change (ramped over SIM_FLT_RAMP), the estimate switch behind SIM_EST_PROF and
SIM_EST_DELAY, and MAV_CMD_INJECT_FAILURE's motor failures (SYS_FAILURE_EN, SIM_THR_EFF<n>).
SIM_BAT_DRAIN and SIM_BAT_MIN_PCT belong to the battery model (battery.py).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from sitl import layout as L
from sitl.engine import Engine
from sitl.estimate import EstimateProfile, estimate_label, load_estimate, shipped_estimates
from sitl.faults import Fault, Wind
from sitl.mavlink.commander import ACCEPTED, DENIED, UNSUPPORTED
from sitl.mavlink.params import ParamTable

# the server's logger: these log lines came from there and keep its name in `sitl run`'s log
log = logging.getLogger("sitl.mavlink.server")

Emit = Callable[[int, str], None]  # (MAV_SEVERITY, text) -> STATUSTEXT

_DEG = math.pi / 180.0  # rad per degree
MOTORS = (1, 2, 3, 4)  # PX4 quad-X motor numbers


@dataclass(frozen=True)
class ChannelParam:
    """A parameter that sets one engine fault channel's target."""

    name: str
    channel: int
    degrees: bool = False  # the parameter is in degrees, the channel in radians (PX4's SENS_*)

    def to_engine(self, value: float) -> float:
        """The channel value a parameter value means."""
        return value * _DEG if self.degrees else value

    def from_engine(self, value: float) -> float:
        """The parameter value a channel value shows."""
        return math.degrees(value) if self.degrees else value


def thrust_param(motor: int) -> str:
    """The parameter holding motor `motor`'s (PX4 numbering) healthy thrust efficiency."""
    return f"SIM_THR_EFF{motor}"


CHANNEL_PARAMS: tuple[ChannelParam, ...] = (
    *(ChannelParam(thrust_param(m), L.CH_THRUST + m - 1) for m in MOTORS),
    ChannelParam("SIM_ROLL_BIAS", L.CH_ROLL_BIAS), ChannelParam("SIM_PITCH_BIAS", L.CH_PITCH_BIAS),
    ChannelParam("SIM_WIND_N", L.CH_WIND), ChannelParam("SIM_WIND_E", L.CH_WIND + 1),
    ChannelParam("SIM_WIND_D", L.CH_WIND + 2), ChannelParam("SIM_WIND_GUST", L.CH_GUST),
    ChannelParam("SIM_EST_BIAS_N", L.CH_EST_BIAS), ChannelParam("SIM_EST_BIAS_E", L.CH_EST_BIAS + 1),
    ChannelParam("SIM_EST_BIAS_D", L.CH_EST_BIAS + 2),
    # PX4's board-rotation offsets are in degrees; the engine's channels in radians
    ChannelParam("SENS_BOARD_X_OFF", L.CH_BOARD_ROLL, degrees=True),
    ChannelParam("SENS_BOARD_Y_OFF", L.CH_BOARD_PITCH, degrees=True),
)
RAMP_PARAM = "SIM_FLT_RAMP"  # s: a channel parameter's change ramps over this long
ESTIMATE_PARAMS = ("SIM_EST_PROF", "SIM_EST_DELAY")


def bind_channels(params: ParamTable, engine: Engine, faults: Sequence[Fault], seed: int) -> None:
    """Show the configured faults in the channel parameters, and hook each parameter to its
    channel; without a configured wind, give vehicle 0 a gust shape (seeded by `seed`) so
    SIM_WIND_GUST can switch gusts on."""
    if not any(isinstance(f, Wind) for f in faults):
        engine.state.gusts[0] = Wind(seed=seed).gust_shape()
    for p in CHANNEL_PARAMS:  # a ground station reads the configured faults
        params.force(p.name, p.from_engine(float(engine.state.faults[0, p.channel, L.TARGET])))
        params.on_change(p.name, _channel_hook(params, engine, p))


def _channel_hook(params: ParamTable, engine: Engine, p: ChannelParam) -> Callable[[float], None]:
    def hook(value: float) -> None:
        target = p.to_engine(value)
        engine.set_channel(p.channel, target, params[RAMP_PARAM])
        log.info("fault channel %d -> %g", p.channel, target)
    return hook


class EstimateSwitch:
    """SIM_EST_PROF (a shipped profile's index, in shipped_estimates() order) and SIM_EST_DELAY (s):
    a change switches the estimator at once, its noise stream continuing from the same seed."""

    def __init__(self, params: ParamTable, engine: Engine, seed: int, announce: Emit) -> None:
        self.params = params
        self.engine = engine
        self.seed = seed
        self.announce = announce
        self.estimates = shipped_estimates()

    def show(self, estimate: EstimateProfile) -> None:
        """SIM_EST_PROF shows the start-up profile when it is a shipped one."""
        if estimate.name in self.estimates:
            self.params.force("SIM_EST_PROF", self.estimates.index(estimate.name))

    def bind(self, estimate: EstimateProfile) -> None:
        """SIM_EST_DELAY shows the start-up profile's delay; from now on both parameters switch."""
        self.params.force("SIM_EST_DELAY", estimate.delay_s)
        for name in ESTIMATE_PARAMS:
            self.params.on_change(name, self.hook)

    def hook(self, _value: float) -> None:
        index = int(self.params["SIM_EST_PROF"])
        if not 0 <= index < len(self.estimates):
            log.warning("SIM_EST_PROF %d: no such profile (0..%d)", index, len(self.estimates) - 1)
            return
        profile = load_estimate(self.estimates[index]).with_delay(
            float(self.params["SIM_EST_DELAY"]))
        self.engine.set_estimate(profile, seed=self.seed)
        self.announce(6, f"estimate {estimate_label(profile)}")
        log.info("estimate -> %s", estimate_label(profile))


def inject_failure(params: ParamTable, engine: Engine, emit: Emit, p: Sequence[float]) -> int:
    """MAV_CMD_INJECT_FAILURE (p: the command's params): motor OFF steps the rotor's thrust
    channel to 0, OK back to its SIM_THR_EFF<n>; instance 0 = every motor. Needs
    SYS_FAILURE_EN = 1. Returns the MAV_RESULT."""
    if int(params["SYS_FAILURE_EN"]) != 1:
        emit(mav.MAV_SEVERITY_WARNING, "Failure injection disabled")
        return DENIED
    unit, kind, instance = p[0], p[1], p[2]
    if unit != mav.FAILURE_UNIT_SYSTEM_MOTOR or kind not in (mav.FAILURE_TYPE_OK,
                                                             mav.FAILURE_TYPE_OFF):
        return UNSUPPORTED
    motors = list(MOTORS) if instance == 0 else [int(instance)] if instance in MOTORS else []
    if not motors:
        return DENIED
    off = kind == mav.FAILURE_TYPE_OFF
    for m in motors:
        engine.set_channel(L.CH_THRUST + m - 1, 0.0 if off else params[thrust_param(m)])
        emit(mav.MAV_SEVERITY_WARNING, f"Failure injection: motor {m} {'off' if off else 'ok'}")
    return ACCEPTED
