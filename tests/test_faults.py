"""Fault template contract, timing (onset and ramp), parsing from the CLI and from YAML."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mtcommon.data import params_dir
from mtcommon.yamlio import ParamsError
from sitl import layout as L
from sitl.engine import Engine
from sitl.faults import (
    FAULT_KINDS,
    PAPER_TO_PX4_MOTOR,
    AttitudeBias,
    EstimateBias,
    Fault,
    Hook,
    ImuRotation,
    ThrustLoss,
    Wind,
    load_scenario,
    parse_fault_spec,
)
from sitl.fcparams import FCProfile
from sitl.vehicle import Vehicle

EXAMPLES: dict[str, Fault] = {
    "thrust_loss": ThrustLoss(rotor=2, efficiency=0.6, onset_s=1.0, ramp_s=2.0),
    "attitude_bias": AttitudeBias(roll_rad=-0.14, pitch_rad=0.05),
    "wind": Wind(north_m_s=2.0, gust_m_s=1.0, seed=3),
    "imu_rotation": ImuRotation(roll_deg=-8.0, onset_s=2.0),
    "estimate_bias": EstimateBias(north_m=0.5, down_m=-0.2, ramp_s=1.0),
}
OUT_OF_RANGE = {
    "thrust_loss": [{"rotor": 5, "efficiency": 0.5}, {"rotor": 1, "efficiency": 1.2},
                    {"rotor": 1, "efficiency": 0.5, "onset_s": -1.0}],
    "attitude_bias": [{"roll_rad": 1.0}, {"pitch_rad": float("nan")}],
    "imu_rotation": [{"roll_deg": 45.0}, {"pitch_deg": float("inf")}],
    "estimate_bias": [{"north_m": 11.0}, {"down_m": float("nan")}],
    "wind": [{"north_m_s": 40.0}, {"gust_m_s": -1.0}, {"gust_period_s": 0.0}],
}


@pytest.mark.parametrize("kind", sorted(FAULT_KINDS))
def test_every_fault_kind_meets_the_template(kind: str) -> None:
    """Each kind: a hook, channels inside the table, range checks, a spec that round-trips."""
    cls = FAULT_KINDS[kind]
    assert isinstance(cls.hook, Hook)
    fault = EXAMPLES[kind]
    assert isinstance(fault, cls)
    for ch in fault.targets():
        assert 0 <= ch < L.N_CH
    for bad in OUT_OF_RANGE[kind]:
        with pytest.raises(ValueError, match=kind):
            cls(**bad)
    spec = kind + ":" + ",".join(f"{k}={v}" for k, v in vars(fault).items())
    assert parse_fault_spec(spec) == fault


def test_onset_and_ramp_shape_the_channel(hummingbird: Vehicle, pd: FCProfile) -> None:
    """Healthy before the onset, linear during the ramp, at the target after it."""
    e = Engine(hummingbird, pd)
    e.reset_hover([0.0, 0.0, -3.0])
    e.set_faults([ThrustLoss(rotor=4, efficiency=0.6, onset_s=1.0, ramp_s=2.0)])
    ch = L.CH_THRUST + 3
    seen = {}
    for t in (0.5, 1.0, 2.0, 3.0, 4.0):
        e.advance(round((t - e.t) * e.physics_rate_hz))
        seen[t] = e.channel(ch)
    assert seen == pytest.approx({0.5: 1.0, 1.0: 1.0, 2.0: 0.8, 3.0: 0.6, 4.0: 0.6})


def test_set_channel_ramps_from_the_current_value(hummingbird: Vehicle, pd: FCProfile) -> None:
    """A run-time change (a MAVLink parameter) starts from where the channel is now."""
    e = Engine(hummingbird, pd)
    e.reset_hover([0.0, 0.0, -3.0])
    e.advance(500)
    e.set_channel(L.CH_ROLL_BIAS, 0.1, ramp_s=1.0)
    e.advance(250)
    assert e.channel(L.CH_ROLL_BIAS) == pytest.approx(0.05)
    e.set_channel(L.CH_ROLL_BIAS, 0.0)
    assert e.channel(L.CH_ROLL_BIAS) == 0.0


def test_paper_propellers_map_onto_px4_motors() -> None:
    """The paper's + frame turned 45 degrees: 1->1, 2->3, 3->2, 4->4 (spin pairs preserved)."""
    assert dict(PAPER_TO_PX4_MOTOR) == {1: 1, 2: 3, 3: 2, 4: 4}
    assert ThrustLoss.paper(2, 0.7) == ThrustLoss(rotor=3, efficiency=0.7)
    assert parse_fault_spec("thrust_loss:paper_propeller=4,efficiency=0.6") == ThrustLoss(
        rotor=4, efficiency=0.6)


def test_two_faults_on_one_channel_are_refused(hummingbird: Vehicle, pd: FCProfile) -> None:
    e = Engine(hummingbird, pd)
    with pytest.raises(ValueError, match="both drive"):
        e.set_faults([ThrustLoss(rotor=1, efficiency=0.5), ThrustLoss(rotor=1, efficiency=0.7)])


@pytest.mark.parametrize(("spec", "message"), [
    ("thrust:rotor=1", "unknown fault kind 'thrust'"),
    ("thrust_loss:rotor=1,eff=0.5", "has no field 'eff'"),
    ("thrust_loss:rotor=1,efficiency=lots", "efficiency must be a number"),
    ("thrust_loss:rotor=1", "efficiency"),
    ("thrust_loss:rotor=1.5,efficiency=0.5", "rotor must be a number"),
    ("wind:north_m_s", "expected key=value"),
])
def test_bad_fault_specs_name_the_problem(spec: str, message: str) -> None:
    with pytest.raises(ParamsError, match=message):
        parse_fault_spec(spec)


def test_shipped_scenarios_load() -> None:
    files = sorted((params_dir() / "scenarios").glob("*.yaml"))
    assert files
    for f in files:
        assert load_scenario(f)


def test_scenario_errors_carry_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nfaults:\n  - kind: thrust_loss\n    rotor: 9\n    efficiency: 0.5\n")
    with pytest.raises(ParamsError, match=r"bad\.yaml:3: faults\.0: thrust_loss: rotor must be 1\.\.4"):
        load_scenario(bad)
    bad.write_text("faults: [ {kind: wind, north_m_s: 1}\n")
    with pytest.raises(ParamsError, match=r"bad\.yaml:2: invalid YAML"):
        load_scenario(bad)


def test_faults_act_only_where_hooked(hummingbird: Vehicle, pd: FCProfile) -> None:
    """A thrust fault leaves the commanded attitude unbiased; a bias leaves the rotors healthy."""
    e = Engine(hummingbird, pd, n=2)
    e.reset_hover(np.zeros((2, 3)) + np.array([0.0, 0.0, -3.0]))
    e.set_faults([ThrustLoss(rotor=1, efficiency=0.5)], rows=[0])
    e.set_faults([AttitudeBias(roll_rad=0.1)], rows=[1])
    e.advance(10)
    assert e.channel(L.CH_ROLL_BIAS, 0) == 0.0
    assert e.channel(L.CH_THRUST, 0) == 0.5
    assert e.channel(L.CH_THRUST, 1) == 1.0
    assert e.channel(L.CH_ROLL_BIAS, 1) == 0.1
