"""Perception: pure functions from an RGB image to the feature vectors the learner observes.

``extract_features(image, calibration=None) -> Features`` (layout: :mod:`spec.features`);
colour thresholds in :mod:`perception.calibration` (defaults: ``perception/data/colors.json``).
"""

from perception.calibration import Calibration, HsvRange, default_calibration, load_calibration
from perception.features import Features, extract_features

__all__ = ["Calibration", "Features", "HsvRange", "default_calibration", "extract_features",
           "load_calibration"]
