"""Tabular Q-learning: pure functions on a ``(n_states, n_actions)`` array.

The paper's settings are the defaults: discount ``GAMMA = 0.9``, ``EPSILON = 0.1`` random
actions (semi-uniform undirected exploration), reward ``+1`` for a goal and ``-0.3`` for a
collision (:data:`REWARD_GOAL`, :data:`REWARD_COLLISION`). The learning rate is not given in
the paper; ``ALPHA = 0.05`` (the best of 0.02..0.2 in short runs of the paper's protocol).

Batched updates (many trials update one table in the same step): the targets are computed
from the table as it was before the batch, then every entry ``(s, a)`` hit by ``m`` updates
with targets ``t_1..t_m`` becomes::

    Q <- (1 - alpha)**m * Q + (1 - (1 - alpha)**m) * mean(t_1..t_m)

which is exactly what ``m`` sequential updates ``Q <- (1 - alpha) Q + alpha t_i`` give when
the targets are equal, and otherwise the same with the targets' order averaged out (each
target weighted equally instead of the last one most). So a batch never overshoots (the
weight on the targets is below 1 however many trials hit the entry), and a batch of size 1 is
the textbook update.
"""

from __future__ import annotations

import numpy as np

GAMMA = 0.9
EPSILON = 0.1
ALPHA = 0.05
REWARD_GOAL = 1.0
REWARD_COLLISION = -0.3


def batched_update(q: np.ndarray, s, a, target, alpha: float = ALPHA) -> None:
    """Move ``q[s, a]`` towards ``target`` in place, batch semantics as in the module doc.

    Args:
        q: ``(S, A)`` float table, updated in place.
        s, a: ``(B,)`` int state and action indices.
        target: ``(B,)`` float targets (computed before the call).
        alpha: learning rate in (0, 1].
    """
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"learning rate alpha must be in (0, 1], got {alpha}")
    s, a = np.asarray(s, np.int64), np.asarray(a, np.int64)
    if s.size == 0:
        return
    if q.dtype == np.float64 and q.ndim == 2 and q.size * s.size < 2**62:
        from learning import kernels  # the same arithmetic, without np.unique's bookkeeping

        s, a = np.broadcast_arrays(s.reshape(-1), a.reshape(-1))
        if s.min() < 0 or s.max() >= q.shape[0] or a.min() < 0 or a.max() >= q.shape[1]:
            raise IndexError(f"batched_update: state or action index outside the table "
                             f"{q.shape}")
        n = s.size
        keys = np.sort((s * q.shape[1] + a) * n + np.arange(n))
        t = np.array(np.broadcast_to(np.asarray(target, float).reshape(-1), (n,)))
        kernels.batched_update(q, keys, t, (1.0 - alpha) ** np.arange(n + 1))
        return
    batched_update_numpy(q, s, a, target, alpha)


def batched_update_numpy(q: np.ndarray, s, a, target, alpha: float = ALPHA) -> None:
    """:func:`batched_update` in numpy (``np.unique`` + ``np.bincount``), for tables that
    are not 2-D float64 and as the reference the kernel is tested against."""
    s, a = np.asarray(s, np.int64), np.asarray(a, np.int64)
    flat = s * q.shape[1] + a
    uniq, inv, cnt = np.unique(flat, return_inverse=True, return_counts=True)
    mean = np.bincount(inv, weights=np.asarray(target, float), minlength=len(uniq)) / cnt
    decay = (1.0 - alpha) ** cnt
    qf = q.reshape(-1)
    qf[uniq] = decay * qf[uniq] + (1.0 - decay) * mean


def q_target(reward, next_value, terminal, gamma: float = GAMMA) -> np.ndarray:
    """One-step target ``r + gamma * V(s')``, ``r`` alone where the trial ended."""
    reward = np.asarray(reward, float)
    return reward + np.where(np.asarray(terminal, bool), 0.0, gamma * np.asarray(next_value))


def lambda_returns(rewards, next_values, lengths, gamma: float = GAMMA,
                   lam: float = 1.0) -> np.ndarray:
    """Offline lambda-returns of whole trials (padded batch), a named departure from the
    paper's one-step targets.

    ``G_t = r_t + gamma * ((1 - lam) * V(s_{t+1}) + lam * G_{t+1})``, with ``G`` and ``V``
    zero after a trial's last transition (it is terminal). ``lam = 1`` gives Monte-Carlo
    returns, ``lam = 0`` the one-step targets of :func:`q_target`.

    Args:
        rewards: ``(m, L)`` rewards of each transition (zero padding after ``lengths``).
        next_values: ``(m, L)`` ``max_a Q(s_{t+1}, a)`` of each transition's next state (the
            value at ``t = lengths - 1`` is ignored: terminal).
        lengths: ``(m,)`` transitions per trial, ``1..L``.
        gamma, lam: discount and trace parameter, ``0 <= lam <= 1``.

    Returns:
        ``(m, L)`` targets (zero beyond each trial's length).
    """
    if not 0.0 <= lam <= 1.0:
        raise ValueError(f"lambda must be in [0, 1], got {lam}")
    r = np.asarray(rewards, float)
    m, L = r.shape
    t = np.arange(L)
    lengths = np.asarray(lengths, np.int64)
    inside = t[None, :] < lengths[:, None]
    last = t[None, :] == lengths[:, None] - 1
    v = np.where(inside & ~last, np.asarray(next_values, float), 0.0)
    c = np.where(inside, r + gamma * (1.0 - lam) * v, 0.0)
    out = np.zeros((m, L))
    g = np.zeros(m)
    for j in range(L - 1, -1, -1):  # backward recursion, vectorised over trials
        g = c[:, j] + gamma * lam * np.where(inside[:, j] & ~last[:, j], g, 0.0)
        out[:, j] = g
    return np.where(inside, out, 0.0)


def greedy(q_rows: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
    """Greedy action per row of ``(B, A)`` values; ties broken at random when ``rng`` is given
    (an all-zero new table would otherwise always pick action 0)."""
    q_rows = np.asarray(q_rows, float)
    if rng is None:
        return np.argmax(q_rows, axis=-1)
    best = q_rows.max(axis=-1, keepdims=True)
    ties = (q_rows >= best - 1e-12) * rng.random(q_rows.shape)
    return np.argmax(ties, axis=-1)


def epsilon_greedy(q_rows: np.ndarray, rng: np.random.Generator,
                   epsilon: float = EPSILON) -> np.ndarray:
    """Semi-uniform exploration: a uniformly random action with probability ``epsilon``."""
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
    act = greedy(q_rows, rng)
    rand = rng.random(act.shape) < epsilon
    return np.where(rand, rng.integers(0, q_rows.shape[-1], act.shape), act)


def escape_values(values: np.ndarray, held_action, stuck) -> np.ndarray:
    """Action values with the held action ruled out where ``stuck`` (the ``escape``
    departure of :mod:`learning.train`).

    A decision forced by the hold cap while the discrete state has not changed means the held
    action left the state as it was for ``hold_cap`` control periods; re-choosing it (what a
    frozen greedy table does) keeps the robot in that self-loop for the rest of the trial.

    Args:
        values: ``(B, A)`` action values.
        held_action: ``(B,)`` the action held until now.
        stuck: ``(B,)`` bool, True where the state did not change over the hold.

    Returns:
        ``(B, A)`` copy, ``-inf`` at the held action of stuck rows.
    """
    out = np.array(values, float)
    rows = np.flatnonzero(stuck)
    out[rows, np.asarray(held_action, np.int64)[rows]] = -np.inf
    return out
