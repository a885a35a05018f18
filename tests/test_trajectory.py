"""Minimum-jerk trajectories and missions: boundary conditions, continuity, file errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companion.mission import load_mission
from companion.trajectory import concatenate, hold, quintic, through
from mtcommon.yamlio import FileError

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def test_quintic_meets_both_boundary_states() -> None:
    p0, v0, a0 = np.array([0.0, 1.0, -1.0]), np.array([0.5, 0.0, 0.0]), np.zeros(3)
    p1, v1, a1 = np.array([4.0, -1.0, -2.0]), np.array([0.0, 0.3, 0.0]), np.array([0.1, 0, 0])
    c = quintic(p0, v0, a0, p1, v1, a1, 3.0)
    t = 3.0
    p = sum(c[i] * t**i for i in range(6))
    v = sum(i * c[i] * t ** (i - 1) for i in range(1, 6))
    a = sum(i * (i - 1) * c[i] * t ** (i - 2) for i in range(2, 6))
    assert np.allclose([p, v, a], [p1, v1, a1])
    assert np.allclose(c[0], p0)
    assert np.allclose(c[1], v0)


def test_rest_to_rest_min_jerk_peaks_at_15_8_of_the_average_speed() -> None:
    tr = through([[0, 0, 0], [4, 0, 0]], durations=[4.0])
    _, v, _ = tr.sample(np.linspace(0, 4, 401))
    assert v[:, 0].max() == pytest.approx(1.0 * 15 / 8, rel=1e-3)


def test_waypoint_chains_are_smooth_and_hit_every_waypoint() -> None:
    pts = np.array([[0, 0, -1], [2, 0.5, -1], [4, -0.5, -1], [6, 0.5, -1], [8, 0, -1.0]])
    tr = through(pts, speeds=1.0)
    for t, p in zip(tr.knots, pts, strict=True):
        assert np.allclose(tr.position(t), p)
    t = np.linspace(0, tr.duration, 5001)
    p, v, a = tr.sample(t)
    dt = t[1] - t[0]
    assert np.abs(np.diff(p, axis=0)).max() < 2.0 * dt * np.abs(v).max()  # no jumps
    assert np.abs(np.diff(v, axis=0)).max() < 2.0 * dt * np.abs(a).max()
    assert np.allclose(tr.sample(-1.0)[0], pts[0])
    assert np.allclose(tr.sample(99.0)[0], pts[-1])


def test_holds_and_concatenation() -> None:
    tr = concatenate([through([[0, 0, 0], [1, 0, 0]], durations=[2.0]), hold([1, 0, 0], 3.0)])
    assert tr.duration == 5.0
    assert np.allclose(tr.position(4.0), [1, 0, 0])
    assert np.allclose(tr.sample(4.0)[1], 0)


def test_shipped_missions_load() -> None:
    for f in sorted(MISSIONS.glob("*.yaml")):
        m = load_mission(f)
        assert m.trajectory().duration > 0


def test_enu_missions_are_converted_on_load(tmp_path: Path) -> None:
    f = tmp_path / "enu.yaml"
    f.write_text("name: e\nframe: enu\nstart: [1, 2, 3]\nsegments:\n  - {to: [1, 5, 3], speed_m_s: 1}\n"
                 "obstacles: [{center: [1, 4], radius_m: 0.5}]\n")
    m = load_mission(f)
    assert np.allclose(m.start_ned, [2, 1, -3])
    assert np.allclose(m.trajectory().position(99.0), [5, 1, -3])
    assert np.allclose(m.obstacles_ned()[0][0], [4, 1])


@pytest.mark.parametrize(("text", "message"), [
    ("name: x\nstart: [0, 0, -1]\nsegments:\n  - {to: [1, 0, -1], speed_m_s: -2}\n",
     r":4: segments\.0\.speed_m_s: Input should be greater than 0"),
    ("name: x\nstart: [0, 0, -1]\nsegments:\n  - {to: [1, 0, -1]}\n",
     r":4: segments\.0: give exactly one of speed_m_s or duration_s"),
    ("name: x\nstart: [0, 0, -1]\nsegments:\n  - {hold_s: 2}\n"
     "  - {to: [1, 0, -1], speed_m_s: 1, colour: red}\n",
     r":5: segments\.1\.colour: Extra inputs are not permitted"),
    ("name: x\nstart: [0, 0, -1]\nsegments:\n  - {to: [0, 0, -1], speed_m_s: 1}\n", "repeats the previous"),
    ("name: x\nstart: [0, 0, -1]\nsegments: [\n", "invalid YAML"),
    ("name: x\nframe: ecef\nstart: [0, 0, -1]\nsegments:\n  - {to: [1, 0, -1], speed_m_s: 1}\n",
     r":2: frame: Input should be 'ned' or 'enu'"),
])
def test_bad_missions_name_file_line_and_key(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "m.yaml"
    f.write_text(text)
    with pytest.raises(FileError, match=message):
        load_mission(f)
