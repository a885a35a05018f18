"""The sweep's summary: per fault family and variant (over all FC profiles, and per profile),
the median, 90th and 99th percentile of the average and the largest path deviation, the
divergence rate and how often a variant did worse than no correction; variants paired on the
same draws, and where along each drawn parameter one did worse than another; and the
distributions."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.figures import save_figure

Row = dict[str, Any]
ALL = "all"


@dataclass(frozen=True)
class Stat:
    family: str
    fc: str  # a profile, or "all"
    variant: str
    runs: int
    avg_p50: float  # cm, path deviation averaged over a run
    avg_p90: float
    avg_p99: float
    max_p50: float  # cm, the run's largest path deviation
    max_p90: float
    max_p99: float
    diverged: float  # fraction of runs that left the diverged_cm corridor or blew up
    worse_than_baseline: float  # fraction of runs with a larger average than uncorrected (NaN: not flown)
    relearns_p50: float
    estimate: str = "ideal"  # the estimate profile flown (rows of older sweeps: ideal)


def _pct(values: list[float], q: float) -> float:
    # A NaN state (a vehicle that blew up) counts as an infinitely bad run, not as a missing one;
    # the percentile is always one run's own value (the next one up), never interpolated.
    a = np.sort([v if math.isfinite(v) else math.inf for v in values])
    return float(a[math.ceil(q / 100 * (a.size - 1))]) if a.size else math.nan


def _estimate(r: Row) -> str:
    return str(r.get("estimate", "ideal"))


def _stat(family: str, fc: str, variant: str, rows: list[Row], estimate: str = "ideal") -> Stat:
    avg = [r["avg_dev_cm"] for r in rows]
    mx = [r["max_dev_cm"] for r in rows]
    ratios = [r["ratio_to_baseline"] for r in rows if math.isfinite(r["ratio_to_baseline"])]
    worse = float(np.mean([x > 1.0 for x in ratios])) if ratios and variant != "baseline" else math.nan
    return Stat(family, fc, variant, len(rows), _pct(avg, 50), _pct(avg, 90), _pct(avg, 99),
                _pct(mx, 50), _pct(mx, 90), _pct(mx, 99),
                float(np.mean([r["diverged"] for r in rows])), worse,
                float(np.median([r["relearns"] for r in rows])), estimate)


def summarize(rows: Sequence[Row]) -> list[Stat]:
    """Per estimate profile: one Stat per (family, variant) over all FC profiles, then per
    (family, profile, variant)."""
    families = list(dict.fromkeys(r["family"] for r in rows))
    fcs = list(dict.fromkeys(r["fc"] for r in rows))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    estimates = list(dict.fromkeys(_estimate(r) for r in rows))
    out = []
    for est in estimates:
        for fc in [ALL, *fcs] if len(fcs) > 1 else fcs:
            for fam in families:
                for v in variants:
                    mine = [r for r in rows if r["family"] == fam and r["variant"] == v
                            and _estimate(r) == est and (fc == ALL or r["fc"] == fc)]
                    if mine:
                        out.append(_stat(fam, fc, v, mine, est))
    return out


@dataclass(frozen=True)
class Pair:
    """Variant a against variant b on the same draws (same faults, same start, same profile)."""

    family: str
    a: str
    b: str
    draws: int
    a_better_avg: float  # fraction of draws where a's average deviation is below b's
    a_better_max: float  # the same for the largest deviation
    ratio_p50: float  # median over draws of b's average deviation / a's
    estimate: str = "ideal"
    a_worse_avg: float = math.nan  # fraction of draws where a's average deviation is above b's


Case = dict[str, Row]  # one draw (estimate, family, mission, profile, draw, start): its rows by variant


def _cases(rows: Sequence[Row]) -> dict[tuple[Any, ...], Case]:
    """The rows grouped by draw, keyed (estimate, family, mission, fc, draw, start)."""
    by: dict[tuple[Any, ...], Case] = {}
    for r in rows:
        key = (_estimate(r), r["family"], r["mission"], r["fc"], r["draw"], r["start"])
        by.setdefault(key, {})[r["variant"]] = r
    return by


def _pairs(rows: Sequence[Row], cases: Sequence[Case]) -> list[tuple[str, str, list[tuple[Row, Row]]]]:
    """Every later variant of the grid (a) against every earlier one (b), with the draws both
    flew, (a's row, b's row) each; pairs with no common draw left out."""
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    out = []
    for i, a in enumerate(variants):
        for b in variants[:i]:
            both = [(c[a], c[b]) for c in cases if a in c and b in c]
            if both:
                out.append((a, b, both))
    return out


def paired(rows: Sequence[Row]) -> list[Pair]:
    """Every later variant of the grid against every earlier one, per estimate profile and
    family, and over all families ("all")."""
    by = _cases(rows)
    out = []
    families = list(dict.fromkeys(r["family"] for r in rows))
    for est in dict.fromkeys(_estimate(r) for r in rows):
        for fam in [*families, ALL] if len(families) > 1 else families:
            cases = [c for k, c in by.items() if k[0] == est and (fam == ALL or k[1] == fam)]
            out += [_pair(est, fam, a, b, both) for a, b, both in _pairs(rows, cases)]
    return out


def _pair(est: str, fam: str, a: str, b: str, both: list[tuple[Row, Row]]) -> Pair:
    ratio = [y["avg_dev_cm"] / x["avg_dev_cm"] for x, y in both if x["avg_dev_cm"] > 0]
    return Pair(fam, a, b, len(both),
                float(np.mean([x["avg_dev_cm"] < y["avg_dev_cm"] for x, y in both])),
                float(np.mean([x["max_dev_cm"] < y["max_dev_cm"] for x, y in both])),
                float(np.nanmedian(ratio)) if ratio else math.nan, est,
                float(np.mean([x["avg_dev_cm"] > y["avg_dev_cm"] for x, y in both])))


@dataclass(frozen=True)
class Loss:
    """Where variant a did worse than b on the same draws: over one estimate profile, family and
    FC profile, the share of draws a lost, and that share within each third of the draws ranked
    by one drawn parameter (a fault's field, the estimate's delay). A sweep's overall loss rate
    does not say whether a method loses everywhere a little or somewhere always; this does."""

    estimate: str
    family: str
    fc: str
    a: str
    b: str
    parameter: str  # the drawn column (f0.roll_rad, estimate_delay_s, ...)
    draws: int
    a_worse: float  # fraction of the draws where a's average deviation is above b's
    # per part, (lowest value, highest value, draws, fraction of them a lost): thirds of the
    # draws in the parameter's order, or one part per value where it took three or fewer
    parts: tuple[tuple[float, float, int, float], ...]


def losses(rows: Sequence[Row], parameters: Sequence[str]) -> list[Loss]:
    """For every pair `paired` compares, per estimate, family and FC profile where a lost at
    least one draw: the loss rate by thirds of each drawn parameter."""
    groups: dict[tuple[str, str, str], list[Case]] = {}
    for (est, fam, _, fc, _, _), case in _cases(rows).items():
        groups.setdefault((est, fam, fc), []).append(case)
    out = []
    for (est, fam, fc), cases in groups.items():
        for a, b, both in _pairs(rows, cases):
            worse = [x["avg_dev_cm"] > y["avg_dev_cm"] for x, y in both]
            if not any(worse):
                continue
            for name in parameters:
                values = [float(x.get(name, math.nan)) for x, _ in both]
                known = [(v, w) for v, w in zip(values, worse, strict=True) if math.isfinite(v)]
                if known:
                    out.append(Loss(est, fam, fc, a, b, name, len(both), float(np.mean(worse)),
                                    _parts(known)))
    return out


def _parts(known: list[tuple[float, bool]]) -> tuple[tuple[float, float, int, float], ...]:
    known = sorted(known)
    distinct = sorted({v for v, _ in known})
    if len(distinct) <= 3:
        groups = [[w for v, w in known if v == d] for d in distinct]
        return tuple((d, d, len(g), float(np.mean(g))) for d, g in zip(distinct, groups, strict=True))
    parts = np.array_split(np.arange(len(known)), 3)
    return tuple((known[int(p[0])][0], known[int(p[-1])][0], len(p),
                  float(np.mean([known[int(j)][1] for j in p]))) for p in parts if len(p))


def format_losses(found: Sequence[Loss]) -> list[str]:
    """Markdown lines: the loss table (nothing where no variant lost a draw)."""
    if not found:
        return []
    lines = ["", "Where a did worse than b (average deviation, paired draws), per FC profile: the "
             "share of the draws a lost within each third of them ranked by a drawn parameter "
             "(its range in brackets). Only where a lost at least one draw.", "",
             "| estimate | family | fc | a | b | draws | a worse | parameter | low | middle | "
             "high |", "|" + "---|" * 11]
    for x in found:
        cells = [f"{100 * w:.0f} % of {n} [{lo:.4g}, {hi:.4g}]" for lo, hi, n, w in x.parts]
        cells += [""] * (3 - len(cells))
        lines.append(f"| {x.estimate} | {x.family} | {x.fc} | {x.a} | {x.b} | {x.draws} | "
                     f"{100 * x.a_worse:.1f} % | {x.parameter} | " + " | ".join(cells) + " |")
    return lines


def format_summary(stats: Sequence[Stat], title: str, pairs: Sequence[Pair] = (),
                   found: Sequence[Loss] = ()) -> str:
    head = ("| estimate | family | fc | variant | runs | avg p50 | avg p90 | avg p99 | max p50 | "
            "max p90 | max p99 | diverged | worse than baseline | relearns p50 |")
    lines = [f"# {title}", "", "Path deviation in cm, on the true state: per run its average "
             "(avg) and its largest value (max); percentiles over runs.", "", head,
             "|" + "---|" * 14]
    for s in stats:
        worse = "" if math.isnan(s.worse_than_baseline) else f"{100 * s.worse_than_baseline:.1f} %"
        lines.append(f"| {s.estimate} | {s.family} | {s.fc} | {s.variant} | {s.runs} | {s.avg_p50:.2f} | "
                     f"{s.avg_p90:.2f} | {s.avg_p99:.2f} | {s.max_p50:.2f} | {s.max_p90:.2f} | "
                     f"{s.max_p99:.2f} | {100 * s.diverged:.1f} % | {worse} | {s.relearns_p50:g} |")
    if pairs:
        lines += ["", "Paired: variant a against variant b on the same draws (faults, start, FC "
                  "profile); ratio = b's average deviation / a's, median over draws.", "",
                  "| estimate | family | a | b | draws | a better (avg) | a worse (avg) | "
                  "a better (max) | ratio p50 |", "|" + "---|" * 9]
        lines += [f"| {p.estimate} | {p.family} | {p.a} | {p.b} | {p.draws} | "
                  f"{100 * p.a_better_avg:.1f} % | {100 * p.a_worse_avg:.1f} % | "
                  f"{100 * p.a_better_max:.1f} % | {p.ratio_p50:.2f} |" for p in pairs]
    lines += format_losses(found)
    return "\n".join(lines) + "\n"


def _clean(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def write_summary(stats: Sequence[Stat], pairs: Sequence[Pair], title: str, out: Path,
                  found: Sequence[Loss] = ()) -> None:
    (out / "summary.md").write_text(format_summary(stats, title, pairs, found))
    doc = {"summary": [_clean(asdict(s)) for s in stats], "paired": [_clean(asdict(p)) for p in pairs],
           "losses": [_clean(asdict(x)) for x in found]}
    (out / "summary.json").write_text(json.dumps(doc, indent=1) + "\n")


def plot_distributions(rows: Sequence[Row], out: Path) -> list[Path]:
    """Per family: the distribution (ECDF over runs) of the average and the largest deviation of
    every variant, one line style per FC profile."""
    import matplotlib  # noqa: PLC0415 - only when figures are asked for

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    paths = []
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    fcs = list(dict.fromkeys(r["fc"] for r in rows))
    colors = {v: f"C{i}" for i, v in enumerate(variants)}
    styles = dict(zip(fcs, ["-", "--", ":", "-."], strict=False))
    for fam in dict.fromkeys(r["family"] for r in rows):
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        for ax, key, label in ((axes[0], "avg_dev_cm", "average path deviation per run (cm)"),
                               (axes[1], "max_dev_cm", "largest path deviation per run (cm)")):
            for v in variants:
                for fc in fcs:
                    x = np.sort([r[key] for r in rows if r["family"] == fam and r["variant"] == v
                                 and r["fc"] == fc and math.isfinite(r[key])])
                    if x.size:
                        ax.step(x, np.arange(1, x.size + 1) / x.size, where="post",
                                color=colors[v], linestyle=styles.get(fc, "-"), label=f"{v} ({fc})")
            ax.set_xscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel("fraction of runs")
            ax.grid(True, which="both", alpha=0.3)
        axes[1].legend(fontsize=7, loc="lower right")
        fig.suptitle(f"{fam}: distribution over runs")
        paths.append(save_figure(fig, out / f"{fam}.png"))
    return paths
