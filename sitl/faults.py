"""Faults: small objects hooked where they act, with an onset time and an optional ramp.

A fault names the engine channels it drives (`targets`); the engine ramps each channel from
its healthy value to the target, starting at `onset_s`, over `ramp_s` (0 = a step). Motor
numbers are PX4's quad-X numbers (1 front-right, 2 rear-left, 3 front-left, 4 rear-right);
`paper_propeller` translates the paper's numbering (see docs/faults.md).
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from mtcommon.data import resolve
from mtcommon.yamlio import Located, ParamsError, load_located
from sitl import layout as L

# The paper's "+"-frame propellers (Kumar et al. numbering: 1 front, then counter-clockwise seen
# from above: 2 left, 3 back, 4 right; 1 and 3 spin one way, 2 and 4 the other), turned 45 degrees
# clockwise onto PX4's quad-X. Neighbours stay neighbours and spin pairs stay pairs.
PAPER_TO_PX4_MOTOR: Mapping[int, int] = {1: 1, 2: 3, 3: 2, 4: 4}


class Hook(StrEnum):
    """Where in the engine a fault acts."""

    ROTOR_THRUST = "rotor_thrust"  # physics: each rotor's thrust and drag torque
    ATTITUDE_SETPOINT = "attitude_setpoint"  # controller: the commanded roll and pitch angles
    AIRFLOW = "airflow"  # physics: the air velocity the drag terms see
    ESTIMATE = "estimate"  # sensor side: the state estimate the controller and telemetry see


@dataclass(frozen=True, kw_only=True)
class Fault(ABC):
    """A fault with an onset (s, simulated time) and a ramp duration (s, 0 = step)."""

    onset_s: float = 0.0
    ramp_s: float = 0.0

    kind: ClassVar[str]
    hook: ClassVar[Hook]

    def __post_init__(self) -> None:
        for name in ("onset_s", "ramp_s"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{self.kind}: {name} must be a finite number >= 0, got {value}")
        self.check()

    @abstractmethod
    def check(self) -> None:
        """Raise ValueError naming the field if a value is outside its physical range."""

    @abstractmethod
    def targets(self) -> dict[int, float]:
        """Engine channel -> value once the fault has fully developed."""


@dataclass(frozen=True, kw_only=True)
class ThrustLoss(Fault):
    """Rotor `rotor` (PX4 numbering) delivers `efficiency` of its commanded thrust and torque."""

    rotor: int
    efficiency: float

    kind: ClassVar[str] = "thrust_loss"
    hook: ClassVar[Hook] = Hook.ROTOR_THRUST

    @classmethod
    def paper(cls, propeller: int, efficiency: float, **timing: float) -> ThrustLoss:
        """The fault the paper calls `efficiency` thrust on its propeller `propeller`."""
        if propeller not in PAPER_TO_PX4_MOTOR:
            raise ValueError(f"thrust_loss: paper_propeller must be 1..4, got {propeller}")
        return cls(rotor=PAPER_TO_PX4_MOTOR[propeller], efficiency=efficiency, **timing)

    def check(self) -> None:
        if self.rotor not in (1, 2, 3, 4):
            raise ValueError(f"thrust_loss: rotor must be 1..4 (PX4 numbering), got {self.rotor}")
        if not 0.0 <= self.efficiency <= 1.0:
            raise ValueError(f"thrust_loss: efficiency must lie in [0, 1], got {self.efficiency}")

    def targets(self) -> dict[int, float]:
        return {L.CH_THRUST + self.rotor - 1: self.efficiency}


@dataclass(frozen=True, kw_only=True)
class AttitudeBias(Fault):
    """A constant bias (rad) added to the commanded roll and pitch angles."""

    roll_rad: float = 0.0
    pitch_rad: float = 0.0

    kind: ClassVar[str] = "attitude_bias"
    hook: ClassVar[Hook] = Hook.ATTITUDE_SETPOINT

    def check(self) -> None:
        for name in ("roll_rad", "pitch_rad"):
            value = getattr(self, name)
            if not math.isfinite(value) or abs(value) > 0.6:
                raise ValueError(f"attitude_bias: {name} must lie in [-0.6, 0.6] rad, got {value}")

    def targets(self) -> dict[int, float]:
        return {L.CH_ROLL_BIAS: self.roll_rad, L.CH_PITCH_BIAS: self.pitch_rad}


@dataclass(frozen=True, kw_only=True)
class Wind(Fault):
    """Constant wind (NED, m/s) with sinusoidal gusts of RMS `gust_m_s` per horizontal axis."""

    north_m_s: float = 0.0
    east_m_s: float = 0.0
    down_m_s: float = 0.0
    gust_m_s: float = 0.0
    gust_period_s: float = 5.0
    seed: int = 0

    kind: ClassVar[str] = "wind"
    hook: ClassVar[Hook] = Hook.AIRFLOW

    def check(self) -> None:
        speed = math.sqrt(self.north_m_s**2 + self.east_m_s**2 + self.down_m_s**2)
        if not math.isfinite(speed) or speed > 25.0:
            raise ValueError(f"wind: mean wind must be at most 25 m/s, got {speed:.1f}")
        if not 0.0 <= self.gust_m_s <= 10.0:
            raise ValueError(f"wind: gust_m_s must lie in [0, 10], got {self.gust_m_s}")
        if not 0.2 <= self.gust_period_s <= 120.0:
            raise ValueError(f"wind: gust_period_s must lie in [0.2, 120], got {self.gust_period_s}")

    def targets(self) -> dict[int, float]:
        return {L.CH_WIND: self.north_m_s, L.CH_WIND + 1: self.east_m_s,
                L.CH_WIND + 2: self.down_m_s, L.CH_GUST: self.gust_m_s}

    def gust_shape(self) -> npt.NDArray[np.float64]:
        """(3 axes, components, [omega rad/s, phase rad, weight]) for the engine's gust table."""
        rng = np.random.default_rng(self.seed)
        base = 2.0 * math.pi / self.gust_period_s
        ratios = np.array([1.0, 2.7, 6.1])  # incommensurate: no short repeat
        weights = np.array([0.8, 0.5, 0.3])
        weights = weights / math.sqrt(float(np.sum(weights**2)) / 2.0)  # RMS of the sum = 1
        shape = np.empty((3, L.N_GUST_COMPONENTS, 3))
        for axis, scale in enumerate((1.0, 1.0, 0.3)):  # vertical gusts are weaker
            shape[axis, :, L.G_OMEGA] = base * ratios * rng.uniform(0.8, 1.25, L.N_GUST_COMPONENTS)
            shape[axis, :, L.G_PHASE] = rng.uniform(0.0, 2.0 * math.pi, L.N_GUST_COMPONENTS)
            shape[axis, :, L.G_WEIGHT] = scale * weights
        return shape


@dataclass(frozen=True, kw_only=True)
class ImuRotation(Fault):
    """The IMU mounted rotated by roll_deg / pitch_deg without the estimator knowing (PX4's
    SENS_BOARD_X_OFF / Y_OFF set wrong): the estimator misreads gravity as acceleration, so the
    attitude it reports, and the controller holds, is off by that rotation and the vehicle flies
    tilted. Signs follow PX4 SIH: roll_deg = -8 drifts the vehicle east (measured there)."""

    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    kind: ClassVar[str] = "imu_rotation"
    hook: ClassVar[Hook] = Hook.ESTIMATE

    def check(self) -> None:
        for name in ("roll_deg", "pitch_deg"):
            value = getattr(self, name)
            if not math.isfinite(value) or abs(value) > 30.0:
                raise ValueError(f"imu_rotation: {name} must lie in [-30, 30] deg, got {value}")

    def targets(self) -> dict[int, float]:
        return {L.CH_BOARD_ROLL: math.radians(self.roll_deg),
                L.CH_BOARD_PITCH: math.radians(self.pitch_deg)}


@dataclass(frozen=True, kw_only=True)
class EstimateBias(Fault):
    """The position estimate off by a constant (NED, m): a GNSS or vision glitch that the
    estimator has accepted. The controller flies the biased estimate onto the setpoint."""

    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = 0.0
    kind: ClassVar[str] = "estimate_bias"
    hook: ClassVar[Hook] = Hook.ESTIMATE

    def check(self) -> None:
        for name in ("north_m", "east_m", "down_m"):
            value = getattr(self, name)
            if not math.isfinite(value) or abs(value) > 10.0:
                raise ValueError(f"estimate_bias: {name} must lie in [-10, 10] m, got {value}")

    def targets(self) -> dict[int, float]:
        return {L.CH_EST_BIAS: self.north_m, L.CH_EST_BIAS + 1: self.east_m,
                L.CH_EST_BIAS + 2: self.down_m}


FAULT_KINDS: Mapping[str, type[Fault]] = {
    c.kind: c for c in (ThrustLoss, AttitudeBias, Wind, ImuRotation, EstimateBias)}


def write_faults(F: npt.NDArray[np.float64], W: npt.NDArray[np.float64], i: int,
                 faults: Sequence[Fault]) -> None:
    """Fill vehicle i's fault table: every channel healthy, then each fault's ramp."""
    F[i, :, L.START] = L.NOMINAL
    F[i, :, L.TARGET] = L.NOMINAL
    F[i, :, L.ONSET] = 0.0
    F[i, :, L.RAMP] = 0.0
    W[i] = 0.0
    owner: dict[int, Fault] = {}
    for fault in faults:
        for ch, value in fault.targets().items():
            if ch in owner:
                raise ValueError(f"{fault.kind} and {owner[ch].kind} both drive engine channel "
                                 f"{ch}; combine them into one fault")
            owner[ch] = fault
            F[i, ch, L.TARGET] = value
            F[i, ch, L.ONSET] = fault.onset_s
            F[i, ch, L.RAMP] = fault.ramp_s
        if isinstance(fault, Wind):
            W[i] = fault.gust_shape()


def _coerce(cls: type[Fault], name: str, raw: Any, where: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    want = fields[name].type
    try:
        if want in ("int", int):
            if isinstance(raw, float) and not raw.is_integer():
                raise ValueError
            return int(raw)
        return float(raw)
    except (TypeError, ValueError):
        raise ParamsError(f"{where}: {name} must be a number, got {raw!r}") from None


def fault_from_mapping(values: Mapping[str, Any], where: str) -> Fault:
    """Build a fault from `{kind: ..., field: value}`; errors say where (file:line or spec)."""
    kind = str(values.get("kind"))
    if kind not in FAULT_KINDS:
        raise ParamsError(f"{where}: unknown fault kind {kind!r} (known: {', '.join(FAULT_KINDS)})")
    cls = FAULT_KINDS[kind]
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    propeller = None
    for key, raw in values.items():
        if key == "kind":
            continue
        if cls is ThrustLoss and key == "paper_propeller":
            propeller = _coerce(cls, "rotor", raw, where)
            continue
        if key not in names:
            raise ParamsError(f"{where}: {kind} has no field {key!r} (fields: {', '.join(sorted(names))})")
        kwargs[key] = _coerce(cls, key, raw, where)
    try:
        if propeller is not None:
            if "rotor" in kwargs:
                raise ValueError("thrust_loss: give rotor (PX4 numbering) or paper_propeller, not both")
            efficiency = kwargs.pop("efficiency", None)
            if efficiency is None:
                raise ValueError("thrust_loss: efficiency is required")
            return ThrustLoss.paper(propeller, efficiency, **kwargs)
        return cls(**kwargs)
    except TypeError as exc:
        raise ParamsError(f"{where}: {kind}: {exc}") from None
    except ValueError as exc:
        raise ParamsError(f"{where}: {exc}") from None


def fault_spec(fault: Fault) -> str:
    """The fault as `sitl run --fault` takes it (parse_fault_spec's inverse), defaults left out:
    `thrust_loss:rotor=4,efficiency=0.62,onset_s=1.5`."""
    parts = []
    timing = ("onset_s", "ramp_s")
    fields = sorted(dataclasses.fields(fault), key=lambda f: f.name in timing)  # timing last
    for f in fields:
        value = getattr(fault, f.name)
        if f.default is not dataclasses.MISSING and value == f.default:
            continue
        parts.append(f"{f.name}={value!r}")  # repr: the shortest text that reads back exactly
    return f"{fault.kind}:{','.join(parts)}"


def parse_fault_spec(spec: str) -> Fault:
    """`thrust_loss:rotor=3,efficiency=0.7,onset_s=4` -> ThrustLoss(...) (the CLI's --fault)."""
    kind, _, rest = spec.partition(":")
    values: dict[str, Any] = {"kind": kind.strip()}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, raw = item.partition("=")
        if not eq:
            raise ParamsError(f"--fault {spec!r}: expected key=value, got {item!r}")
        values[key.strip()] = raw.strip()
    return fault_from_mapping(values, f"--fault {spec!r}")


def faults_from_located(doc: Located, *prefix: str | int) -> list[Fault]:
    """The `faults:` list found at `prefix` inside a YAML document."""
    node: Any = doc.data
    for key in prefix:  # mapping keys and list indices
        if isinstance(node, dict):
            node = node.get(key)
        elif isinstance(node, list) and isinstance(key, int) and 0 <= key < len(node):
            node = node[key]
        else:
            node = None
    if node is None:
        return []
    if not isinstance(node, list):
        raise ParamsError(f"{doc.where(*prefix)}: expected a list of faults")
    faults = []
    for n, entry in enumerate(node):
        if not isinstance(entry, dict):
            raise ParamsError(f"{doc.where(*prefix, n)}: expected a mapping with a kind")
        faults.append(fault_from_mapping(entry, doc.where(*prefix, n)))
    return faults


def load_scenario(path: str | Path) -> list[Fault]:
    """A scenario file: `faults: [{kind: thrust_loss, paper_propeller: 2, efficiency: 0.7}, ...]`,
    or a shipped one by short name (`f1star`: params/scenarios/f1star.yaml)."""
    doc = load_located(resolve("scenarios", path))
    if not isinstance(doc.data, dict) or "faults" not in doc.data:
        raise ParamsError(f"{doc.where()}: a scenario needs a top-level `faults:` list")
    unknown = sorted(set(doc.data) - {"name", "description", "faults", "estimate"})
    if unknown:
        raise ParamsError(f"{doc.where(unknown[0])}: unknown key {unknown[0]!r}")
    return faults_from_located(doc, "faults")


def scenario_estimate(path: str | Path) -> str | None:
    """The scenario's `estimate:` (a profile name, `name@50ms`, or a file), None if it has none."""
    doc = load_located(resolve("scenarios", path))
    value = doc.data.get("estimate") if isinstance(doc.data, dict) else None
    if value is not None and not isinstance(value, str):
        raise ParamsError(f"{doc.where('estimate')}: expected a profile name such as vision or "
                          f"vision@50ms, got {value!r}")
    return value
