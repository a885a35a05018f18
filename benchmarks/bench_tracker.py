"""The Tracker's cost per step and per relearn in closed loop, and the whole evaluation's time.

Steps are timed inside the evaluator's loop (the same code flight runs), relearning excluded
from the step and timed on its own. Targets: step p99 <= 0.2 ms (paper), <= 5 ms (best);
relearn p99 <= 10 ms; `companion eval` <= 5 minutes on this machine.
"""

from __future__ import annotations

import time

import numpy as np

from companion.config import load_tracker_config, load_tuned_gains
from companion.evaluation.evaluate import evaluate
from companion.evaluation.runs import fly_variants, scenario_flight
from companion.evaluation.variants import Models, load_variants, variant_method
from companion.scenarios import load_scenarios


def step_costs(quick: bool) -> dict[str, float]:
    cfg = load_tracker_config()
    variants = load_variants()
    tuned = load_tuned_gains()
    models = Models()
    flight = scenario_flight(load_scenarios(names=["F2*-slalom"])[0])
    out: dict[str, float] = {}
    print("Tracker per step in closed loop (F2*-slalom; ms):")
    for fc in ("pd", "px4"):
        for name in ("baseline", "no_predictor", "paper", "best"):
            v = variants[name]
            # one variant per engine, so that no other Tracker's work is interleaved
            runs = fly_variants(flight, fc, [(v, variant_method(v, cfg, fc, tuned=tuned))],
                                cfg=cfg, models=models, runs=2 if quick else 8)
            steps = np.concatenate([r.step_s for r in runs]) * 1e3
            relearn = np.array([s for r in runs for s in r.relearn_s]) * 1e3
            out[f"{fc}_{name}_step_ms_p50"] = float(np.median(steps))
            out[f"{fc}_{name}_step_ms_p99"] = float(np.percentile(steps, 99))
            line = (f"  {fc:4} {name:13} step p50 {np.median(steps):6.3f}  "
                    f"p99 {np.percentile(steps, 99):6.3f}  ({len(steps)} steps)")
            if relearn.size:
                out[f"{fc}_{name}_relearn_ms_p99"] = float(np.percentile(relearn, 99))
                line += (f"   relearn p50 {np.median(relearn):6.2f}  p99 "
                         f"{np.percentile(relearn, 99):6.2f}  ({relearn.size} relearns)")
            print(line, flush=True)
    return out


def run(quick: bool = False) -> dict[str, float]:
    out = step_costs(quick)
    if not quick:
        start = time.perf_counter()
        rows, _ = evaluate(progress=False)
        out["eval_s"] = time.perf_counter() - start
        print(f"companion eval (all {len(rows)} rows, 8 runs each, default workers): "
              f"{out['eval_s']:.0f} s")
    return out
