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
    bench_fleet,
    bench_flight,
    bench_learning,
    bench_mqtt,
    bench_server,
    bench_sweep,
    bench_tracker,
)

BENCHES = {"engine": bench_engine, "server": bench_server, "learning": bench_learning,
           "tracker": bench_tracker, "flight": bench_flight, "mqtt": bench_mqtt,
           "sweep": bench_sweep, "fleet": bench_fleet}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    p.add_argument("--quick", action="store_true", help="shorter runs (a smoke test of the benches)")
    p.add_argument("--json", type=Path, default=Path("out/benchmarks.json"))
    p.add_argument("--only", choices=list(BENCHES))
    args = p.parse_args(argv)
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}", flush=True)
    results: dict[str, object] = {}
    for name, bench in BENCHES.items():
        if args.only in (None, name):
            results[name] = bench.run(quick=args.quick)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
