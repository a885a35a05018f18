"""PX4 SIH's work folder given relative to the working directory (as `px4-compare --keep
out/x` gives it): the start script runs PX4 from its own folder, where a relative path would
name nothing (every flight of such a run failed to boot)."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.flight.px4sih import Px4Sih, find_px4_sih

pytestmark = pytest.mark.mavlink


def test_a_relative_work_folder_boots(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    script = find_px4_sih()
    if script is None:
        pytest.skip("PX4 SIH not found: set PX4_SIH to the px4-sih script (../shared/px4-sih/)")
    monkeypatch.chdir(tmp_path)
    px4 = Px4Sih(script, 7, Path("work") / "px4-sih")
    px4.start(fresh=True)
    try:
        assert (tmp_path / "work" / "px4-sih" / "instance_7").is_dir()
    finally:
        px4.stop()
