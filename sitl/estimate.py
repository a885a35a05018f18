"""Estimate profiles: how far the state estimate a vehicle flies on is from the truth.

params/estimates/*.yaml: `ideal` (the truth, the default), `mocap` (a motion-capture room, like
the paper's experiments), `vision` (visual-inertial or RTK-grade GNSS: about a centimetre and a
few cm/s, correlated), `gnss` (EKF2 on an ordinary GNSS receiver). Each number has its source.
The engine's estimator (sitl/engine/estimator.py) turns a profile into errors.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mtcommon.data import params_dir, resolve
from mtcommon.yamlio import ParamsError, load_located, quantities
from sitl import layout as L

Array = npt.NDArray[np.float64]

GROUPS = ("position_xy", "position_z", "velocity_xy", "velocity_z", "attitude")
_UNITS = {"position_xy": "m", "position_z": "m", "velocity_xy": "m/s", "velocity_z": "m/s",
          "attitude": "rad"}
MAX_DELAY_S = 0.5  # a longer latency is a broken link, not an estimate
_KEYS: dict[str, str] = {"period_s": "s", "delay_s": "s", "origin_sigma_xy": "m",
                         "origin_sigma_z": "m", "offset_n": "m", "offset_e": "m", "offset_d": "m"}
for _g, _u in _UNITS.items():
    _KEYS.update({f"{_g}_gm_sigma": _u, f"{_g}_gm_tau": "s", f"{_g}_white": _u})


@dataclass(frozen=True)
class ErrorGroup:
    """One axis group's error: a Gauss-Markov part (sigma, correlation time) and a white part."""

    gm_sigma: float  # stationary sigma, in the group's unit
    gm_tau_s: float  # correlation time, s
    white: float  # sigma of the white part, held over one estimator period


@dataclass(frozen=True)
class EstimateProfile:
    """An estimator-output model; all zeros is the truth (`ideal`)."""

    name: str
    groups: Mapping[str, ErrorGroup]  # by GROUPS
    period_s: float = 0.01  # estimator output period (EKF2's 100 Hz filter update)
    delay_s: float = 0.0  # the estimate leaves the vehicle this long after it is valid
    origin_sigma_m: tuple[float, float] = (0.0, 0.0)  # horizontal, vertical: the first fix
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # constant, NED
    description: str = ""

    @property
    def noisy(self) -> bool:
        return any(g.gm_sigma > 0 or g.white > 0 for g in self.groups.values())

    @property
    def ideal(self) -> bool:
        return (not self.noisy and self.delay_s == 0 and self.origin_sigma_m == (0.0, 0.0)
                and self.offset_m == (0.0, 0.0, 0.0))

    def with_delay(self, delay_s: float) -> EstimateProfile:
        check_delay(delay_s, f"estimate {self.name}")
        return replace(self, delay_s=delay_s)

    def row(self, seed: int, physics_dt: float) -> Array:
        """The engine's parameter row EP for one vehicle; the origin is drawn from `seed`."""
        p = np.zeros(L.N_EP)
        p[L.EP_ON] = 1.0 if self.noisy else 0.0
        for j, name in enumerate(GROUPS):
            g = self.groups[name]
            p[L.EP_GM_SIGMA + j], p[L.EP_GM_TAU + j], p[L.EP_WHITE + j] = (g.gm_sigma, g.gm_tau_s,
                                                                         g.white)
            p[L.EP_PHI + j], p[L.EP_DRIVE + j] = decay(g, self.period_s)
        rng, p[L.EP_ORIGIN:L.EP_ORIGIN + 3] = self._first_fix(seed)
        p[L.EP_OFFSET:L.EP_OFFSET + 3] = self.offset_m
        p[L.EP_PERIOD] = self.period_s
        p[L.EP_DELAY] = round(self.delay_s / physics_dt)
        p[L.EP_SEED] = float(int(rng.integers(1, 2**52)))
        return p

    def origin(self, seed: int) -> Array:
        """(3,) m, NED: where the local origin lies from the true one, drawn from `seed` (the
        estimate's first fix); the truth in the local frame is the true position plus this."""
        return self._first_fix(seed)[1]

    def _first_fix(self, seed: int) -> tuple[np.random.Generator, Array]:
        """The origin's draw, and the generator the row's noise seed is drawn from after it."""
        rng = np.random.default_rng([seed, 0x0E57])
        h, v = self.origin_sigma_m
        return rng, np.asarray(rng.normal(0.0, 1.0, 3) * (h, h, v))

    def initial_errors(self, seed: int) -> Array:
        """The Gauss-Markov parts drawn from their stationary distribution: the estimator has run
        long before the flight starts."""
        rng = np.random.default_rng([seed, 0x6A55])
        e = np.zeros(9)
        sig = [self.groups[GROUPS[g]].gm_sigma for g in (0, 0, 1, 2, 2, 3, 4, 4, 4)]
        e[:] = rng.normal(0.0, 1.0, 9) * np.array(sig)
        return e


def decay(group: ErrorGroup, period_s: float) -> tuple[float, float]:
    """The group's Gauss-Markov factor over one estimator period and its drive (the sigma of the
    normal added each update, sigma sqrt(1 - phi^2), which keeps the stationary sigma); -1 and 0
    when the group has no correlated part."""
    if group.gm_sigma > 0.0 and group.gm_tau_s > 0.0:
        phi = math.exp(-period_s / group.gm_tau_s)
        return phi, group.gm_sigma * math.sqrt(1.0 - phi * phi)
    return -1.0, 0.0


IDEAL = EstimateProfile("ideal", {g: ErrorGroup(0.0, 1.0, 0.0) for g in GROUPS},
                        description="the true state (no estimation error)")


def check_delay(delay_s: float, where: str) -> None:
    if not math.isfinite(delay_s) or not 0.0 <= delay_s <= MAX_DELAY_S:
        raise ParamsError(f"{where}: delay must lie in [0, {MAX_DELAY_S}] s, got {delay_s}")


def load_estimate(name_or_path: str | Path = "ideal") -> EstimateProfile:
    """A shipped profile by name (ideal, mocap, vision, gnss) or a path to a profile file."""
    try:
        path = resolve("estimates", name_or_path)
    except FileNotFoundError as exc:
        raise ParamsError(str(exc)) from None
    doc = load_located(path)
    q = quantities(doc, _KEYS)
    for key, value in q.items():
        if key.startswith("offset_"):
            if abs(value) > 100.0:
                raise ParamsError(f"{doc.where(key, 'value')}: an offset beyond 100 m is not an "
                                  f"estimate error, got {value}")
        elif value < 0:
            raise ParamsError(f"{doc.where(key, 'value')}: must not be negative, got {value}")
    if not 0.001 <= q["period_s"] <= 0.2:
        raise ParamsError(f"{doc.where('period_s', 'value')}: must lie in [0.001, 0.2] s")
    check_delay(q["delay_s"], doc.where("delay_s", "value"))
    groups = {}
    for g in GROUPS:
        tau = q[f"{g}_gm_tau"]
        if q[f"{g}_gm_sigma"] > 0 and tau < q["period_s"]:
            raise ParamsError(f"{doc.where(f'{g}_gm_tau', 'value')}: a correlation time shorter "
                              f"than the estimator period ({q['period_s']} s) is white noise")
        groups[g] = ErrorGroup(q[f"{g}_gm_sigma"], tau, q[f"{g}_white"])
    return EstimateProfile(str(doc.data.get("name", path.stem)), groups, q["period_s"],
                           q["delay_s"], (q["origin_sigma_xy"], q["origin_sigma_z"]),
                           (q["offset_n"], q["offset_e"], q["offset_d"]),
                           str(doc.data.get("description", "")))


# SIM_EST_PROF's indices (params/mavlink.yaml): the first four in this order, as they shipped;
# a profile added later takes the next index, so that a value set before keeps its profile
INDEXED_FIRST = ("ideal", "gnss", "mocap", "vision")


def shipped_estimates() -> list[str]:
    names = sorted(p.stem for p in (params_dir() / "estimates").glob("*.yaml"))
    first = [n for n in INDEXED_FIRST if n in names]
    return first + [n for n in names if n not in INDEXED_FIRST]


def parse_estimate(spec: str) -> EstimateProfile:
    """`vision` or `vision@50ms` / `mocap@0.05` (a profile with its output delay): the CLI's form."""
    name, at, delay = spec.partition("@")
    profile = load_estimate(name.strip())
    if not at:
        return profile
    text = delay.strip()
    try:
        seconds = float(text[:-2]) / 1000.0 if text.endswith("ms") else float(text.rstrip("s"))
    except ValueError:
        raise ParamsError(f"estimate {spec!r}: the delay after @ must be like 50ms or 0.05s") from None
    return profile.with_delay(seconds)


def estimate_label(profile: EstimateProfile) -> str:
    """The profile's name as rows and tables carry it: `vision`, `mocap@50ms`."""
    if profile.delay_s == 0:
        return profile.name
    return f"{profile.name}@{profile.delay_s * 1000:g}ms"
