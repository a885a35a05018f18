"""Test support: a real `sitl run` subprocess on loopback, started and stopped by the test."""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager

from companion.flight.sitlproc import SitlProcess

__all__ = ["SitlProcess", "sitl_process"]

# COM_OF_LOSS_T in wall seconds at any speed factor. The SITL counts the offboard timeout in
# simulated time, as PX4 in lockstep does, so at --speed k a companion hiccup of 1/k s of a loaded
# CI machine was an offboard failsafe (CI: a disarm test ended by a Return instead). A test about
# the timeout itself passes its own --param COM_OF_LOSS_T.
OFFBOARD_LOSS_WALL_S = 1.0

# Instances rotate so that consecutive tests never reuse a port still held by a slow stop. Under
# pytest-xdist (scripts/test runs two workers, file by file) each worker has its own range, away
# from every instance a test names itself (12-17, 30, 39-51, 59-66, 77; 9 is PX4 SIH's) and from
# their i +/- 40 (PX4's ports give instance i + 40 the MAVSDK port of instance i's offboard link).
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
_FIRST = {"gw0": 1, "gw1": 201}.get(_WORKER, 1)
if _WORKER not in ("gw0", "gw1"):
    raise RuntimeError(f"tests/support: instance ranges for two xdist workers, not {_WORKER}")
_instances = itertools.cycle(range(_FIRST, _FIRST + 8))


@contextmanager
def sitl_process(*args: str, speed: float = 1.0, instance: int | None = None,
                 ready_timeout: float = 120.0, extra_env: dict[str, str] | None = None,
                 check_exit: bool = True, mavsdk_port: int | None = None) -> Iterator[SitlProcess]:
    """Start `python -m sitl run` and wait until it listens; SIGTERM it afterwards (exit 0)."""
    i = next(_instances) if instance is None else instance
    if not any(a.startswith("COM_OF_LOSS_T=") for a in args):
        args = ("--param", f"COM_OF_LOSS_T={min(60.0, OFFBOARD_LOSS_WALL_S * speed):g}", *args)
    # fc None: the SITL's own default profile, as `sitl run` without --fc
    sp = SitlProcess.start(instance=i, speed=speed, fc=None, args=args, env=extra_env,
                           wait=False, mavsdk_port=mavsdk_port)
    sp.wait_ready(ready_timeout)
    try:
        yield sp
    finally:
        code = sp.terminate()
        time.sleep(0.05)
        if check_exit:  # a test that kills the SITL on purpose says so
            assert code == 0, f"sitl exited with {code}:\n" + "\n".join(sp.output[-30:])
