"""The flight's methods and estimate profiles by their command-line names (`companion fly
--method` and `--estimate`, fleet, demo, px4-compare). A StrEnum: each member is its name's
string, so logs, JSON and MQTT payloads carry the same text. The standard library and the data
locator only: the command line's help imports it."""

from __future__ import annotations

from enum import StrEnum

from mtcommon.data import params_dir


class FlyMethod(StrEnum):
    NONE = "none"  # uncorrected
    PAPER = "paper"  # the method as published
    RULE = "rule"  # the non-learned rule: the evaluator's no_predictor variant, its tuned gains
    BEST = "best"  # the product


METHOD_CHOICES = tuple(m.value for m in FlyMethod)  # plain strings: argparse shows their repr


def fly_estimates() -> tuple[str, ...]:
    """The estimate profiles `companion fly --estimate` takes: the shipped ones
    (params/estimates/*.yaml, read from the folder so that a profile added there is one). Each
    flies the gains `companion tune --estimate` chose under it (params/tuned-gains.yaml
    METHOD@PROFILE), else the truth's."""
    return tuple(sorted(p.stem for p in (params_dir() / "estimates").glob("*.yaml")))
