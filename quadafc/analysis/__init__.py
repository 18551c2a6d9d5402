"""Metrics: step characteristics, tracking errors and body jerk."""

from quadafc.analysis.jerk import jerk, rms
from quadafc.analysis.metrics import METRIC_NAMES, MetricsConfig, axis_metrics, step_info

__all__ = ["METRIC_NAMES", "MetricsConfig", "axis_metrics", "jerk", "rms", "step_info"]
