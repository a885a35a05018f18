"""Shared fixtures: shipped vehicles and gain profiles."""

from __future__ import annotations

import pytest

from sitl.fcparams import FCProfile, load_fc
from sitl.vehicle import Vehicle, load_vehicle


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the groups
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Under `--dist loadgroup` (scripts/test), every test that flies a SITL subprocess in real
    time (marked mavlink) runs on one worker, one flight at a time, and every other file as one
    group, as `--dist loadfile` ran them. Two flights side by side on two cores, each a SITL at
    2-3 times real time, a MAVSDK server, a companion and its relearn worker, beside the other
    tests, starved one of them for over a second: CI saw offboard-loss Returns, lost links and a
    smoke flight whose telemetry stalled 0.3 s."""
    for item in items:
        live = item.get_closest_marker("mavlink") is not None
        item.add_marker(pytest.mark.xdist_group("live" if live else item.nodeid.split("::")[0]))


@pytest.fixture(scope="session", params=["hummingbird", "x500"])
def vehicle(request: pytest.FixtureRequest) -> Vehicle:
    return load_vehicle(request.param)


@pytest.fixture(scope="session")
def hummingbird() -> Vehicle:
    return load_vehicle("hummingbird")


@pytest.fixture(scope="session")
def px4() -> FCProfile:
    return load_fc("px4")


@pytest.fixture(scope="session")
def pd() -> FCProfile:
    return load_fc("pd")
