"""PX4 SIH started and stopped by a test (companion/flight/px4sih.py); skipped with the reason
where it is absent. Work files (parameters, ULogs) go under the test's own folder."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from companion.flight.px4sih import Px4Sih, find_px4_sih


@contextmanager
def px4_sih(tmp_path: Path, instance: int = 0, fresh: bool = True) -> Iterator[Px4Sih]:
    script = find_px4_sih()
    if script is None:
        pytest.skip("PX4 SIH not found: set PX4_SIH to the px4-sih script (../shared/px4-sih/)")
    px4 = Px4Sih(script, instance, tmp_path / "px4-sih")
    px4.start(fresh)
    try:
        yield px4
    finally:
        px4.stop()
