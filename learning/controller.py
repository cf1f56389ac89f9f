"""The learned controller for the robot loop: features in, action index out.

Inside: the policy's state pipeline (per-object CVA estimators -> lost flags -> quantiser,
:class:`learning.policy.StateCoder` with batch 1) and its modular Q tables, acting greedily.
It holds an action as training did: a new decision is taken when the discrete state changes
(with the policy's ``hold_on`` departure: the state of its leading components,
:func:`learning.policy.hold_codes`) or after the policy's ``hold_cap`` control periods; with
the policy's ``escape`` departure
(:func:`learning.qlearning.escape_values`) a hold-cap decision in an unchanged state does
not re-choose the held action, as in training and :func:`learning.train.evaluate`. Call
:meth:`LearnedController.act` once per control period (``sim.field.CONTROL_PERIOD_S``);
``stamp_ns`` is used only to reject time going backwards (a sign of a replayed or restarted
stream without :meth:`reset`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from learning.policy import LearnedPolicy, action_codes, check_hold_on, hold_codes
from learning.qlearning import escape_values, greedy


class LearnedController:
    """Greedy modular-Q controller over one stream of feature vectors."""

    def __init__(self, policy: LearnedPolicy, epsilon: float = 0.0, seed: int = 0,
                 escape: bool | None = None) -> None:
        if not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
        self.policy = policy
        self.epsilon = float(epsilon)
        #: hold-cap escape (:func:`learning.qlearning.escape_values`); default: as trained
        self.escape = bool(policy.meta.get("escape", False)) if escape is None else bool(escape)
        self._hold_on = policy.meta.get("hold_on")
        check_hold_on(self._hold_on, policy.q)  # a bad value in a policy file fails here
        self._rng = np.random.default_rng(seed)
        self._coder = policy.coder(1)
        self.reset()

    @classmethod
    def load(cls, policy_path: str | Path, **kwargs) -> LearnedController:
        """Load a policy file written by training (``RUN/policy.npz``)."""
        return cls(LearnedPolicy.load(policy_path), **kwargs)

    def reset(self) -> None:
        """Start of a trial: estimators at rest, nothing held."""
        self._coder.reset()
        self._action = 0
        self._held = -1
        self._hold = 0
        self._last_ns: int | None = None

    @property
    def action(self) -> int:
        """The action currently in effect."""
        return self._action

    def act(self, features: np.ndarray, stamp_ns: int) -> int:
        """One control period: the action (0..6, :data:`sim.kinematics.ACTIONS`) to apply.

        Args:
            features: ``(20,)`` perception's feature vector (ball, goal, robot blocks).
            stamp_ns: capture time of the features.
        """
        f = np.asarray(features, dtype=float).reshape(-1)
        if f.shape != (20,):
            raise ValueError(f"features must have 20 values, got {f.shape}")
        if self._last_ns is not None and stamp_ns < self._last_ns:
            raise ValueError(f"stamp_ns went backwards ({stamp_ns} < {self._last_ns}); call "
                             "reset() at the start of a new stream")
        self._last_ns = int(stamp_ns)
        q = self.policy.q
        b, g, k = self._coder.codes(action_codes([self._action]), f[None, :])
        shoot = q.shoot_state(b, g)
        comb = int(q.comb_state(shoot, k)[0])
        key = comb if self._hold_on is None else int(hold_codes(q, b, g, k, self._hold_on)[0])
        self._hold += 1
        if key != self._held or self._hold >= self.policy.hold_cap or self._held < 0:
            values = q.action_values(shoot, k)
            if self.escape and key == self._held:
                values = escape_values(values, [self._action], [True])
            if self.epsilon and self._rng.random() < self.epsilon:
                self._action = int(self._rng.integers(0, values.shape[-1]))
            else:
                self._action = int(greedy(values, self._rng)[0])
            self._held, self._hold = key, 0
        return self._action
