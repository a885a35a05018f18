"""`companion fleet`: four SITL+companion pairs flying at once in real time, over MAVLink, each
publishing to a real broker under its own vehicle id."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

import pytest

from companion.fleet import instances, load_fleet_faults
from mtcommon.yamlio import FileError
from tests.broker import listening, mosquitto

pytestmark = pytest.mark.mavlink
ROOT = Path(__file__).resolve().parents[1]
FAULTS = """\
vehicles:
  - faults: [{kind: thrust_loss, paper_propeller: 2, efficiency: 0.7}]
  - faults: [{kind: attitude_bias, roll_rad: -0.14}]
  - faults: [{kind: thrust_loss, paper_propeller: 4, efficiency: 0.6}]
  - faults: []
"""
FIRST = 21  # away from the instances the other flight tests rotate through (1..9)


@pytest.mark.serial  # four real-time pairs whose pace it measures: nothing else beside them
async def test_a_fleet_of_four_flies_its_missions_to_completion(tmp_path: Path) -> None:
    faults = tmp_path / "faults.yaml"
    faults.write_text(FAULTS)
    with mosquitto(tmp_path) as broker:
        async with listening(broker.port, "meta-tracking/v1/+/events") as seen:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "companion", "fleet", "--n", "4", "--mission",
                str(ROOT / "missions" / "paper-slalom.yaml"), "--faults", str(faults),
                "--first-instance", str(FIRST), "--out", str(tmp_path / "fleet"),
                "--mqtt", f"127.0.0.1:{broker.port}", stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.STDOUT, cwd=ROOT)
            out, _ = await asyncio.wait_for(proc.communicate(), timeout=400)
            await asyncio.sleep(0.5)
    text = out.decode()
    assert proc.returncode == 0, text
    vehicles = json.loads((tmp_path / "fleet" / "fleet.json").read_text())["vehicles"]
    assert [v["vehicle"] for v in vehicles] == [f"vehicle-{k}" for k in range(FIRST, FIRST + 4)]
    for v in vehicles:
        assert v["exit_code"] == 0, v
        # corrected: uncorrected, these faults cost 19-32 cm on average (the evaluator's baseline)
        assert v["avg_dev_cm"] < 6.0, v
        assert 0.0 <= v["jitter_ms_p50"] <= v["jitter_ms_p99"] < 50.0, v
        assert v["sitl_factor"] == pytest.approx(1.0, abs=0.05), v  # real time
        assert 0.0 < v["companion_cpu"] < 1.0, v
        assert 0.0 < v["sitl_cpu"] < 1.0, v
    assert vehicles[0]["faults"] == "thrust_loss:rotor=3,efficiency=0.7"  # paper propeller 2
    assert vehicles[3]["faults"] == "none"
    logs = sorted(p.name for p in (tmp_path / "fleet" / "logs").glob("*.csv"))
    assert len(logs) == 4
    # every companion reported to the ground under its own vehicle id, through to the end
    ended = {topic.split("/")[2] for _, topic, body in seen if body.get("stage") == "ended"}
    assert ended == {f"vehicle-{k}" for k in range(FIRST, FIRST + 4)}, seen[-5:]


def test_instances_skip_the_ground_station_port() -> None:
    assert instances(1, 4) == [1, 2, 3, 4]
    assert instances(8, 4) == [8, 9, 11, 12]  # 14540 + 10 = 14550, the GCS port
    with pytest.raises(ValueError, match="first-instance"):
        instances(-1, 2)


@pytest.mark.parametrize(("text", "message"), [
    ("vehicles: []\n", r"faults.yaml:1: expected `vehicles:`"),
    ("vehicles:\n  - faults: [{kind: thrust_loss, rotor: 7, efficiency: 0.7}]\n",
     r"faults.yaml:2: vehicles.0.faults.0: thrust_loss: rotor must be 1..4"),
    ("vehicles:\n  - fault: []\n", r"faults.yaml:2: vehicles.0: expected a mapping with faults"),
])
def test_a_bad_faults_file_is_refused(tmp_path: Path, text: str, message: str) -> None:
    p = tmp_path / "faults.yaml"
    p.write_text(text)
    with pytest.raises(FileError, match=message):
        load_fleet_faults(p)
