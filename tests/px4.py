"""The real PX4 autopilot (PX4 SIH, ../shared/px4-sih/) started and stopped by a test.

Found through $PX4_SIH (the `px4-sih` script), else a `shared/px4-sih/px4-sih` beside any
parent of this checkout; a test that needs it skips with the reason where it is absent. Work
files (parameters, ULogs) go under a test's own $PX4_SIH_HOME.
"""

from __future__ import annotations

import os
import struct
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
from pymavlink import mavutil

ROOT = Path(__file__).resolve().parents[1]
# The RTK-grade GNSS of the archive's README: centimetre estimates (stock: decimetres)
RTK_GNSS = {"SIM_GPS_NOISE_H": 0.01, "SIM_GPS_NOISE_V": 0.02, "SIM_GPS_NOISE_VS": 0.2,
            "EKF2_GPS_P_NOISE": 0.01, "EKF2_GPS_V_NOISE": 0.05, "EKF2_HGT_REF": 1}


def px4_sih_script() -> Path | None:
    given = os.environ.get("PX4_SIH")
    if given:
        return Path(given)
    for parent in (ROOT, *ROOT.parents, Path("/work")):
        candidate = parent / "shared" / "px4-sih" / "px4-sih"
        if candidate.is_file():
            return candidate
    return None


@dataclass(frozen=True)
class Px4Sih:
    script: Path
    instance: int
    home: Path  # $PX4_SIH_HOME

    @property
    def mavsdk_url(self) -> str:
        return f"udpin://0.0.0.0:{14540 + self.instance}"

    @property
    def gcs_port(self) -> int:
        return 18570 + self.instance

    @property
    def log_dir(self) -> Path:
        return self.home / f"instance_{self.instance}" / "log"

    def run(self, *args: str) -> str:
        env = {**os.environ, "PX4_SIH_HOME": str(self.home)}
        done = subprocess.run([str(self.script), *args, "-i", str(self.instance)], env=env,
                              capture_output=True, text=True, timeout=120, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"px4-sih {' '.join(args)}: exit {done.returncode}\n"
                               f"{done.stdout}{done.stderr}")
        return done.stdout

    def set_params(self, values: dict[str, float], timeout_s: float = 10.0) -> None:
        """PARAM_SET over the GCS link, each confirmed by PX4's PARAM_VALUE echo."""
        os.environ["MAVLINK20"] = "1"
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{self.gcs_port}",
                                          source_system=255, source_component=190)
        try:
            for name, value in values.items():
                integer = isinstance(value, int)
                kind = (mavutil.mavlink.MAV_PARAM_TYPE_INT32 if integer
                        else mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
                # PX4 sends and reads integer parameters bytewise: the int's bits as the float
                wire = (struct.unpack("<f", struct.pack("<i", value))[0] if integer
                        else float(value))
                deadline = time.monotonic() + timeout_s
                while True:
                    if time.monotonic() > deadline:
                        raise RuntimeError(f"PX4 did not confirm {name} = {value}")
                    conn.mav.param_set_send(self.instance + 1, 1, name.encode(), wire,
                                            kind)
                    msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
                    if msg is not None and msg.param_id == name:
                        break
        finally:
            conn.close()


def get_param(px4: Px4Sih, name: str, timeout_s: float = 10.0) -> float:
    """A float parameter's value (PARAM_REQUEST_READ over the GCS link)."""
    os.environ["MAVLINK20"] = "1"
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{px4.gcs_port}", source_system=255,
                                      source_component=190)
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            conn.mav.param_request_read_send(px4.instance + 1, 1, name.encode(), -1)
            msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if msg is not None and msg.param_id == name:
                return float(msg.param_value)
        raise RuntimeError(f"PX4 did not send {name}")
    finally:
        conn.close()


@contextmanager
def px4_sih(tmp_path: Path, instance: int = 0, fresh: bool = True) -> Iterator[Px4Sih]:
    script = px4_sih_script()
    if script is None:
        pytest.skip("PX4 SIH not found: set PX4_SIH to the px4-sih script (../shared/px4-sih/)")
    px4 = Px4Sih(script, instance, tmp_path / "px4-sih")
    px4.run("start", *(["--fresh"] if fresh else []))
    try:
        yield px4
    finally:
        px4.run("stop")
