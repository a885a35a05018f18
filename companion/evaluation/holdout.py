"""Held-out faults: what the shipped models were trained on, and whether a fault is too near it.

The evaluator's test faults and every fault a sweep draws must lie outside the training tasks
(tests/test_evaluator.py checks the former; the sweep rejects and redraws the latter).
"""

from __future__ import annotations

from functools import cache

from companion.learning.dataset import load_spec
from companion.learning.shipped import shipped_models
from sitl.faults import AttitudeBias, Fault, ThrustLoss

# Two faults closer than this (efficiency, rad) count as the same fault.
SAME_FAULT_TOLERANCE = 0.005


def same_fault(a: Fault, b: Fault, tol: float = SAME_FAULT_TOLERANCE) -> bool:
    """Thrust losses on the same rotor with efficiencies within tol, or attitude biases within
    tol rad on both axes. Wind is never held out: no test wind is kept out of training."""
    if isinstance(a, ThrustLoss) and isinstance(b, ThrustLoss):
        return a.rotor == b.rotor and abs(a.efficiency - b.efficiency) <= tol
    if isinstance(a, AttitudeBias) and isinstance(b, AttitudeBias):
        return abs(a.roll_rad - b.roll_rad) <= tol and abs(a.pitch_rad - b.pitch_rad) <= tol
    return False


@cache
def training_faults() -> tuple[Fault, ...]:
    """Every fault of every task of every shipped model's training set."""
    specs = sorted({m.dataset for m in shipped_models()})
    return tuple(f for spec in specs for t in load_spec(spec).tasks for f in t.faults)


def trained_on(fault: Fault, tol: float = SAME_FAULT_TOLERANCE) -> Fault | None:
    """The first training fault that counts as the same as `fault`, or None (held out)."""
    return next((f for f in training_faults() if same_fault(fault, f, tol)), None)
