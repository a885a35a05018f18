"""The flight's methods by their command-line names (`companion fly --method`, fleet, demo,
px4-compare). A StrEnum: each member is its name's string, so logs, JSON and MQTT payloads
carry the same text. Standard library only: the command line's help imports it."""

from __future__ import annotations

from enum import StrEnum


class FlyMethod(StrEnum):
    NONE = "none"  # uncorrected
    PAPER = "paper"  # the method as published
    RULE = "rule"  # the non-learned rule: the evaluator's no_predictor variant, its tuned gains
    BEST = "best"  # the product


METHOD_CHOICES = tuple(m.value for m in FlyMethod)  # plain strings: argparse shows their repr
