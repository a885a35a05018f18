"""Run every benchmark: `python -m benchmarks [--quick] [--json out/benchmarks.json]`.

Timings compare ratios within one run on a shared, noisy machine; each figure is the best of a
few repeats (the least disturbed), and the machine's load is printed beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from benchmarks import (
    bench_engine,
    bench_flight,
    bench_learning,
    bench_mqtt,
    bench_server,
    bench_tracker,
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    p.add_argument("--quick", action="store_true", help="shorter runs (a smoke test of the benches)")
    p.add_argument("--json", type=Path, default=Path("out/benchmarks.json"))
    p.add_argument("--only", choices=["engine", "server", "learning", "tracker", "flight", "mqtt"])
    args = p.parse_args(argv)
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}", flush=True)
    results: dict[str, object] = {}
    if args.only in (None, "engine"):
        results["engine"] = bench_engine.run(quick=args.quick)
    if args.only in (None, "server"):
        results["server"] = bench_server.run(quick=args.quick)
    if args.only in (None, "learning"):
        results["learning"] = bench_learning.run(quick=args.quick)
    if args.only in (None, "tracker"):
        results["tracker"] = bench_tracker.run(quick=args.quick)
    if args.only in (None, "flight"):
        results["flight"] = bench_flight.run(quick=args.quick)
    if args.only in (None, "mqtt"):
        results["mqtt"] = bench_mqtt.run(quick=args.quick)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
