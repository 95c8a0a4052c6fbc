"""Sensors and state estimation: what a real AGV measures, and the controller's state
from it (docs/estimation.md)."""

from .estimator import Estimator, EstimatorDesign, EstimatorTuning, design_estimator
from .sensors import Measurements, Sensors, parse_sensors

__all__ = [
    "Sensors",
    "parse_sensors",
    "Measurements",
    "Estimator",
    "EstimatorDesign",
    "EstimatorTuning",
    "design_estimator",
]
