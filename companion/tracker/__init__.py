"""The Tracker (paper IV-C): reference correction, runtime monitor, relearning. Pure code."""

from companion.tracker.driver import InlineRelearning, Relearning, Step, StepDriver
from companion.tracker.predictor import ModelPredictor, Now, Predictor
from companion.tracker.relearn import Relearned, RelearnJob, relearn
from companion.tracker.tracker import Command, Phase, Tracker

__all__ = ["Command", "InlineRelearning", "ModelPredictor", "Now", "Phase", "Predictor",
           "RelearnJob", "Relearned", "Relearning", "Step", "StepDriver", "Tracker", "relearn"]
