"""The flight's methods and estimate profiles by their command-line names (`companion fly
--method` and `--estimate`, fleet, demo, px4-compare). A StrEnum: each member is its name's
string, so logs, JSON and MQTT payloads carry the same text. Standard library only: the command
line's help imports it."""

from __future__ import annotations

from enum import StrEnum


class FlyMethod(StrEnum):
    NONE = "none"  # uncorrected
    PAPER = "paper"  # the method as published
    RULE = "rule"  # the non-learned rule: the evaluator's no_predictor variant, its tuned gains
    BEST = "best"  # the product


METHOD_CHOICES = tuple(m.value for m in FlyMethod)  # plain strings: argparse shows their repr

# the estimate profiles `companion fly --estimate` takes (params/estimates/): each flies the gains
# `companion tune --estimate` chose under it (params/tuned-gains.yaml METHOD@PROFILE), else the
# truth's; px4-sih is EKF2 as measured on PX4 SIH with RTK-grade GNSS
FLY_ESTIMATES = ("ideal", "mocap", "vision", "gnss", "px4-sih")
