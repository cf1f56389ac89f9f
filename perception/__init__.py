"""Perception: pure functions from an RGB image to the feature vectors the learner observes."""
