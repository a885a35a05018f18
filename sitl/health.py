"""`python -m sitl.health [--port 18570] [--listen 14550] [--timeout 3]`: exit 0 if the SITL
answers a ground station heartbeat with its own within the timeout (a container health check),
1 otherwise.

The GCS link keeps the first sender as its partner for good (as PX4), so every check writes from
the same address, the link's default remote 127.0.0.1:14550: the first check becomes the partner
and the later ones, from the same port, are still it. An ephemeral port would hold the link for
the first check only."""

from __future__ import annotations

import argparse
import socket
import sys
import time

from pymavlink import mavutil

from mtcommon.argparsing import HelpFormatter


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sitl.health", description=__doc__,
                                formatter_class=HelpFormatter)
    p.add_argument("--host", default="127.0.0.1", help="the SITL's address")
    p.add_argument("--port", type=int, default=18570, help="the SITL's GCS link port (18570+i)")
    p.add_argument("--listen", type=int, default=14550,
                   help="local port to write from and listen on (the GCS link's remote)")
    p.add_argument("--timeout", type=float, default=3.0, help="seconds to wait for its heartbeat")
    args = p.parse_args(argv)
    conn = mavutil.mavlink_connection(f"udpout:{args.host}:{args.port}", source_system=254,
                                      source_component=190, dialect="common")
    conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        conn.port.bind(("127.0.0.1" if args.host in ("127.0.0.1", "localhost") else "0.0.0.0",
                        args.listen))
    except OSError as exc:
        print(f"sitl.health: cannot listen on UDP port {args.listen}: {exc.strerror or exc}",
              file=sys.stderr)
        conn.close()
        return 1
    deadline = time.monotonic() + args.timeout
    try:
        while time.monotonic() < deadline:
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if msg is not None and msg.get_srcComponent() == 1:
                print(f"sitl.health: heartbeat from system {msg.get_srcSystem()}")
                return 0
    finally:
        conn.close()
    print(f"sitl.health: no heartbeat on {args.host}:{args.port} within {args.timeout:g} s",
          file=sys.stderr)
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
