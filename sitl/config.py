"""The emulator's own settings from params/sim.yaml: rates, home, telemetry streams."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from mtcommon.data import params_dir
from mtcommon.yamlio import Located, ParamsError, load_located


@dataclass(frozen=True)
class Home:
    latitude_deg: float
    longitude_deg: float
    altitude_m: float  # AMSL


@dataclass(frozen=True)
class SimConfig:
    physics_rate_hz: float
    commander_rate_hz: float
    land_detect_s: float
    home: Home
    streams: Mapping[str, Mapping[str, float]]  # link -> message name -> Hz (simulated time)

    @property
    def commander_substeps(self) -> int:
        return round(self.physics_rate_hz / self.commander_rate_hz)


def _number(doc: Located, value: object, *where: str | int, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ParamsError(f"{doc.where(*where)}: expected a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise ParamsError(f"{doc.where(*where)}: {value} outside [{lo}, {hi}]")
    return float(value)


def load_sim_config(path: str | Path | None = None, known_messages: frozenset[str] | None = None
                    ) -> SimConfig:
    doc = load_located(path if path is not None else params_dir() / "sim.yaml")
    d = doc.mapping("physics_rate_hz", "commander_rate_hz", "land_detect_s", "home", "streams")
    physics = _number(doc, d["physics_rate_hz"], "physics_rate_hz", lo=50, hi=10_000)
    commander = _number(doc, d["commander_rate_hz"], "commander_rate_hz", lo=10, hi=physics)
    if abs(physics / commander - round(physics / commander)) > 1e-9:
        raise ParamsError(f"{doc.where('commander_rate_hz')}: must divide physics_rate_hz")
    h = d["home"]
    if not isinstance(h, dict):
        raise ParamsError(f"{doc.where('home')}: expected latitude_deg, longitude_deg, altitude_m")
    home = Home(_number(doc, h.get("latitude_deg"), "home", "latitude_deg", lo=-89, hi=89),
                _number(doc, h.get("longitude_deg"), "home", "longitude_deg", lo=-180, hi=180),
                _number(doc, h.get("altitude_m"), "home", "altitude_m", lo=-500, hi=9000))
    streams: dict[str, dict[str, float]] = {}
    if not isinstance(d["streams"], dict) or set(d["streams"]) != {"offboard", "gcs"}:
        raise ParamsError(f"{doc.where('streams')}: expected exactly the links offboard and gcs")
    for link, table in d["streams"].items():
        if not isinstance(table, dict):
            raise ParamsError(f"{doc.where('streams', link)}: expected message: Hz entries")
        streams[link] = {}
        for name, hz in table.items():
            if known_messages is not None and name not in known_messages:
                raise ParamsError(f"{doc.where('streams', link, name)}: this emulator cannot "
                                  f"stream {name}")
            streams[link][name] = _number(doc, hz, "streams", link, name, lo=0, hi=1000)
    return SimConfig(physics, commander, _number(doc, d["land_detect_s"], "land_detect_s",
                                                 lo=0.01, hi=5), home, streams)
