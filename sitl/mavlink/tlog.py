"""Telemetry logs: every packet in and out, each after an 8-byte big-endian microsecond stamp.

The format MAVProxy, MAVExplorer and pymavlink's mavutil read (`mavutil.mavlink_connection(path)`).
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import BinaryIO


class TlogWriter:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO | None = self.path.open("wb")
        self.packets = 0

    def write(self, packet: bytes) -> None:
        if self._file is None:
            return
        # wall-clock microseconds since the epoch, as MAVProxy stamps its logs
        self._file.write(struct.pack(">Q", int(time.time() * 1e6)) + packet)
        self.packets += 1

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
