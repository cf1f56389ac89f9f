"""The learned controller for the robot loop: features in, action index out.

Inside: the policy's state pipeline (per-object CVA estimators -> lost flags -> quantiser,
:class:`learning.policy.StateCoder` with batch 1) and its modular Q tables, acting greedily.
It holds an action as training did: a new decision is taken when the discrete state changes
(with the policy's ``hold_on`` departure: the state of its leading components,
:func:`learning.policy.hold_codes`) or after the policy's ``hold_cap`` control periods; with
the policy's ``escape`` departure
(:func:`learning.qlearning.escape_values`) a hold-cap decision in an unchanged state does
not re-choose the held action, as in training and :func:`learning.train.evaluate`. Call
:meth:`LearnedController.act` once per control period (``spec.field.CONTROL_PERIOD_S``);
``stamp_ns`` is used only to reject time going backwards (a sign of a replayed or restarted
stream without :meth:`reset`).

:meth:`LearnedController.explain` tells what the last :meth:`~LearnedController.act` knew
(states, lost codes and ages, discrete codes, the module that chose and its values): the
robot loop records it every decision, and a replay of the log compares with it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from learning.policy import OBJECTS, LearnedPolicy, action_codes, check_hold_on, hold_codes
from learning.qlearning import escape_values, greedy
from learning.quantiser import VISIBLE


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
        # Compile (or load from numba's cache) the state pipeline's kernels now, not in the
        # loop's first decision: from a cold cache that decision took ~2 s, from a warm one
        # ~17 ms, against a 33 ms period.
        self._coder.codes(action_codes([0]), np.zeros((1, 20)))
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
        self._age = dict.fromkeys(OBJECTS, 0)
        self._seen_ns: dict[str, int | None] = dict.fromkeys(OBJECTS)
        self._last: tuple | None = None

    @property
    def action(self) -> int:
        """The action currently in effect."""
        return self._action

    def act(self, features: np.ndarray, stamp_ns: int, previous_action: int | None = None) -> int:
        """One control period: the action (0..6, :data:`spec.kinematics.ACTIONS`) to apply.

        Args:
            features: ``(20,)`` perception's feature vector (ball, goal, robot blocks).
            stamp_ns: capture time of the features.
            previous_action: the action in effect until now, the estimators' input (default:
                this controller's own last action; a replay passes the recorded one).
        """
        f = np.asarray(features, dtype=float).reshape(-1)
        if f.shape != (20,):
            raise ValueError(f"features must have 20 values, got {f.shape}")
        if self._last_ns is not None and stamp_ns < self._last_ns:
            raise ValueError(f"stamp_ns went backwards ({stamp_ns} < {self._last_ns}); call "
                             "reset() at the start of a new stream")
        self._last_ns = int(stamp_ns)
        if previous_action is not None:
            self._action = int(previous_action)
        previous = self._action
        q = self.policy.q
        b, g, k = self._coder.codes(action_codes([self._action]), f[None, :])
        shoot = q.shoot_state(b, g)
        comb = int(q.comb_state(shoot, k)[0])
        key = comb if self._hold_on is None else int(hold_codes(q, b, g, k, self._hold_on)[0])
        for obj in OBJECTS:
            seen = int(self._coder._lost[obj][0]) == VISIBLE
            self._age[obj] = 0 if seen else self._age[obj] + 1
            if seen:
                self._seen_ns[obj] = int(stamp_ns)
        self._hold += 1
        module = "hold"
        if key != self._held or self._hold >= self.policy.hold_cap or self._held < 0:
            values = q.action_values(shoot, k)
            if self.escape and key == self._held:
                values = escape_values(values, [self._action], [True])
            if self.epsilon and self._rng.random() < self.epsilon:
                self._action = int(self._rng.integers(0, values.shape[-1]))
                module = "random"
            else:
                self._action = int(greedy(values, self._rng)[0])
                module = "combined" if q.relearn[comb] else "shoot+avoid"
            self._held, self._hold = key, 0
        self._last = (int(b[0]), int(g[0]), int(k[0]), int(shoot[0]), comb, key, module,
                      previous, int(stamp_ns))
        return self._action

    def explain(self) -> dict:
        """What the last :meth:`act` knew and did (for the log; copies, safe to keep).

        Returns:
            ``{"module": "shoot+avoid" | "combined" | "random" | "hold", "decided": bool,
            "previous_action": int, "q_values": (7,), "q_shoot": (7,), "q_avoid": (7,),
            "states": {obj: {"x": (n,), "lost": 0 | 1 | 2, "age_steps": int, "age_s":
            float | None}}, "codes": {"ball", "goal", "keeper", "shoot", "combined",
            "hold_key"}}``; ``{}`` before the first call. ``q_values`` are the values of the
            decision's state (``Q_comb`` where the combined module re-learns, else
            ``Q_shoot + Q_avoid``); ``age`` counts control periods (and seconds) since the
            object was last seen (0 = seen in these features).
        """
        if self._last is None:
            return {}
        b, g, k, shoot, comb, key, module, previous, stamp = self._last
        q = self.policy.q
        values = q.action_values(np.array([shoot]), np.array([k]))[0]
        states = {}
        for obj in OBJECTS:
            seen = self._seen_ns[obj]
            states[obj] = {"x": self._coder.est[obj].state[0].copy(),
                           "lost": int(self._coder._lost[obj][0]),
                           "age_steps": self._age[obj],
                           "age_s": None if seen is None else (stamp - seen) / 1e9}
        return {"module": module, "decided": module != "hold", "previous_action": previous,
                "q_values": values, "q_shoot": q.q_shoot[shoot].copy(),
                "q_avoid": q.q_avoid[k].copy(), "states": states,
                "codes": {"ball": b, "goal": g, "keeper": k, "shoot": shoot, "combined": comb,
                          "hold_key": key}}
