"""The issue's targets, checked on the evaluator's rows: what passed and by how much."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from companion.evaluation.evaluate import Row


@dataclass(frozen=True)
class Check:
    what: str
    value: float
    target: str
    passed: bool


def _get(rows: Sequence[Row], scenario: str, fc: str, variant: str) -> Row | None:
    for r in rows:
        if (r.scenario, r.fc, r.variant) == (scenario, fc, variant):
            return r
    return None


def checks(rows: Sequence[Row]) -> list[Check]:
    out = []
    pairs = sorted({(r.scenario, r.fc) for r in rows}, key=lambda p: (p[1], p[0]))
    for s, fc in pairs:
        base, paper = _get(rows, s, fc, "baseline"), _get(rows, s, fc, "paper")
        best, nopred = _get(rows, s, fc, "best"), _get(rows, s, fc, "no_predictor")
        if base and paper:
            out.append(Check(f"{s} {fc}: baseline / paper (avg dev)",
                             base.avg_dev_cm / paper.avg_dev_cm, "report (paper: 8.1, 10.4)", True))
        if best and nopred:
            ratio = nopred.avg_dev_cm / best.avg_dev_cm
            out.append(Check(f"{s} {fc}: no_predictor / best (avg dev)", ratio, ">= 1.5", ratio >= 1.5))
            if fc == "pd":
                tr = nopred.track_err_cm / best.track_err_cm
                out.append(Check(f"{s} {fc}: no_predictor / best (tracking error)", tr, ">= 5",
                                 tr >= 5.0))
        if best and fc == "pd" and s in ("F1*-slalom", "F2*-slalom"):
            out.append(Check(f"{s} {fc}: best avg dev (cm)", best.avg_dev_cm, "<= 0.5",
                             best.avg_dev_cm <= 0.5))
        if best and base and fc == "px4":
            ratio = base.max_dev_cm / best.max_dev_cm
            out.append(Check(f"{s} {fc}: baseline / best (max dev)", ratio, ">= 2", ratio >= 2.0))
    for r in rows:
        if r.variant != "baseline" and r.avg_dev_cm > 0:
            ratio = r.worst_avg_dev_cm / r.avg_dev_cm
            if ratio > 2.0:
                out.append(Check(f"{r.scenario} {r.fc} {r.variant}: worst / median run", ratio,
                                 "<= 2 (no divergence)", False))
    return out


def format_checks(cs: Sequence[Check]) -> str:
    lines = []
    for c in cs:
        mark = "  " if c.target.startswith("report") else ("ok" if c.passed else "MISS")
        lines.append(f"{mark:>4}  {c.what:<55} {c.value:8.2f}   target {c.target}")
    return "\n".join(lines)
