"""The airframe and gain distribution of a dataset spec (companion/learning/airframes.py)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from companion.learning.airframes import AIRFRAME_RANGES
from companion.learning.dataset import generate, load_spec
from mtcommon.yamlio import ParamsError
from sitl.fcparams import load_fc
from sitl.vehicle import GRAVITY, load_vehicle

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "params" / "datasets" / "broad-airframes.yaml"


def _spec_text(count: int = 3, airframes: str | None = None, gains: str | None = None) -> str:
    text = SHIPPED.read_text()
    text = text.replace("count: 400", f"count: {count}")  # tasks
    if airframes is not None:
        text = text.replace("  count: 48\n", airframes)
    if gains is not None:
        text = text.replace("  position_p_xy: [0.6, 1.6]", gains)
    return text


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    return path


def test_each_draw_is_a_consistent_quad_within_the_stated_ranges() -> None:
    spec = load_spec(SHIPPED, root=ROOT)
    dist = spec.distribution
    assert dist is not None
    assert dist.count == 48
    assert set(dist.airframes) == set(AIRFRAME_RANGES)
    draws = dist.draws(load_vehicle("hummingbird"), load_fc("px4"))
    assert [d.values for d in draws] == [d.values for d in
                                        dist.draws(load_vehicle("hummingbird"), load_fc("px4"))]
    for d in draws:
        v, lo_hi = d.vehicle, dist.airframes
        for key, (lo, hi) in {**lo_hi, **{f"gain.{k}": r for k, r in dist.gains.items()}}.items():
            assert lo <= d.values[key] <= hi, key
        m = d.values["mass"]
        assert v.mass == m
        assert v.arm_length == pytest.approx(d.values["arm_length_per_cbrt_mass"] * m ** (1 / 3))
        assert v.inertia[0] == pytest.approx(d.values["inertia_ratio"] * m * v.arm_length**2)
        # the thrust coefficient is what gives the drawn thrust-to-weight ratio
        assert 4 * v.thrust_max / (m * GRAVITY) == pytest.approx(d.values["thrust_to_weight"])
        assert v.hover_thrust == pytest.approx(1 / d.values["thrust_to_weight"])
        g = d.fc.gains
        assert g.vel_p_xy == d.values["gain.velocity_p_xy"]
        scale = d.values["gain.rate_loop_scale"]
        assert g.rate_p_roll == pytest.approx(load_fc("px4").gains.rate_p_roll * scale)
        assert g.vel_max_xy == load_fc("px4").gains.vel_max_xy  # no range: the profile's
    masses = np.array([d.values["mass"] for d in draws])
    # log-uniform over [0.4, 2.5]: both ends of the class range are drawn
    assert masses.min() < 0.6
    assert masses.max() > 1.7


def test_a_dataset_flies_each_task_on_its_drawn_vehicle(tmp_path: Path) -> None:
    text = _spec_text(count=4, airframes="  count: 2\n")
    spec = load_spec(_write(tmp_path, text), root=ROOT)
    ds = generate(spec)
    meta = ds.meta
    assert [t["airframe"] for t in meta["tasks"]] == [0, 1, 0, 1]
    assert [a["vehicle"] for a in meta["airframes"]] == ["hummingbird-draw-000",
                                                          "hummingbird-draw-001"]
    assert ds.n_flights == 4 * 4  # random.yaml: 4 flights per task
    # no drawn vehicle diverges on its drawn gains: every flight stays within 2.5 m of its
    # setpoints (fast references under wind and bias lag up to about 1.7 m on the spec's own
    # vehicle too)
    for f in range(ds.n_flights):
        fl = ds.flight(f)
        err = np.linalg.norm(fl["p"][1:] - fl["sp"][:-1], axis=1)
        assert np.isfinite(err).all(), f
        assert err.max() < 2.5, f
    # the same spec without the distribution flies every task on the one vehicle: the flights
    # differ, so the draws reached the engine
    ds0 = generate(replace(spec, distribution=None))
    assert "airframes" not in ds0.meta
    assert not np.allclose(ds0.arrays["p"], ds.arrays["p"])


@pytest.mark.parametrize(("airframes", "gains", "message"), [
    ("  count: 0\n", None, "airframes.count: expected a whole number of vehicles in [1, 10000]"),
    ("  count: 4\n  wingspan: [1, 2]\n", None, "airframes.wingspan: unknown range"),
    ("  count: 4\n  mass: [2.5, 0.4]\n", None, "airframes.mass: need 0 <= low <= high"),
    ("  count: 4\n  mass: [0.4]\n", None, "airframes.mass: expected [low, high], two numbers"),
    ("  count: 4\n  thrust_to_weight: [1.1, 3.0]\n", None,
     "thrust_to_weight: a vehicle needs a thrust-to-weight ratio of at least 1.2"),
    (None, "  position_p_xy: [0.6, .nan]", "gains.position_p_xy: need 0 <= low <= high"),
    (None, "  position_gain: [0.6, 1.6]", "gains.position_gain: unknown range"),
])
def test_a_bad_distribution_is_refused_where_it_is_wrong(tmp_path: Path, airframes: str | None,
                                                         gains: str | None, message: str) -> None:
    text = _spec_text(airframes=airframes, gains=gains)
    if airframes is not None and "mass:" in airframes:  # the override comes before the shipped
        text = text.replace("  mass: [0.4, 2.5]", "  # mass")  # one; YAML keeps the last key
    if airframes is not None and "thrust_to_weight:" in airframes:
        text = text.replace("  thrust_to_weight: [1.6, 4.5]", "  # thrust_to_weight")
    path = _write(tmp_path, text)
    with pytest.raises(ParamsError) as err:
        load_spec(path, root=ROOT)
    assert message in str(err.value)
    assert f"{path}:" in str(err.value)  # the file and line it is on


def test_an_airframe_distribution_states_every_range(tmp_path: Path) -> None:
    text = _spec_text().replace("  moment_to_thrust: [0.010, 0.030]", "  # moment_to_thrust")
    with pytest.raises(ParamsError, match="missing moment_to_thrust"):
        load_spec(_write(tmp_path, text), root=ROOT)


def test_gains_alone_keep_the_spec_vehicle(tmp_path: Path) -> None:
    text = _spec_text()
    start, end = text.index("airframes:\n"), text.index("# The fixed controller's gains")
    text = text[:start] + text[end:].replace("gains:\n", "gains:\n  count: 3\n  seed: 1\n")
    spec = load_spec(_write(tmp_path, text), root=ROOT)
    assert spec.distribution is not None
    assert spec.distribution.airframes == {}
    draws = spec.distribution.draws(load_vehicle("hummingbird"), load_fc("px4"))
    assert all(d.vehicle == load_vehicle("hummingbird") for d in draws)
    assert len({d.fc.gains.pos_p_xy for d in draws}) == 3
    assert all(math.isfinite(d.fc.gains.rate_p_roll) for d in draws)
