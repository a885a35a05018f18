"""Missions fly relative to home, never at absolute local z (issue 16): PX4's local origin is
where EKF2 first had a GNSS fix, so at rest the vehicle sits anywhere within about +/-0.8 m of
z = 0. Our SITL shifts its estimate by a constant (an estimate profile's offset: the frame the
autopilot reports is then off the true one by it, as a first fix's error makes it), and the
companion must take off and fly the mission the same, measured from home."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companion.flight.flightlog import read_log
from companion.flight.fly import FlightConfig, fly
from companion.mission import load_mission
from tests.support import sitl_process

pytestmark = pytest.mark.mavlink
ROOT = Path(__file__).resolve().parents[1]
SPEED = 2.0  # as the other flight tests


def offset_profile(tmp_path: Path, north_m: float, down_m: float) -> Path:
    """The ideal estimate shifted by a constant: the local frame off the true one."""
    text = (ROOT / "params" / "estimates" / "ideal.yaml").read_text()
    text = text.replace("name: ideal", "name: shifted")
    text = text.replace('offset_n:               {value: 0.0,',
                        f'offset_n:               {{value: {north_m},')
    text = text.replace('offset_d:               {value: 0.0,',
                        f'offset_d:               {{value: {down_m},')
    path = tmp_path / f"shifted-{north_m}-{down_m}.yaml"
    path.write_text(text)
    return path


async def fly_with(tmp_path: Path, estimate: str, name: str) -> tuple[dict[str, str], float]:
    mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
    with sitl_process("--estimate", estimate, speed=SPEED) as sitl:
        cfg = FlightConfig(url=sitl.mavsdk_url, mission=mission, method="none",
                           log_dir=tmp_path / name, time_scale=SPEED)
        result = await fly(cfg)
    meta, _ = read_log(result.log)
    return meta, result.avg_dev_cm


async def test_a_local_origin_off_the_ground_flies_the_same_mission(tmp_path: Path) -> None:
    meta, level_cm = await fly_with(tmp_path, "ideal", "level")
    assert meta["frame"] == "NED from home"
    # the log says what the companion was told of the estimate, and the gains it flew
    assert meta["estimate"] == "ideal"
    assert meta["gains"] == "kp 0 ki 0 kd 0"  # method none: no correction
    assert np.allclose([float(x) for x in meta["home_local_ned_m"].split()], 0.0, atol=0.03)
    print(f"from a level origin: {level_cm:.2f} cm")
    # low (-0.7: the ground reads 0.7 m up) PX4 takes off to home + 1 m, which a wait on
    # absolute z never saw ("timed out waiting for the take-off"); high, the mission flew
    # 0.7 m below its altitude above the ground
    for down_m in (-0.7, 0.7):
        meta, shifted_cm = await fly_with(tmp_path, str(offset_profile(tmp_path, 0.4, down_m)),
                                          f"shifted{down_m}")
        home = np.array([float(x) for x in meta["home_local_ned_m"].split()])
        print(f"home at local {home} m: average deviation {shifted_cm:.2f} cm")
        # home where the shifted estimate put the vehicle at rest: the offset (within the
        # rest's few mm of settling on the ground)
        assert np.allclose(home, [0.4, 0.0, down_m], atol=0.03)
        # the same flight relative to home: the deviation the same within flight-to-flight
        # jitter (measured 19.11 and 19.15 cm against 18.86-19.14 level)
        assert abs(shifted_cm - level_cm) <= 0.2 * level_cm
