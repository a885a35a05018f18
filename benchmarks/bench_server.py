"""`sitl run` as a process: its CPU share at 1x with a client attached, and how fast it can run."""

from __future__ import annotations

import os
import time

import numpy as np

from tests.mavclient import MavClient
from tests.support import sitl_process

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


def measure(speed: float, wall_s: float) -> dict[str, float]:
    """CPU share (fraction of one core) and achieved simulated/wall time ratio."""
    with sitl_process(speed=speed) as sitl:
        client = MavClient.offboard(sitl)
        try:
            client.heartbeat()  # attach, as MAVSDK would: both links now stream
            client.recv("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == sitl.system_id)
            time.sleep(1.0)
            while client.conn.recv_match(blocking=True, timeout=0.005) is not None:
                pass  # drain what queued up meanwhile, or its stamps would bunch at the start
            cpu0, wall0 = cpu_seconds(sitl.proc.pid), time.monotonic()
            received = 0
            stamps: list[tuple[float, float]] = []  # (wall s, simulated s) of each position
            while time.monotonic() - wall0 < wall_s:
                m = client.conn.recv_match(blocking=True, timeout=0.1)
                if m is None:
                    continue
                received += 1
                if m.get_type() == "LOCAL_POSITION_NED":
                    stamps.append((time.monotonic(), m.time_boot_ms / 1000.0))
            cpu1, wall1 = cpu_seconds(sitl.proc.pid), time.monotonic()
        finally:
            client.close()
    wall = wall1 - wall0
    w, s = np.array(stamps).T
    slope = float(np.polyfit(w - w[0], s - s[0], 1)[0])  # simulated seconds per wall second
    return {"cpu_share": (cpu1 - cpu0) / wall, "achieved_speed": slope,
            "messages_per_s": received / wall}


def run(quick: bool = False) -> dict[str, dict[str, float]]:
    wall = 4.0 if quick else 20.0
    out = {f"speed_{s:g}x": measure(s, wall) for s in (1.0, 20.0, 50.0)}
    print("sitl run process (one client on the offboard link):")
    for key, r in out.items():
        print(f"  {key:10} cpu {100 * r['cpu_share']:5.1f}% of a core, achieved "
              f"{r['achieved_speed']:6.2f}x, {r['messages_per_s']:6.0f} messages/s to the client",
              flush=True)
    return out
