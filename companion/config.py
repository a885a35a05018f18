"""params/companion.yaml: the Tracker's rates, gains and limits, checked on load.

Tuned gains (params/tuned-gains.yaml, written by `companion tune`) override a method's default
gains for the FC profile they were tuned on.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, PositiveInt, model_validator

from mtcommon.data import params_dir
from mtcommon.yamlio import FileError, read_yaml, validated


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Gains(_Strict):
    kp: float = Field(ge=0.0)  # proportional, on the (predicted) deviation
    ki: float = Field(ge=0.0)  # integral, per step
    kd: float = Field(ge=0.0)  # derivative, on the change of deviation over one step


class Limits(_Strict):
    correction_max_m: PositiveFloat
    correction_speed_max_m_s: PositiveFloat
    integral_max_m: PositiveFloat
    speed_max_m_s: PositiveFloat
    prediction_jump_max_m: PositiveFloat


class Monitor(_Strict):
    delta_m: PositiveFloat  # the paper's delta: a prediction further off invalidates the model
    relearn: bool = True
    # fixed: one miss beyond delta invalidates (the paper). measured: against the error level
    # measured in flight, max(delta, sigmas x the running RMS miss, at most delta_max_m), and
    # only `consecutive` misses in a row: noisy estimates make isolated large misses, a stale
    # model persistent ones
    level: Literal["fixed", "measured"] = "fixed"
    sigmas: float = Field(default=3.0, gt=0.0, le=10.0)
    consecutive: int = Field(default=3, ge=1, le=50)
    delta_max_m: PositiveFloat = 0.1
    window_steps: int = Field(default=200, ge=2, le=10_000)  # the running RMS's time constant


class Lookahead(_Strict):
    horizon: PositiveInt  # steps the model's forecast reaches
    step_gain: float = Field(gt=0.0, le=1.0)  # share of the predicted error corrected per step
    # before K samples: the non-learned rule; the look-ahead through the unadapted meta-model
    # (prior); or through the meta-model adapted every step on the samples so far (adapt: the
    # ridge adaptation is centred on the meta-learned layer, so a few samples move it a little)
    before_k: Literal["rule", "prior", "adapt"] = "rule"
    # measured: the forecast is corrected by the model's own bias, measured every step by
    # replaying the last `horizon` setpoints actually sent from the state observed that long ago
    # and comparing with the states observed since (offset-free prediction: a model that is a
    # little wrong about the fault no longer leaves its error as a steady deviation)
    bias: Literal["none", "measured"] = "none"
    bias_window_steps: int = Field(default=20, ge=1, le=10_000)  # its running mean's span, applied
                                                                # once that many are measured
    # the forecast's error against the path: `time`, the desired point at each forecast time
    # (the vehicle is held to the clock); `path`, the path's closest point to each forecast
    # position (only the distance from the path counts, as the deviation is scored: a vehicle
    # whose FC lags may trail the clock along the path instead of being pushed to catch it up)
    error: Literal["time", "path"] = "time"
    # the forecast error the correction integrates, averaged over `answered`, the second half
    # of the horizon (the vehicle has answered the setpoint by then), or the whole `horizon`
    # (its early steps answer the correction less: a lower gain at high frequency, where the
    # px4 profile's correction chattered at about 2 Hz, docs/tracker.md)
    averaged: Literal["answered", "horizon"] = "answered"
    # the product guard. `rule`: the non-learned rule flies while the adapted model forecasts
    # worse than the rule's own assumption about the vehicle (it follows a shift of its setpoint
    # at once, offset by a steady error: what a PID on the observed deviation corrects for). Both
    # forecasts are replayed over the last `horizon` steps from the state observed that long ago
    # through the setpoints actually sent, and their mean square misses of the states observed
    # since are averaged over `guard_window_steps` (docs/tracker.md)
    guard: Literal["none", "rule"] = "none"
    guard_window_steps: int = Field(default=40, ge=1, le=10_000)
    # m/s: the correction's vertical rate |c_z(k+1) - c_z(k)| / dt at most this (None: only
    # correction_speed_max). The correction's step enters the velocity setpoint as its rate, and
    # a vertical velocity loop faster than the one the model was trained on (PX4's
    # MPC_Z_VEL_P_ACC 6 where the model knew 4) answered it so strongly that the look-ahead
    # chased its own answer: a 3-10 Hz limit cycle of c_z worth 4 cm a step (docs/tracker.md)
    vertical_rate_max_m_s: float | None = Field(default=None, gt=0.0, le=10.0)


Law = Literal["none", "observed", "paper", "lookahead"]


class Profile(_Strict):
    """Per-FC-profile overrides of a method (a slower FC needs a longer look-ahead)."""

    lookahead: Lookahead | None = None


class Method(_Strict):
    law: Law
    gains: Gains = Gains(kp=0.0, ki=0.0, kd=0.0)
    velocity: Literal["difference", "feedforward"] = "difference"
    monitor: Monitor | None = None
    lookahead: Lookahead | None = None
    # compensate: the state's age (the estimate's delay and the link's) is read, samples pair
    # each state with the setpoint that drove it, forecasts start when the state was valid
    latency: Literal["ignore", "compensate"] = "ignore"
    # s: the velocity is made consistent with the position stream over about this long (a
    # complementary filter, docs/tracker.md); None: the estimate's velocity as received
    velocity_filter_s: float | None = Field(default=None, gt=0.0, le=10.0)
    # scenario: the axes the scenario asks for (the paper corrects only x-y on its roll-bias
    # experiments); xyz: every axis, always (the product: every row is scored in 3-D)
    axes: Literal["scenario", "xyz"] = "scenario"
    profiles: dict[str, Profile] = {}

    def for_profile(self, fc: str | None) -> Method:
        """This method with the overrides of FC profile `fc` applied."""
        prof = self.profiles.get(fc or "")
        if prof is None or prof.lookahead is None:
            return self
        return self.model_copy(update={"lookahead": prof.lookahead})

    @model_validator(mode="after")
    def _parts(self) -> Method:
        if self.law == "lookahead" and self.lookahead is None:
            raise ValueError("law lookahead needs a `lookahead` block")
        if self.law in ("none", "observed") and self.monitor is not None:
            raise ValueError(f"law {self.law} has no predictor to monitor")
        return self

    @property
    def uses_predictor(self) -> bool:
        return self.law in ("paper", "lookahead")


class FlightLimits(_Strict):
    """What `companion fly` tolerates before it ends the flight in Hold."""

    # m: further than this from the path (the closest point of the mission, or the transfer
    # leg) ends the flight. Above the largest deviation measured in flight (0.45 m: the slalom
    # uncorrected under F1* on the PX4-like SITL; 0.25 m with the rule; 0.78 m once, no fault,
    # on a machine loaded 3x its cores) and below what a hijacked vehicle reaches (3.9 m)
    corridor_m: float = Field(default=1.0, ge=0.1, le=20.0)


class TrackerConfig(_Strict):
    rate_hz: PositiveFloat
    support_k: PositiveInt
    history_window: PositiveInt
    # m of arc either side of the vehicle's progress searched for its closest point: more than
    # a step's travel at the speed limit (0.25 m), less than the arc between two passes of a
    # path that comes back near itself
    closest_window_m: PositiveFloat
    limits: Limits
    methods: dict[str, Method]
    flight: FlightLimits = FlightLimits()

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @model_validator(mode="after")
    def _window(self) -> TrackerConfig:
        if self.history_window < self.support_k:
            raise ValueError(f"history_window {self.history_window} is below support_k "
                             f"{self.support_k}")
        return self

    def method(self, name: str) -> Method:
        if name not in self.methods:
            raise FileError(f"no method {name!r} in the companion parameters "
                            f"(known: {', '.join(self.methods)})")
        return self.methods[name]


class _TunedFile(_Strict):
    """params/tuned-gains.yaml: {fc profile: {variant: gains}} and how they were obtained."""

    provenance: dict[str, str | int | float | list[str]] = {}
    gains: dict[str, dict[str, Gains]]


def load_tracker_config(path: str | Path | None = None) -> TrackerConfig:
    p = Path(path) if path is not None else params_dir() / "companion.yaml"
    data, root = read_yaml(p)
    return validated(TrackerConfig, data, p, root,
                     "the companion parameters are a mapping (rate_hz, limits, methods, ...)")


def tuned_gains_path() -> Path:
    return params_dir() / "tuned-gains.yaml"


def load_tuned_gains(path: str | Path | None = None) -> dict[str, dict[str, Gains]]:
    """{fc profile: {variant: gains}}; empty when the file does not exist."""
    p = Path(path) if path is not None else tuned_gains_path()
    if not p.exists():
        return {}
    data, root = read_yaml(p)
    return validated(_TunedFile, data, p, root, "expected `gains:` by FC profile").gains


def _delay_ms(label: str) -> float | None:
    """The delay of an estimate label (`mocap@50ms`: 50.0; `mocap`: 0.0), None if unreadable."""
    _, at, delay = label.partition("@")
    if not at:
        return 0.0
    try:
        return float(delay.removesuffix("ms"))
    except ValueError:
        return None


def tuned_key(table: dict[str, dict[str, Gains]], fc: str | None, key: str,
              estimate: str = "ideal") -> str:
    """Which tuned gains a variant flies under an estimate profile: those tuned under the
    profile at the latency nearest the one flown (`key@mocap@50ms` for mocap@40ms, `key@mocap`
    for mocap@20ms; a tie takes the shorter latency), else `key` (tuned on the truth).

    The latency decides because it changes what the correction should do (issue 12's sweep:
    on PX4 under mocap, `best` with the gains tuned without latency lost the weak roll biases
    drawn with 15-60 ms to the rule and won every one drawn below 15 ms)."""
    if estimate == "ideal":
        return key
    mine = table.get(fc or "", {})
    if f"{key}@{estimate}" in mine:
        return f"{key}@{estimate}"
    profile = estimate.split("@", 1)[0]
    flown = _delay_ms(estimate)
    tuned = {d: k for k in mine
             if (k == f"{key}@{profile}" or k.startswith(f"{key}@{profile}@"))
             and (d := _delay_ms(k.split("@", 1)[1])) is not None}
    if not tuned or flown is None:
        return key
    return tuned[min(tuned, key=lambda d: (abs(d - flown), d))]


def method_for(cfg: TrackerConfig, name: str, fc: str | None = None, *,
               gains_key: str | None = None,
               tuned: dict[str, dict[str, Gains]] | None = None,
               estimate: str = "ideal") -> Method:
    """Method `name` with the gains tuned for FC profile `fc` (under `gains_key`, default the
    method's name) and the estimate profile flown (`tuned_key`), or its defaults where none
    were tuned."""
    m = cfg.method(name).for_profile(fc)
    table = load_tuned_gains() if tuned is None else tuned
    g = table.get(fc or "", {}).get(tuned_key(table, fc, gains_key or name, estimate))
    return m if g is None else m.model_copy(update={"gains": g})

