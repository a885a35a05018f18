"""The ground truth beside the estimate, as PX4 SIH's ULog holds it (`vehicle_local_position`
and `vehicle_local_position_groundtruth`): what a companion flight is scored on afterwards.

CSV, one row per commander period: t_s (the autopilot's boot time, simulated s), the estimate
the controller flies on (its local frame, m, NED) and the true position (the physics' frame,
its origin where the vehicle started, m, NED).
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

import numpy as np
import numpy.typing as npt

COLUMNS = ("t_s", "est_x", "est_y", "est_z", "truth_x", "truth_y", "truth_z")


class TruthLog:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: TextIO | None = self.path.open("w", buffering=1 << 16)
        self._file.write(",".join(COLUMNS) + "\n")

    def write(self, t_s: float, est: npt.NDArray[np.float64],
              truth: npt.NDArray[np.float64]) -> None:
        if self._file is not None:
            self._file.write(f"{t_s:.4f},{est[0]:.4f},{est[1]:.4f},{est[2]:.4f},"
                             f"{truth[0]:.4f},{truth[1]:.4f},{truth[2]:.4f}\n")

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
