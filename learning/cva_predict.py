"""Prediction with an identified CVA model: Kalman predictor states, k-step predictions,
NRMSE, and the innovation covariance used by AIC (see :mod:`learning.cva`).

This module imports nothing of :mod:`learning.cva` (which uses :func:`innovation_cov` while
it fits): a model is anything with the :class:`StateSpaceModel` attributes, such as
:class:`learning.cva.CvaModel`.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np


class StateSpaceModel(Protocol):
    """What prediction needs of a model: the innovation-form matrices ``A, B, C, D, K`` of the
    scaled system, its order and output count, and the scaling of inputs and outputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray
    order: int
    n_outputs: int
    scaling: Any


def innovation_cov(mats: dict, trials: list[np.ndarray], m: int, burn_in: int,
                   chunk: int = 1 << 16) -> tuple[np.ndarray, int]:
    """Innovation covariance of the steady-state Kalman predictor over scaled trials.

    The predictor ``x(t+1) = F x + G [u; y]``, ``F = A - K C``, ``G = [B - K D, K]``, is run
    per trial from x = 0. To keep the Python loop short, every trial is cut into segments of
    ``L ~ sqrt(N)`` samples: all segments are run at once from a zero state (a loop of L
    batched steps), then the segments' true start states are chained within each trial (a
    loop over segments) and their free responses ``C F^j x_start`` added. Exact, O(N n (n+q))
    flops, memory O(chunk (n + m + q)).

    Args:
        mats: dict with A, B, C, D, K (scaled units).
        trials: list of (T_i, m+q) scaled ``[u, y]`` arrays.
        burn_in: innovations of the first ``burn_in`` samples of each trial are skipped.

    Returns:
        ``(Σe (q, q), number of innovations used)``.
    """
    a, b, c, d, kg = (mats[x] for x in "ABCDK")
    n, q = a.shape[0], c.shape[0]
    f = a - kg @ c
    drive = np.hstack([b - kg @ d, kg]).T  # (m+q, n)
    acc = np.zeros((q, q))
    count = 0
    total = sum(t.shape[0] for t in trials)
    seg = int(min(max(t.shape[0] for t in trials), max(32, math.isqrt(total))))
    cf = np.empty((seg, q, n))  # C F^j
    cf[0] = c
    for j in range(1, seg):
        cf[j] = cf[j - 1] @ f
    f_seg = np.linalg.matrix_power(f, seg)
    i = 0
    while i < len(trials):
        group = [trials[i]]
        size = -(-trials[i].shape[0] // seg) * seg
        i += 1
        while i < len(trials) and size + trials[i].shape[0] <= chunk:
            group.append(trials[i])
            size += -(-trials[i].shape[0] // seg) * seg
            i += 1
        nseg = [-(-t.shape[0] // seg) for t in group]
        smax = max(nseg)
        blk = np.zeros((len(group), smax, seg, m + q))
        valid = np.zeros((len(group), smax * seg), dtype=bool)
        for j, t in enumerate(group):
            blk[j].reshape(-1, m + q)[:t.shape[0]] = t
            valid[j, burn_in:t.shape[0]] = True
        g = blk @ drive  # (G, S, L, n)
        x = np.zeros((len(group), smax, n))
        yh = np.empty((len(group), smax, seg, q))
        for j in range(seg):  # zero-state responses of all segments
            yh[:, :, j] = x @ c.T
            x = x @ f.T + g[:, :, j]
        xs = np.zeros((len(group), smax, n))  # true start state of each segment
        for s_ in range(1, smax):
            xs[:, s_] = xs[:, s_ - 1] @ f_seg.T + x[:, s_ - 1]
        yh += np.einsum("jqn,gsn->gsjq", cf, xs)
        e = (blk[..., m:] - blk[..., :m] @ d.T - yh).reshape(len(group), -1, q)[valid]
        if not np.all(np.isfinite(e)):
            return np.full((q, q), np.nan), 0
        acc += e.T @ e
        count += e.shape[0]
    if count == 0:
        return np.full((q, q), np.nan), 0
    return acc / count, count


def kalman_states(model: StateSpaceModel, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """One-step predicted states ``x(t|t-1)`` for t = 0..T (scaled model, x(0) = 0).

    Args:
        u, y: raw (T, m), (T, q) arrays of one trial.

    Returns:
        (T+1, n) states.
    """
    us, ys = model.scaling.scale_u(u), model.scaling.scale_y(y)
    a_k = model.A - model.K @ model.C
    b_k = model.B - model.K @ model.D
    drive = us @ b_k.T + ys @ model.K.T
    x = np.zeros((len(us) + 1, model.order))
    for t in range(len(us)):
        x[t + 1] = a_k @ x[t] + drive[t]
    return x


def predict_k_step(model: StateSpaceModel, u: np.ndarray, y: np.ndarray, k: int) -> np.ndarray:
    """k-step-ahead predictions ``ŷ(t | y(..t-k), u(..t))`` of one trial, raw units.

    Returns:
        (T, q) array; the first ``k-1`` rows are NaN (no prediction possible).
    """
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    us = model.scaling.scale_u(u)
    x = kalman_states(model, u, y)[:-1]  # x(t|t-1), t = 0..T-1
    for j in range(k - 1):  # x(t+j+1 | t-1) from x(t+j | t-1)
        x = x[:-1] @ model.A.T + us[j:len(us) - 1] @ model.B.T
    out = np.full((len(us), model.n_outputs), np.nan)
    out[k - 1:] = model.scaling.unscale_y(x @ model.C.T + us[k - 1:] @ model.D.T)
    return out


def nrmse(y_true: np.ndarray, y_pred: np.ndarray, burn_in: int = 0,
          scale: np.ndarray | None = None) -> float:
    """Root of the mean over channels of ``MSE_j / var_j`` (NaN rows and burn-in skipped).

    ``var_j`` is the variance of ``y_true``'s channel, or ``scale**2`` when given (use the
    model's ``scaling.y_std`` on held-out data where a channel may be constant, e.g. an
    object never seen).
    """
    yt, yp = np.asarray(y_true)[burn_in:], np.asarray(y_pred)[burn_in:]
    ok = np.all(np.isfinite(yp), axis=1)
    yt, yp = yt[ok], yp[ok]
    var = yt.var(0) if scale is None else np.asarray(scale, dtype=float) ** 2
    return float(np.sqrt(np.mean(((yt - yp) ** 2).mean(0) / np.maximum(var, 1e-300))))
