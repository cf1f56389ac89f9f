"""Modular Q-learning (the seed's reference [8]: Uchibe, Asada, Hosoda, IROS 1996).

Two modules learn on their own state spaces from their own rewards, off-policy, from the same
experience:

* **shooting**: state = (ball code, goal code), reward = the goal reward (+1);
* **avoiding**: state = keeper code (its first ``k`` components), reward = the collision
  penalty (-0.3 on entering contact).

Coordination, as [8] describes it (CVA-NOTES): the combined state space (ball x goal x
keeper) is split with the modules' learned action values into

* a "no more learning" region, where the shooting module's greedy action is acceptable to the
  avoiding module (``Q_avoid(s_a, a_shoot) >= max_a Q_avoid(s_a, a) - margin``); there the
  robot takes ``argmax_a Q_shoot + Q_avoid`` (the two agree, so this is the shooting action
  up to ``margin``);
* a "re-learning" region, where the avoiding module objects: there a combined table
  ``Q_comb`` over the full state learns from the sum of the rewards, and its entries are
  initialised, the first time a state is found in conflict, to ``Q_shoot + Q_avoid`` - the
  values the first region implies, so both regions are consistent.

Its target bootstraps from the value of the region the next state lies in. How closely this
follows [8]: the modules, the split by the modules' Q-values and the re-learning with
consistent initial values are as described there; [8] learns the modules first and then
coordinates, here the modules keep learning all along (the keeper speed changes under the
curriculum, so what "conflict" means changes too) and the conflict test runs at every
decision. [8]'s detection of hidden states by fitting a model to the action values with an
information criterion is not implemented.

State index layouts (all int64): shooting ``ball * n_goal + goal``; combined
``shoot * n_keeper + keeper``. The keeper axis is the innermost, so adding a keeper component
(:meth:`ModularQ.grow_keeper`) only refines it.
"""

from __future__ import annotations

import numpy as np

from learning.qlearning import ALPHA, GAMMA, batched_update, q_target
from learning.quantiser import grow_code_map, n_codes
from spec.kinematics import NUM_ACTIONS

CONFLICT_MARGIN = 0.01


class ModularQ:
    """The shooting, avoiding and combined tables and the coordination between them.

    Args:
        ball_dim, goal_dim, keeper_dim: components per object in the state (codes per object
            are ``3**dim + 2``, see :mod:`learning.quantiser`).
        margin: how much worse, in the avoiding module's values, the shooting action may be
            before the state is a conflict.
        plain: the non-modular baseline: one table ``Q_comb`` over the full state (ball x
            goal x keeper) learned from the sum of the rewards, i.e. every state is in the
            re-learning region from the start and stays there (the module tables still learn
            but are never acted on).
    """

    def __init__(self, ball_dim: int, goal_dim: int, keeper_dim: int,
                 n_actions: int = NUM_ACTIONS, margin: float = CONFLICT_MARGIN,
                 plain: bool = False) -> None:
        self.ball_dim, self.goal_dim, self.keeper_dim = int(ball_dim), int(goal_dim), int(
            keeper_dim)
        self.n_actions = int(n_actions)
        self.margin = float(margin)
        self.n_ball, self.n_goal = n_codes(ball_dim), n_codes(goal_dim)
        self.n_keeper = n_codes(keeper_dim)
        self.q_shoot = np.zeros((self.n_ball * self.n_goal, self.n_actions))
        self.q_avoid = np.zeros((self.n_keeper, self.n_actions))
        self.q_comb = np.zeros((self.n_ball * self.n_goal * self.n_keeper, self.n_actions))
        self.relearn = np.zeros(self.q_comb.shape[0], dtype=bool)
        self.plain = bool(plain)
        if self.plain:  # every state in the "re-learning" region: plain Q on the full state
            self.relearn[:] = True

    # --- indices ---------------------------------------------------------------------------
    def shoot_state(self, ball_code, goal_code) -> np.ndarray:
        return np.asarray(ball_code, np.int64) * self.n_goal + np.asarray(goal_code, np.int64)

    def comb_state(self, shoot_s, keeper_code) -> np.ndarray:
        return np.asarray(shoot_s, np.int64) * self.n_keeper + np.asarray(keeper_code, np.int64)

    # --- coordination ----------------------------------------------------------------------
    def conflict(self, shoot_s, keeper_s) -> np.ndarray:
        """Whether the avoiding module objects to the shooting module's greedy action."""
        qs, qa = self.q_shoot[shoot_s], self.q_avoid[keeper_s]
        a_shoot = np.argmax(qs, axis=-1)
        mine = np.take_along_axis(qa, a_shoot[..., None], -1)[..., 0]
        return mine < qa.max(axis=-1) - self.margin

    def mark_conflicts(self, shoot_s, keeper_s) -> np.ndarray:
        """Move newly conflicting combined states into the re-learning region (initialising
        their ``Q_comb`` rows to ``Q_shoot + Q_avoid``); returns the combined states."""
        comb = self.comb_state(shoot_s, keeper_s)
        if self.plain:
            return comb
        new = self.conflict(shoot_s, keeper_s) & ~self.relearn[comb]
        if new.any():
            c = comb[new]
            self.q_comb[c] = self.q_shoot[shoot_s[new]] + self.q_avoid[keeper_s[new]]
            self.relearn[c] = True
        return comb

    def action_values(self, shoot_s, keeper_s) -> np.ndarray:
        """``(B, A)`` values the robot acts on: ``Q_comb`` in the re-learning region,
        ``Q_shoot + Q_avoid`` elsewhere."""
        shoot_s, keeper_s = np.asarray(shoot_s, np.int64), np.asarray(keeper_s, np.int64)
        comb = self.comb_state(shoot_s, keeper_s)
        composite = self.q_shoot[shoot_s] + self.q_avoid[keeper_s]
        return np.where(self.relearn[comb][:, None], self.q_comb[comb], composite)

    # --- learning --------------------------------------------------------------------------
    def update(self, shoot_s, keeper_s, action, r_goal, r_collision, next_shoot_s,
               next_keeper_s, terminal, alpha: float = ALPHA, gamma: float = GAMMA,
               consistent: bool = False) -> None:
        """One batched Q step of every module from ``B`` transitions (decision to decision).

        All targets are computed from the tables before any of them changes. Runs as one
        compiled call (:func:`learning.kernels.one_step_update`, equal bit for bit to
        :meth:`update_numpy`, which stays as its reference).
        """
        from learning import kernels

        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"learning rate alpha must be in [0, 1], got {alpha}")
        names = ("shoot_s", "keeper_s", "action", "next_shoot_s", "next_keeper_s")
        idx = [np.asarray(v, np.int64).reshape(-1) for v in (shoot_s, keeper_s, action,
                                                             next_shoot_s, next_keeper_s)]
        m = idx[0].size
        if m == 0:
            return
        if any(v.size != m for v in idx):
            raise ValueError(f"ModularQ.update: {', '.join(names)} must have one length")

        def column(v, dtype):
            v = np.asarray(v, dtype)
            return v if v.shape == (m,) else np.ascontiguousarray(np.broadcast_to(v, (m,)))

        bad = kernels.one_step_update(
            *idx[:3], column(r_goal, float), column(r_collision, float), *idx[3:],
            column(terminal, bool), self.q_shoot, self.q_avoid, self.q_comb, self.relearn,
            self.n_keeper, float(gamma), self._decay(alpha, m), *self._scratch(),
            bool(consistent))
        if bad:
            hi = (self.q_shoot.shape[0], self.n_keeper, self.n_actions, self.q_shoot.shape[0],
                  self.n_keeper)[bad - 1]
            raise IndexError(f"ModularQ.update: {names[bad - 1]} outside 0..{hi - 1}; "
                             "nothing was updated")

    def update_rows(self, rows, shoot_s, keeper_s, action, r_goal, r_collision, next_shoot_s,
                    next_keeper_s, terminal: bool, alpha: float = ALPHA,
                    gamma: float = GAMMA, consistent: bool = False) -> None:
        """:meth:`update` of the transitions ``rows`` of per-trial arrays (the batched trial
        loop's): the same as ``update(shoot_s[rows], ..., full(len(rows), terminal))``
        without the gathers in numpy. ``rows`` and the state and action arrays int64,
        ``r_goal``, ``r_collision`` float64, all 1-D."""
        from learning import kernels

        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"learning rate alpha must be in [0, 1], got {alpha}")
        if len(rows) == 0 or alpha == 0.0:  # a learning rate of 0 leaves the tables as they are
            return
        bad = kernels.one_step_update_rows(
            rows, shoot_s, keeper_s, action, r_goal, r_collision, next_shoot_s, next_keeper_s,
            bool(terminal), self.q_shoot, self.q_avoid, self.q_comb, self.relearn,
            self.n_keeper, float(gamma), self._decay(alpha, len(rows)), *self._scratch(),
            bool(consistent))
        if bad:
            names = ("shoot_s", "keeper_s", "action", "next_shoot_s", "next_keeper_s")
            hi = (self.q_shoot.shape[0], self.n_keeper, self.n_actions, self.q_shoot.shape[0],
                  self.n_keeper)[bad - 1]
            raise IndexError(f"ModularQ.update_rows: {names[bad - 1]} outside 0..{hi - 1}; "
                             "nothing was updated")

    def _scratch(self) -> tuple[np.ndarray, np.ndarray]:
        """All-zero per-entry sum and count arrays for the update kernel (it leaves them
        zero), as large as the largest table; made again when a table grows."""
        size = max(self.q_shoot.size, self.q_avoid.size, self.q_comb.size)
        s = getattr(self, "_scratch_arrays", None)
        if s is None or s[0].size < size:
            s = (np.zeros(size), np.zeros(size, np.int64))
            self._scratch_arrays = s
        return s

    def _decay(self, alpha: float, m: int) -> np.ndarray:
        """``(1 - alpha)**k`` for ``k = 0..m`` by numpy's power (as :func:`batched_update`),
        cached per alpha and grown as needed."""
        cache = getattr(self, "_decay_cache", None)
        if cache is None or cache[0] != alpha or len(cache[1]) <= m:
            # only as many powers as needed: a falling learning rate changes alpha after
            # every finished trial (each power is the same whatever the array's length)
            cache = (alpha, (1.0 - alpha) ** np.arange(max(m, 64) + 1))
            self._decay_cache = cache
        return cache[1]

    def update_numpy(self, shoot_s, keeper_s, action, r_goal, r_collision, next_shoot_s,
                     next_keeper_s, terminal, alpha: float = ALPHA,
                     gamma: float = GAMMA) -> None:
        """:meth:`update` in numpy (the kernel's reference in the tests)."""
        v_shoot, v_avoid, v_comb = self.next_values(next_shoot_s, next_keeper_s, shoot_s,
                                                    keeper_s)
        self.update_targets(shoot_s, keeper_s, action,
                            q_target(r_goal, v_shoot, terminal, gamma),
                            q_target(r_collision, v_avoid, terminal, gamma),
                            q_target(np.asarray(r_goal, float) + np.asarray(r_collision,
                                                                              float),
                                     v_comb, terminal, gamma), alpha)

    def next_values(self, next_shoot_s, next_keeper_s, shoot_s=None, keeper_s=None):
        """``(V_shoot, V_avoid, V_comb)`` of next states, each ``(B,)``: the modules' greedy
        values and the value the robot acts on (``V_comb`` is computed only where the
        transition's own state ``(shoot_s, keeper_s)`` is in the re-learning region, when
        given; 0 elsewhere, where it is not used)."""
        ns, nk = np.asarray(next_shoot_s, np.int64), np.asarray(next_keeper_s, np.int64)
        v_shoot, v_avoid = self.q_shoot[ns].max(-1), self.q_avoid[nk].max(-1)
        v_comb = np.zeros(len(ns))
        rel = (np.ones(len(ns), bool) if shoot_s is None
               else self.relearn[self.comb_state(shoot_s, keeper_s)])
        if rel.any():
            v_comb[rel] = self.action_values(ns[rel], nk[rel]).max(-1)
        return v_shoot, v_avoid, v_comb

    def update_targets(self, shoot_s, keeper_s, action, t_shoot, t_avoid, t_comb,
                       alpha: float = ALPHA) -> None:
        """Move every module towards given targets (one-step or lambda-returns): the
        shooting table towards ``t_shoot``, the avoiding one towards ``t_avoid``, the
        combined one towards ``t_comb`` where the state is in the re-learning region. A
        learning rate of 0 (a falling rate's end) leaves the tables as they are."""
        if alpha == 0.0:
            return
        shoot_s, keeper_s = np.asarray(shoot_s, np.int64), np.asarray(keeper_s, np.int64)
        a = np.asarray(action, np.int64)
        comb = self.comb_state(shoot_s, keeper_s)
        rel = self.relearn[comb]
        batched_update(self.q_shoot, shoot_s, a, t_shoot, alpha)
        batched_update(self.q_avoid, keeper_s, a, t_avoid, alpha)
        if rel.any():
            batched_update(self.q_comb, comb[rel], a[rel], np.asarray(t_comb)[rel], alpha)

    # --- growth ----------------------------------------------------------------------------
    def grow_keeper(self) -> None:
        """Add one keeper component; every new state starts from the values of the state it
        refines, so the greedy policy is unchanged."""
        old_of_new = grow_code_map(self.keeper_dim)
        self.keeper_dim += 1
        nk_old, self.n_keeper = self.n_keeper, n_codes(self.keeper_dim)
        self.q_avoid = self.q_avoid[old_of_new].copy()
        qc = self.q_comb.reshape(-1, nk_old, self.n_actions)[:, old_of_new, :]
        self.q_comb = qc.reshape(-1, self.n_actions).copy()
        self.relearn = self.relearn.reshape(-1, nk_old)[:, old_of_new].reshape(-1).copy()

    def reset_values(self) -> None:
        """Zero every table (for the "no carried-over values" control of claim C8)."""
        for t in (self.q_shoot, self.q_avoid, self.q_comb):
            t[:] = 0.0
        self.relearn[:] = self.plain

    # --- persistence -----------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"q/shoot": self.q_shoot, "q/avoid": self.q_avoid, "q/comb": self.q_comb,
                "q/relearn": self.relearn,
                "q/dims": np.array([self.ball_dim, self.goal_dim, self.keeper_dim,
                                    self.n_actions]),
                "q/margin": np.array(self.margin), "q/plain": np.array(self.plain)}

    @classmethod
    def from_arrays(cls, arrays) -> ModularQ:
        bd, gd, kd, na = (int(v) for v in arrays["q/dims"])
        plain = bool(arrays["q/plain"]) if "q/plain" in arrays else False
        m = cls(bd, gd, kd, na, float(arrays["q/margin"]), plain)
        for name in ("shoot", "avoid", "comb"):
            t = np.asarray(arrays[f"q/{name}"], float)
            if t.shape != getattr(m, f"q_{name}").shape:
                raise ValueError(f"Q table {name!r} has shape {t.shape}, expected "
                                 f"{getattr(m, f'q_{name}').shape} for dims {bd, gd, kd}")
            setattr(m, f"q_{name}", t.copy())
        m.relearn = np.asarray(arrays["q/relearn"], bool).copy()
        return m
