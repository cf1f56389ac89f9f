"""Learning: CVA model and estimator, quantiser, modular Q-learning, complexity control."""
