"""The real PX4 autopilot with its built-in simulator (PX4 SIH), as a process we start and stop,
and a ground station's parameter requests to any PX4-like autopilot (PX4 SIH or our SITL).

PX4 SIH comes as a `px4-sih` script (../shared/px4-sih/ in this project's setting): found through
$PX4_SIH, else `shared/px4-sih/px4-sih` beside a parent of this checkout or of the working
directory, else under /work. Ports as every PX4 SITL instance N: MAVSDK on udpin 14540+N, the
GCS link on 18570+N.
Instances 0..9 only: PX4's start script caps the offboard link's remote port at 14549.
"""

from __future__ import annotations

import os
import struct
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from pymavlink import mavutil

# The RTK-grade GNSS the archive's README gives (centimetre estimates; stock: decimetres)
RTK_GNSS: dict[str, float] = {"SIM_GPS_NOISE_H": 0.01, "SIM_GPS_NOISE_V": 0.02,
                              "SIM_GPS_NOISE_VS": 0.2, "EKF2_GPS_P_NOISE": 0.01,
                              "EKF2_GPS_V_NOISE": 0.05, "EKF2_HGT_REF": 1}


class Px4SihError(RuntimeError):
    pass


def find_px4_sih() -> Path | None:
    given = os.environ.get("PX4_SIH")
    if given:
        return Path(given)
    here = Path(__file__).resolve()
    # /work: where this project's machines keep shared/ (a clean clone elsewhere, as CI's, finds
    # it there too)
    for parent in (*here.parents, Path.cwd(), *Path.cwd().parents, Path("/work")):
        candidate = parent / "shared" / "px4-sih" / "px4-sih"
        if candidate.is_file():
            return candidate
    return None


@dataclass(frozen=True)
class Px4Sih:
    """`px4-sih start/stop -i instance`, work files under `home` ($PX4_SIH_HOME)."""

    script: Path
    instance: int
    home: Path

    def __post_init__(self) -> None:
        if not 0 <= self.instance <= 9:
            raise Px4SihError(f"PX4 SIH instance {self.instance}: use 0..9 (PX4's start script "
                              "sends the offboard link to at most port 14549)")

    @property
    def system_id(self) -> int:
        return self.instance + 1

    @property
    def mavsdk_url(self) -> str:
        return f"udpin://0.0.0.0:{14540 + self.instance}"

    @property
    def gcs_port(self) -> int:
        return 18570 + self.instance

    @property
    def log_dir(self) -> Path:
        return self.home / f"instance_{self.instance}" / "log"

    def _run(self, *args: str) -> None:
        # absolute: the script runs PX4 from its own folder, where a relative home is not found
        env = {**os.environ, "PX4_SIH_HOME": str(self.home.resolve())}
        done = subprocess.run([str(self.script), *args, "-i", str(self.instance)], env=env,
                              capture_output=True, text=True, timeout=120, check=False)
        if done.returncode != 0:
            raise Px4SihError(f"px4-sih {' '.join(args)} -i {self.instance}: exit "
                              f"{done.returncode}\n{done.stdout}{done.stderr}")

    def start(self, fresh: bool) -> None:
        """Boot it (waits until MAVLink is up); `fresh` wipes its parameters first."""
        self._run("start", *(["--fresh"] if fresh else []))

    def stop(self) -> None:
        self._run("stop")


class GroundStation:
    """One MAVLink connection to an autopilot's GCS link, kept for the session (our SITL latches
    its first ground station, as PX4's stock GCS link does): parameter reads and writes."""

    def __init__(self, port: int, system_id: int) -> None:
        os.environ["MAVLINK20"] = "1"  # MAVLink 2 from the first packet, as MAVSDK
        self.system_id = system_id
        self.conn: Any = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}",
                                                    source_system=255, source_component=190)

    def __enter__(self) -> GroundStation:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.conn.close()

    def _exchange(self, name: str, send: Any, timeout_s: float) -> float:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            send()
            msg = self.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if msg is not None and msg.param_id == name:
                return float(msg.param_value)
        raise Px4SihError(f"the autopilot did not answer for parameter {name} in {timeout_s:g} s")

    def get(self, name: str, timeout_s: float = 10.0) -> float:
        """A float parameter's value (PARAM_REQUEST_READ)."""
        return self._exchange(name, lambda: self.conn.mav.param_request_read_send(
            self.system_id, 1, name.encode(), -1), timeout_s)

    def set(self, values: dict[str, float], timeout_s: float = 10.0) -> None:
        """PARAM_SET each, confirmed by the PARAM_VALUE echo. An int value is an INT32
        parameter, sent bytewise (the int's bits as the float), as PX4 reads it."""
        for name, value in values.items():
            integer = isinstance(value, int)
            kind = (mavutil.mavlink.MAV_PARAM_TYPE_INT32 if integer
                    else mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            wire = struct.unpack("<f", struct.pack("<i", value))[0] if integer else float(value)
            self._exchange(name, lambda n=name, w=wire, k=kind: self.conn.mav.param_set_send(
                self.system_id, 1, n.encode(), w, k), timeout_s)
