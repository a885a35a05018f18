"""Shared fixtures: shipped vehicles and gain profiles."""

from __future__ import annotations

import pytest

from sitl.fcparams import FCProfile, load_fc
from sitl.vehicle import Vehicle, load_vehicle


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
