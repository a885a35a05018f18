"""Sweep throughput: ten-second closed-loop runs per second of wall time, 1 and 2 workers.

The grid is params/sweeps/test-families.yaml with its draws cut to 25: 5 families x 2 FC
profiles x 25 draws x 4 variants (baseline, paper, no_predictor, best) = 1,000 runs, each 10 s of
mission plus the 1 s hold at the end. Flown three ways in one run of this bench (so that the
ratios compare like with like on a shared machine): one process, a pool of two, and a local Ray
instance with two CPUs (when Ray is installed).
Targets: 1,000 ten-second runs in at most 5 minutes on 2 cores; scaling efficiency
= throughput(2) / (2 x throughput(1)).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import yaml

from companion.sweep.run import sweep

ROOT = Path(__file__).resolve().parents[1]


def bench_grid(directory: Path, draws: int) -> Path:
    grid = yaml.safe_load((ROOT / "params" / "sweeps" / "test-families.yaml").read_text())
    grid.update(name=f"bench-{draws}", draws=draws, batch=min(grid["batch"], draws))
    for fam in grid["families"].values():  # missions relative to the repository
        fam["missions"] = [str(ROOT / m) for m in fam["missions"]]
    path = directory / "grid.yaml"
    path.write_text(yaml.safe_dump(grid))
    return path


def run(quick: bool = False) -> dict[str, float]:
    draws = 5 if quick else 25
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        grid = bench_grid(Path(tmp), draws)
        ways: list[tuple[str, int, str | None]] = [("1 process", 1, None), ("2 processes", 2, None)]
        try:
            import ray  # noqa: F401, PLC0415 - optional
            ways.append(("Ray local, 2 CPUs", 2, "local"))
        except ImportError:
            print("  (Ray not installed: pip install 'meta-tracking[sweep]')")
        for label, workers, ray_address in ways:
            r = sweep(grid, Path(tmp) / label.replace(" ", "_"), workers=workers,
                      ray_address=ray_address, plots=False, progress=None)
            key = "ray2" if ray_address else f"workers{workers}"
            out[f"{key}_runs"] = r.runs_flown
            out[f"{key}_s"] = r.seconds
            out[f"{key}_runs_per_s"] = r.runs_per_s
            print(f"  {label:<18} {r.runs_flown} runs in {r.seconds:6.1f} s: "
                  f"{r.runs_per_s:5.1f} runs/s, {1000 / r.runs_per_s:5.1f} s per 1,000 runs "
                  f"(load {os.getloadavg()[0]:.2f})", flush=True)
    out["scaling_efficiency_2"] = out["workers2_runs_per_s"] / (2 * out["workers1_runs_per_s"])
    print(f"  scaling efficiency with 2 workers: {out['scaling_efficiency_2']:.2f}; "
          f"1,000 runs on 2 workers: {1000 / out['workers2_runs_per_s']:.0f} s (target 300 s)")
    return out
