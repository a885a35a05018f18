"""Shipped parameter files load; broken ones are refused with the file, line and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from mtcommon.data import params_dir
from mtcommon.yamlio import ParamsError
from sitl.fcparams import load_fc
from sitl.mavlink.params import load_param_table
from sitl.mavlink.simparams import CHANNEL_PARAMS, ESTIMATE_PARAMS, RAMP_PARAM, thrust_param
from sitl.vehicle import load_vehicle


@pytest.mark.parametrize("name", ["hummingbird", "x500"])
def test_shipped_vehicles_are_the_advertised_classes(name: str) -> None:
    v = load_vehicle(name)
    assert (0.5 <= v.mass <= 0.7) if name == "hummingbird" else (1.5 <= v.mass <= 2.5)
    assert 0.2 < v.hover_thrust < 0.7  # flies with margin


def test_profiles_differ_by_integrators() -> None:
    assert load_fc("px4").has_integrators
    assert not load_fc("pd").has_integrators


def _broken(tmp_path: Path, old: str, new: str) -> Path:
    text = (params_dir() / "vehicles" / "hummingbird.yaml").read_text()
    assert old in text
    p = tmp_path / "v.yaml"
    p.write_text(text.replace(old, new))
    return p


@pytest.mark.parametrize(("old", "new", "message"), [
    ("{value: 0.500,   unit: kg,", "{value: 0.500,   unit: g,",
     r"v\.yaml:\d+: mass\.unit: unit is 'g', expected 'kg'"),
    ("{value: 0.500,", "{value: .nan,", r"mass\.value: must be finite"),
    ("{value: 0.500,", "{value: -0.5,", r"mass\.value: must be positive"),
    ("{value: 0.500,", "{value: heavy,", r"mass\.value: expected a number"),
    ("mass:  ", "weight:", r"missing key 'mass'"),
    ("name: hummingbird", "name: hummingbird\ncolour: red", r"v\.yaml:\d+: colour: unknown key"),
    ("{value: 950.0,", "{value: 100.0,", r"cannot hover"),
])
def test_broken_vehicle_files_are_refused_with_location(tmp_path: Path, old: str, new: str,
                                                        message: str) -> None:
    with pytest.raises(ParamsError, match=message):
        load_vehicle(_broken(tmp_path, old, new))


def test_unknown_names_list_what_exists() -> None:
    with pytest.raises(FileNotFoundError, match="available: hummingbird, x500"):
        load_vehicle("concorde")


def test_every_sim_parameter_the_emulator_applies_is_in_the_served_table() -> None:
    """simparams.py says what the SIM_* parameters mean; params/mavlink.yaml lists them (names,
    ranges, units): each name it applies is served, in the unit its scaling assumes."""
    table = load_param_table()
    for p in CHANNEL_PARAMS:
        assert p.degrees == (table.spec(p.name).unit == "deg"), p.name
    for name in (*ESTIMATE_PARAMS, RAMP_PARAM, "SYS_FAILURE_EN",
                 *(thrust_param(m) for m in (1, 2, 3, 4))):
        assert name in table
    served = {n for n in table if n.startswith("SIM_")}
    applied = {p.name for p in CHANNEL_PARAMS} | set(ESTIMATE_PARAMS) | {RAMP_PARAM}
    assert served - applied == {"SIM_BAT_DRAIN", "SIM_BAT_MIN_PCT"}  # the battery's (battery.py)
