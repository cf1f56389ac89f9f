"""Synthetic linear systems of known order, for testing and benchmarking CVA.

A random stable innovation-form system ``x(t+1) = A x + B u + K e``, ``y = C x + D u + e``
with inputs in {-1, 0, 1} (held for a random number of steps, like the robot's actions), and
its true one-step Kalman predictor as a :class:`learning.cva.CvaModel` (identity scaling), so
that an identified model's prediction error can be compared with the best achievable.
"""

from __future__ import annotations

import numpy as np

from learning.cva import CvaModel, Scaling


def random_system(n: int, m: int, q: int, rng: np.random.Generator, noise_std: float = 0.1,
                  pole_radius: tuple[float, float] = (0.6, 0.95), d_scale: float = 0.0) -> dict:
    """A random stable system. Poles come in complex pairs (one real pole if n is odd).

    Returns:
        dict with A (n,n), B (n,m), C (q,n), D (q,m), K (n,q), noise_std.
    """
    blocks = []
    k = 0
    while k < n:
        r = rng.uniform(*pole_radius)
        if n - k >= 2:
            th = rng.uniform(0.1, 1.2)
            blocks.append(r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]))
            k += 2
        else:
            blocks.append(np.array([[r]]))
            k += 1
    a_blk = np.zeros((n, n))
    i = 0
    for blk in blocks:
        j = blk.shape[0]
        a_blk[i:i + j, i:i + j] = blk
        i += j
    t, _ = np.linalg.qr(rng.standard_normal((n, n)))
    a = t @ a_blk @ t.T
    b = rng.standard_normal((n, m))
    c = rng.standard_normal((q, n)) / np.sqrt(n)
    d = d_scale * rng.standard_normal((q, m))
    kg = 0.3 * rng.standard_normal((n, q)) / np.sqrt(q)
    # keep the predictor A - K C stable (true innovation form requires it)
    while np.max(np.abs(np.linalg.eigvals(a - kg @ c))) >= 0.98:
        kg *= 0.5
    return {"A": a, "B": b, "C": c, "D": d, "K": kg, "noise_std": noise_std}


def random_inputs(t: int, m: int, rng: np.random.Generator, mean_hold: float = 3.0):
    """(t, m) inputs in {-1, 0, 1}, each held for a geometric number of steps."""
    u = np.empty((t, m))
    cur = rng.integers(-1, 2, size=m)
    for i in range(t):
        change = rng.random(m) < 1.0 / mean_hold
        cur = np.where(change, rng.integers(-1, 2, size=m), cur)
        u[i] = cur
    return u


def simulate(sys: dict, u: np.ndarray, rng: np.random.Generator, burn_in: int = 100):
    """Outputs (T, q) for inputs u (T, m), from a random initial state (burn-in discarded)."""
    a, b, c, d, k = (sys[x] for x in "ABCDK")
    n, q = a.shape[0], c.shape[0]
    t_all = len(u) + burn_in
    u_all = np.vstack([np.zeros((burn_in, u.shape[1])), u])
    e = sys["noise_std"] * rng.standard_normal((t_all, q))
    x = np.zeros(n)
    y = np.empty((t_all, q))
    for i in range(t_all):
        y[i] = c @ x + d @ u_all[i] + e[i]
        x = a @ x + b @ u_all[i] + k @ e[i]
    return y[burn_in:]


def make_trials(sys: dict, n_trials: int, length: int, rng: np.random.Generator):
    """Independent trials: lists of (length, m) inputs and (length, q) outputs."""
    m = sys["B"].shape[1]
    us = [random_inputs(length, m, rng) for _ in range(n_trials)]
    ys = [simulate(sys, u, rng) for u in us]
    return us, ys


def true_predictor(sys: dict) -> CvaModel:
    """The true system's Kalman predictor as a CvaModel (identity scaling, innovation form)."""
    a, b, c, d, k = (sys[x] for x in "ABCDK")
    n, m, q = a.shape[0], b.shape[1], c.shape[0]
    sc = Scaling(np.zeros(m), np.ones(m), np.zeros(q), np.ones(q))
    return CvaModel(A=a, B=b, C=c, D=d, K=k, noise_cov=sys["noise_std"] ** 2 * np.eye(q),
                    past_to_state=np.zeros((n, 0)), scaling=sc, lag=0, order=n,
                    canonical_correlations=np.zeros(0), aic=np.zeros(0))
