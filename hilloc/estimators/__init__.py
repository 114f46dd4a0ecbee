"""Estimators: pure objects with ``predict`` and ``update`` that return sets, never do I/O."""

from hilloc.estimators.correspondence import Correspondence, prune
from hilloc.estimators.motion import BicycleMotion, MotionModel, OmnidirectionalMotion
from hilloc.estimators.set_theoretic import LocalizerConfig, SetTheoreticLocalizer
from hilloc.estimators.types import (
    Detection,
    LocalizerState,
    RobotGeometry,
    SensorModel,
    SensorState,
    StepStatus,
)

__all__ = [
    "BicycleMotion",
    "Correspondence",
    "Detection",
    "LocalizerConfig",
    "LocalizerState",
    "MotionModel",
    "OmnidirectionalMotion",
    "RobotGeometry",
    "SensorModel",
    "SensorState",
    "SetTheoreticLocalizer",
    "StepStatus",
    "prune",
]
