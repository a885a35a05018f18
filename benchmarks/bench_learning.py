"""The online core's costs: predict one sample, adapt on K = 20, prune a 2,000-sample history;
and the offline cost of making a shipped model (dataset generation plus meta-training)."""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from companion.learning.model import load_model
from companion.learning.pruning import prune
from companion.learning.shipped import rebuild
from mtcommon.data import params_dir

MODELS = params_dir() / "models"


def per_call_us(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median and 99th percentile of one call, microseconds."""
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    a = np.array(times) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99))


def run(quick: bool = False) -> dict[str, float]:
    n = 200 if quick else 2000
    out: dict[str, float] = {}
    rng = np.random.default_rng(0)
    for name in ("paper-table1-pd", "broad-state-pd"):
        m = load_model(MODELS / name)
        x1 = rng.normal(size=(1, m.features.n_in)) * m.x_std + m.x_mean
        xk = rng.normal(size=(20, m.features.n_in)) * m.x_std + m.x_mean
        yk = rng.normal(size=(20, m.features.n_out)) * m.y_std + m.y_mean
        grad10 = m.with_adaptation(mode="gradient", steps=10)
        ridge = m.with_adaptation(mode="closed_form")
        out[f"{name}_predict_us"] = per_call_us(partial(m.predict, x1), n)[1]
        out[f"{name}_adapt_gradient_10_steps_us"] = per_call_us(partial(grad10.adapt, xk, yk),
                                                                n // 4)[1]
        out[f"{name}_adapt_closed_form_us"] = per_call_us(partial(ridge.adapt, xk, yk), n // 4)[1]
    history = rng.normal(size=(2000, 18))
    out["prune_2000_us"] = per_call_us(lambda: prune(history, 20, seed=0), 20 if quick else 100)[1]
    print("online core (p99 of one call):")
    for key, value in out.items():
        print(f"  {key:44} {value / 1000:8.3f} ms")
    if not quick:
        with tempfile.TemporaryDirectory() as work:
            t = time.perf_counter()
            rebuild(Path(work), only=["paper-table1-pd"], target=Path(work) / "model")
            out["rebuild_paper_table1_pd_s"] = time.perf_counter() - t
            t = time.perf_counter()
            rebuild(Path(work), only=["broad-state-pd"], target=Path(work) / "model")
            out["rebuild_broad_state_pd_s"] = time.perf_counter() - t
        print(f"  dataset + meta-training, paper-table1-pd:  {out['rebuild_paper_table1_pd_s']:6.1f} s")
        print(f"  dataset + meta-training, broad-state-pd:   {out['rebuild_broad_state_pd_s']:6.1f} s")
    return out
