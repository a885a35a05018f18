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


def _get(rows: Sequence[Row], scenario: str, fc: str, estimate: str, variant: str) -> Row | None:
    for r in rows:
        if (r.scenario, r.fc, r.estimate, r.variant) == (scenario, fc, estimate, variant):
            return r
    return None


# best's average deviation on F1* and F2* with PD, by estimate profile (issue 12: at most 1 cm
# under mocap; the true state keeps the first version's 0.5 cm)
_BEST_PD_CM = {"ideal": 0.5, "mocap": 1.0}
RELEARNS_MAX = 10  # per flight under noise (the paper counts 9 on F1*)


def checks(rows: Sequence[Row]) -> list[Check]:
    out = []
    groups = sorted({(r.scenario, r.fc, r.estimate) for r in rows},
                    key=lambda p: (p[2] != "ideal", p[2], p[1], p[0]))
    for s, fc, est in groups:
        base, paper = _get(rows, s, fc, est, "baseline"), _get(rows, s, fc, est, "paper")
        best, nopred = _get(rows, s, fc, est, "best"), _get(rows, s, fc, est, "no_predictor")
        where = f"{s} {fc}" if est == "ideal" else f"{s} {fc} {est}"
        if base and paper:
            out.append(Check(f"{where}: baseline / paper (avg dev)",
                             base.avg_dev_cm / paper.avg_dev_cm, "report (paper: 8.1, 10.4)", True))
        if best and nopred:
            ratio = nopred.avg_dev_cm / best.avg_dev_cm
            out.append(Check(f"{where}: no_predictor / best (avg dev)", ratio, ">= 1.5",
                             ratio >= 1.5))
            if fc == "pd" and est == "ideal":
                tr = nopred.track_err_cm / best.track_err_cm
                out.append(Check(f"{where}: no_predictor / best (tracking error)", tr, ">= 5",
                                 tr >= 5.0))
        limit = _BEST_PD_CM.get(est)
        if best and limit is not None and fc == "pd" and s in ("F1*-slalom", "F2*-slalom"):
            out.append(Check(f"{where}: best avg dev (cm)", best.avg_dev_cm, f"<= {limit:g}",
                             best.avg_dev_cm <= limit))
        if best and est != "ideal":
            out.append(Check(f"{where}: best relearns per flight", best.relearns,
                             f"<= {RELEARNS_MAX}", best.relearns <= RELEARNS_MAX))
        if best and base and fc == "px4":
            ratio = base.max_dev_cm / best.max_dev_cm
            out.append(Check(f"{where}: baseline / best (max dev)", ratio, ">= 2", ratio >= 2.0))
    for r in rows:
        if r.variant != "baseline" and r.avg_dev_cm > 0:
            ratio = r.worst_avg_dev_cm / r.avg_dev_cm
            if ratio > 2.0:
                out.append(Check(f"{r.scenario} {r.fc} {r.estimate} {r.variant}: worst / median run", ratio,
                                 "<= 2 (no divergence)", False))
    return out


def format_checks(cs: Sequence[Check]) -> str:
    lines = []
    for c in cs:
        mark = "  " if c.target.startswith("report") else ("ok" if c.passed else "MISS")
        lines.append(f"{mark:>4}  {c.what:<55} {c.value:8.2f}   target {c.target}")
    return "\n".join(lines)
