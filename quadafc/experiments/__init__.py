"""Experiments built on the simulation engine: trial-to-trial learning."""

from quadafc.experiments.trials import TrialLearningResult, learn_over_trials

__all__ = ["TrialLearningResult", "learn_over_trials"]
