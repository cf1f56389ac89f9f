"""Canonical variate analysis (Larimore) for the local predictive model, with order selection.

Model (innovation form, in *scaled* units, see :class:`Scaling`)::

    x(t+1) = A x(t) + B u(t) + K e(t)
    y(t)   = C x(t) + D u(t) + e(t),        cov e = noise_cov

Time convention used by the whole project: sample ``t`` pairs the observation ``y(t)`` with the
input ``u(t)`` = the action that was in effect *while* ``y(t)`` was captured, i.e. the action
chosen after ``y(t-1)`` (``u_prev``). Use :func:`align_actions` to shift a per-step action log
``a[t]`` (chosen after seeing ``y[t]``) into that convention. With it the state
``x(t+1) = J p(t+1)`` is computable right after ``y(t)`` arrives, before the next action is
chosen (see :mod:`learning.estimator`).

Method, one pass over the data (memory linear in N, everything else is ``l(m+q)``-sized):

1. Scale every channel to zero mean, unit variance (constant channels: warning, scale 1).
2. Per trial (windows never cross trial boundaries), for ``t = l .. T-l`` the past
   ``p(t) = [u(t-1..t-l), y(t-1..t-l)]`` (newest first, u block then y block), the future
   inputs ``uf = [u(t..t+l-1)]`` and future outputs ``f = [y(t..t+l-1)]``; the second moments
   of the stacked window are accumulated chunk by chunk.
3. The future inputs' effect is projected out of past and future (Schur complements).
4. Cholesky whitening ``Σpp|u = Lp Lpᵀ``, ``Σff|u = Lf Lfᵀ``; SVD ``Lf⁻¹ Σfp|u Lp⁻ᵀ = U S Vᵀ``;
   ``S`` are the canonical correlations (decreasing) and the state is
   ``x(t) = J p(t)``, ``J = V[:, :n]ᵀ Lp⁻¹`` (the seed's eq. (2)), ordered by correlation.
5. ``[x(t+1); y(t)] = [A B; C D] [x(t); u(t)] + residual`` by least squares from the same
   moments; ``K = Σwe Σee⁻¹`` from the residual regression (``kalman="regression"``), or from
   the DARE on the residual covariances (``kalman="dare"``, also the fallback when the
   regression gain leaves ``A - K C`` unstable).

Order selection (all criteria are computed and stored; ``criterion`` picks one):

* ``"aicc"``: Larimore's small-sample corrected AIC,
  ``AICc(k) = N ln det Σe(k) + 2 f_k M_k``, ``M_k = k(2q + m) + m q + q(q+1)/2`` free
  parameters (A, B, C, K in a canonical basis, D, and the innovation covariance), and
  ``f_k = N / (N - (M_k / q + (q+1)/2))``; ``Σe(k)`` is the one-step innovation covariance of
  the order-k model and N the number of regression samples.
* ``"aic"``: the same with ``f_k = 1``.
* ``"svc"``: Bauer's singular value criterion ``SVC(k) = s_{k+1}² + 2 k q ln(N) / N``.
* ``"knee"``: the largest ratio ``s_k / max(s_{k+1}, s_floor)`` when it is at least
  ``knee_ratio`` (default 2.5), ``s_floor = sqrt(l (m+q) / N)`` being the size of canonical
  correlations that pure noise produces.
* ``"aicc_knee"`` (**default**): ``min(AICc order, knee order)``. On finite-order linear data
  the knee is absent or above the true order, so this is AICc; on long task recordings
  (nonlinear, 10^5+ samples) AIC keeps adding states that each buy a sliver of likelihood
  while the correlations show a clear knee (0.97, 0.91, 0.89, 0.80, then 0.08), and the knee
  caps it there. Measured on 60,000 FastSim samples (keeper at full speed, random held
  actions): AICc 13 / 7 / 40 for keeper / ball / goal; correlations keeper 0.99 0.93 0.91
  0.80 0.76 | 0.29, ball 0.93 0.86 0.84 0.73 | 0.18, goal smooth (no knee): the default gives
  5 / 4 / 40. On synthetic systems a ratio of 2.5 also caps AICc's occasional over-pick (see
  benchmarks/bench_cva.py).

The lag ``l`` (past = future length), when not given, is the AIC-best ARX order
``y(t) ~ [u(t), u(t-1..t-p), y(t-1..t-p)]``, ``p = 1..max_lag``, with
``AIC(p) = N ln det Σe(p) + 2 q (p (m+q) + m)``, and at least 2.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from learning.cva_predict import innovation_cov

FORMAT_VERSION = 1
CRITERIA = ("aicc_knee", "aicc", "aic", "svc", "knee")
_CHUNK_ROWS = 4096


class CvaWarning(UserWarning):
    """Data problems that CVA works around (constant/duplicated channels, short trials)."""


@dataclass(frozen=True)
class Scaling:
    """Per-channel affine scaling: ``u_s = (u - u_mean) / u_std``, same for ``y``."""

    u_mean: np.ndarray
    u_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray

    def scale_u(self, u: np.ndarray) -> np.ndarray:
        return (np.asarray(u, dtype=float) - self.u_mean) / self.u_std

    def scale_y(self, y: np.ndarray) -> np.ndarray:
        return (np.asarray(y, dtype=float) - self.y_mean) / self.y_std

    def unscale_y(self, ys: np.ndarray) -> np.ndarray:
        return np.asarray(ys, dtype=float) * self.y_std + self.y_mean


@dataclass
class CvaModel:
    """An identified model. Matrices act on *scaled* signals (see :class:`Scaling`).

    Attributes:
        A (n, n), B (n, m), C (q, n), D (q, m), K (n, q): innovation-form matrices.
        noise_cov (q, q): innovation covariance (scaled units).
        past_to_state (n, l(m+q)): ``J`` with ``x(t) = J p(t)``, p as in the module docstring.
        scaling: the channel scaling. lag: l. order: n.
        canonical_correlations (r,): all canonical correlations, decreasing.
        aic (kmax+1,): the criterion curve used for selection (AICc), index = order.
        info: everything else (other criteria curves, lag AIC curve, N, chosen orders...).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray
    noise_cov: np.ndarray
    past_to_state: np.ndarray
    scaling: Scaling
    lag: int
    order: int
    canonical_correlations: np.ndarray
    aic: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    def save(self, path: str | Path) -> Path:
        """Write the model as one ``.npz`` (arrays + a JSON ``meta`` entry with the version)."""
        path = Path(path)
        arrays = {k: getattr(self, k) for k in ("A", "B", "C", "D", "K", "noise_cov",
                                                 "past_to_state", "canonical_correlations",
                                                 "aic")}
        for k in ("u_mean", "u_std", "y_mean", "y_std"):
            arrays[k] = getattr(self.scaling, k)
        meta = {"format": "soccerbot.cva", "version": FORMAT_VERSION, "lag": self.lag,
                "order": self.order, "info": _jsonable(self.info)}
        with open(path, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> CvaModel:
        """Read a model written by :meth:`save`; a wrong format or version is a ValueError."""
        with np.load(Path(path), allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != "soccerbot.cva" or meta.get("version") != FORMAT_VERSION:
                raise ValueError(f"{path}: not a soccerbot CVA model of format version "
                                 f"{FORMAT_VERSION} (found {meta.get('format')!r} "
                                 f"v{meta.get('version')!r}); re-run `soccerbot identify`")
            a = {k: z[k] for k in z.files if k != "meta"}
        info = meta["info"]
        for k, v in list(info.items()):
            if isinstance(v, list) and v and all(isinstance(e, (int, float)) for e in v):
                info[k] = np.asarray(v, dtype=float)
        scaling = Scaling(a.pop("u_mean"), a.pop("u_std"), a.pop("y_mean"), a.pop("y_std"))
        return cls(scaling=scaling, lag=int(meta["lag"]), order=int(meta["order"]), info=info,
                   **a)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


# ----------------------------------------------------------------------------- validation


def align_actions(actions: np.ndarray, first: np.ndarray | None = None) -> np.ndarray:
    """Shift a per-step action log into the model's input convention.

    Args:
        actions: (T, m), ``actions[t]`` chosen after observing ``y[t]``.
        first: (m,) the input in effect before the first action (default zeros = stop).

    Returns:
        (T, m) ``u`` with ``u[0] = first``, ``u[t] = actions[t-1]``.
    """
    a = np.asarray(actions, dtype=float)
    u = np.empty_like(a)
    u[0] = 0.0 if first is None else first
    u[1:] = a[:-1]
    return u


def _as_trials(inputs, outputs) -> tuple[list[np.ndarray], list[np.ndarray]]:
    if isinstance(inputs, np.ndarray) and inputs.ndim == 2:
        inputs = [inputs]
    if isinstance(outputs, np.ndarray) and outputs.ndim == 2:
        outputs = [outputs]
    inputs, outputs = list(inputs), list(outputs)
    if len(inputs) != len(outputs):
        raise ValueError(f"got {len(inputs)} input trials but {len(outputs)} output trials; "
                         "pass one (T_i, m) input and one (T_i, q) output array per trial")
    if not inputs:
        raise ValueError("no trials given")
    us, ys = [], []
    for i, (u, y) in enumerate(zip(inputs, outputs)):
        u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
        if u.ndim != 2 or y.ndim != 2:
            raise ValueError(f"trial {i}: inputs must be (T, m) and outputs (T, q), got shapes "
                             f"{u.shape} and {y.shape}")
        if u.shape[0] != y.shape[0]:
            raise ValueError(f"trial {i}: {u.shape[0]} input samples but {y.shape[0]} output "
                             "samples; inputs and outputs must have the same length")
        if us and (u.shape[1] != us[0].shape[1] or y.shape[1] != ys[0].shape[1]):
            raise ValueError(f"trial {i}: shapes {u.shape}/{y.shape} do not match trial 0's "
                             f"{us[0].shape}/{ys[0].shape} channel counts")
        for name, a in (("inputs", u), ("outputs", y)):
            if not np.all(np.isfinite(a)):
                bad = np.argwhere(~np.isfinite(a))[0]
                raise ValueError(f"trial {i}: {name} contain NaN/inf (first at sample "
                                 f"{bad[0]}, channel {bad[1]}); drop or interpolate those "
                                 "samples, or split the trial there")
        us.append(u)
        ys.append(y)
    if us[0].shape[1] == 0 or ys[0].shape[1] == 0:
        raise ValueError("need at least one input and one output channel")
    return us, ys


def fit_scaling(us: list[np.ndarray], ys: list[np.ndarray]) -> Scaling:
    """Mean and standard deviation of every channel over all trials; constant ones warned."""
    u_all = np.concatenate(us)
    y_all = np.concatenate(ys)
    stats = []
    for name, a in (("input", u_all), ("output", y_all)):
        mean, std = a.mean(0), a.std(0)
        const = std <= 1e-12 * (1.0 + np.abs(mean))
        if const.any():
            warnings.warn(f"{name} channel(s) {np.flatnonzero(const).tolist()} are constant: "
                          "they carry no information; kept with scale 1 and the covariances "
                          "regularised", CvaWarning, stacklevel=3)
            std = np.where(const, 1.0, std)
        stats += [mean, std]
    return Scaling(*stats)


# ------------------------------------------------------------------------------- moments


def _window_moments(data: list[np.ndarray], width: int) -> tuple[np.ndarray, int]:
    """Sum of ``w wᵀ`` over every window of ``width`` consecutive samples inside each trial.

    The window vector is the (width, d) block flattened oldest sample first. Returns the
    (width*d, width*d) sum and the window count.
    """
    d = data[0].shape[1]
    g = np.zeros((width * d, width * d))
    count = 0
    for x in data:
        rows = x.shape[0] - width + 1
        if rows <= 0:
            continue
        view = np.lib.stride_tricks.sliding_window_view(x, (width, d))[:, 0]  # (rows, w, d)
        for s in range(0, rows, _CHUNK_ROWS):
            blk = view[s:s + _CHUNK_ROWS].reshape(-1, width * d)
            g += blk.T @ blk
        count += rows
    return g, count


def _index(width: int, m: int, q: int, offsets, block: str) -> np.ndarray:
    """Indices into a flattened window (oldest first) of u or y at window offsets."""
    d = m + q
    base = 0 if block == "u" else m
    size = m if block == "u" else q
    return np.concatenate([o * d + base + np.arange(size) for o in offsets]).astype(int)


def _reg_inv(s: np.ndarray, name: str, ridge: float) -> np.ndarray:
    """Symmetric matrix regularised for Cholesky; warns when it is rank deficient."""
    s = 0.5 * (s + s.T)
    dim = s.shape[0]
    scale = max(np.trace(s) / max(dim, 1), 1e-300)
    ev = np.linalg.eigvalsh(s)
    if ev[0] < 1e-9 * ev[-1]:
        warnings.warn(f"{name} covariance is rank deficient (smallest/largest eigenvalue "
                      f"{ev[0] / ev[-1]:.1e}): constant or duplicated channels, or too little "
                      f"excitation; regularised with a ridge of {1e-8 * scale:.1e}", CvaWarning,
                      stacklevel=4)
        return s + (1e-8 + ridge) * scale * np.eye(dim)
    return s + ridge * scale * np.eye(dim)


def _lstsq_cov(sxx: np.ndarray, sxy: np.ndarray) -> np.ndarray:
    """Θ with Θ x ≈ y from moments: ``Θ = Syx Sxx⁻¹``, regularised solve."""
    reg = 1e-12 * max(np.trace(sxx) / max(len(sxx), 1), 1e-300)
    return sla.solve(sxx + reg * np.eye(len(sxx)), sxy, assume_a="pos").T


# ---------------------------------------------------------------------------- lag by ARX


def select_lag(us, ys, max_lag: int = 15) -> tuple[int, np.ndarray]:
    """AIC-best ARX order (see module docstring) on scaled trials. Returns (lag, AIC curve)."""
    m, q = us[0].shape[1], ys[0].shape[1]
    longest = max(u.shape[0] for u in us)
    max_lag = int(min(max_lag, max(1, (longest - 1) // 4)))
    data = [np.hstack([u, y]) for u, y in zip(us, ys)]
    g, n = _window_moments(data, max_lag + 1)
    if n <= 0:
        raise ValueError("trials too short to choose a lag; give lag= or longer trials")
    g /= n
    w = max_lag + 1
    now = w - 1
    yi = _index(w, m, q, [now], "y")
    aic = np.full(max_lag + 1, np.inf)
    for p in range(1, max_lag + 1):
        past = [now - j for j in range(1, p + 1)]
        xi = np.concatenate([_index(w, m, q, [now], "u"), _index(w, m, q, past, "u"),
                             _index(w, m, q, past, "y")])
        theta = _lstsq_cov(g[np.ix_(xi, xi)], g[np.ix_(xi, yi)])
        se = g[np.ix_(yi, yi)] - theta @ g[np.ix_(xi, yi)]
        sign, logdet = np.linalg.slogdet(0.5 * (se + se.T))
        if sign <= 0:
            continue
        aic[p] = n * logdet + 2 * q * (p * (m + q) + m)
    return max(2, int(np.argmin(aic))), aic


# -------------------------------------------------------------------------------- CVA core


@dataclass
class CvaMoments:
    """Scaled-data second moments for one lag; reusable to refit other orders cheaply."""

    scaling: Scaling
    lag: int
    m: int
    q: int
    n_samples: int
    gram: np.ndarray  # (2l(m+q), 2l(m+q)) mean of w wᵀ, window = samples t-l .. t+l-1
    lag_aic: np.ndarray | None = None
    trials: list[np.ndarray] | None = None  # scaled (T_i, m+q) [u, y], for the AIC filter


def compute_moments(inputs, outputs, lag: int | None = None, max_lag: int = 15) -> CvaMoments:
    """Validate, scale, choose the lag if needed and accumulate the CVA window moments."""
    us, ys = _as_trials(inputs, outputs)
    scaling = fit_scaling(us, ys)
    us = [scaling.scale_u(u) for u in us]
    ys = [scaling.scale_y(y) for y in ys]
    lag_aic = None
    if lag is None:
        lag, lag_aic = select_lag(us, ys, max_lag)
    lag = int(lag)
    if lag < 1:
        raise ValueError(f"lag must be >= 1, got {lag}")
    keep = [i for i, u in enumerate(us) if u.shape[0] >= 2 * lag]
    if len(keep) < len(us):
        warnings.warn(f"{len(us) - len(keep)} trial(s) shorter than 2*lag = {2 * lag} samples "
                      "were skipped", CvaWarning, stacklevel=2)
    m, q = us[0].shape[1], ys[0].shape[1]
    data = [np.hstack([us[i], ys[i]]) for i in keep]
    g, n = _window_moments(data, 2 * lag)
    need = 2 * lag * (m + q) + 1
    if n < need:
        raise ValueError(f"only {n} usable windows of 2*lag = {2 * lag} samples inside the "
                         f"trials, need at least {need} for lag {lag} with {m} inputs and {q} "
                         f"outputs: record {need - n} more samples in trials of at least "
                         f"{2 * lag} (or use a smaller lag)")
    return CvaMoments(scaling, lag, m, q, n, g / n, lag_aic, data)


def _past_index(lag, m, q, t):
    """Indices of p(t) = [u(t-1..t-l), y(t-1..t-l)] in a 2l window with t at offset ``t``."""
    offs = [t - j for j in range(1, lag + 1)]
    return np.concatenate([_index(2 * lag, m, q, offs, "u"), _index(2 * lag, m, q, offs, "y")])


def fit(mom: CvaMoments, order: int | None = None, criterion: str = "aicc_knee",
        max_order: int | None = None, kalman: str = "regression", ridge: float = 1e-10,
        knee_ratio: float = 2.5) -> CvaModel:
    """CVA from accumulated moments. See module docstring for the method and criteria."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if kalman not in ("regression", "dare"):
        raise ValueError(f"kalman must be 'regression' or 'dare', got {kalman!r}")
    l, m, q, n_s, g = mom.lag, mom.m, mom.q, mom.n_samples, mom.gram
    w = 2 * l
    t0 = l  # window offset of time t
    pi = _past_index(l, m, q, t0)
    fi = _index(w, m, q, range(t0, t0 + l), "y")
    ui = _index(w, m, q, range(t0, t0 + l), "u")
    suu = _reg_inv(g[np.ix_(ui, ui)], "future-input", ridge)
    def cond(a, b):  # noqa: E306  (Schur complement: a, b given the future inputs)
        return g[np.ix_(a, b)] - g[np.ix_(a, ui)] @ sla.solve(suu, g[np.ix_(ui, b)],
                                                               assume_a="pos")
    spp = _reg_inv(cond(pi, pi), "past", ridge)
    sff = _reg_inv(cond(fi, fi), "future-output", ridge)
    sfp = cond(fi, pi)
    lp = sla.cholesky(spp, lower=True)
    lf = sla.cholesky(sff, lower=True)
    h = sla.solve_triangular(lf, sfp, lower=True)
    h = sla.solve_triangular(lp, h.T, lower=True).T  # Lf⁻¹ Σfp Lp⁻ᵀ
    _, s, vt = np.linalg.svd(h, full_matrices=False)
    s = np.clip(s, 0.0, 1.0)
    kmax = min(len(s), l * q, 40 if max_order is None else int(max_order))
    if order is not None and not 1 <= int(order) <= len(s):
        raise ValueError(f"order must be in 1..{len(s)} for lag {l}, got {order}")
    kfit = kmax if order is None else max(kmax, int(order))
    jfull = sla.solve_triangular(lp, vt[:kfit].T, lower=True, trans="T").T  # Vᵀ Lp⁻¹

    # Moments of z = [x(t); u(t); y(t); x(t+1)] with x = J p.
    pn = _past_index(l, m, q, t0 + 1)
    u_now = _index(w, m, q, [t0], "u")
    y_now = _index(w, m, q, [t0], "y")
    idx = np.concatenate([pi, u_now, y_now, pn])
    dp = len(pi)
    tmat = np.zeros((2 * kfit + m + q, len(idx)))
    tmat[:kfit, :dp] = jfull
    tmat[kfit:kfit + m + q, dp:dp + m + q] = np.eye(m + q)
    tmat[kfit + m + q:, dp + m + q:] = jfull
    sz = tmat @ g[np.ix_(idx, idx)] @ tmat.T

    # With the order given, the (costlier) Kalman-filter AIC curve is skipped: info then
    # holds the regression-residual curve only.
    curves = _order_curves(sz, s, kfit, kmax, m, q, n_s, l, knee_ratio,
                           mom.trials if order is None else None, kalman)
    chosen = {name: int(c) for name, c in curves.pop("orders").items()}
    n = int(order) if order is not None else chosen[criterion]
    model = _state_space(sz, kfit, n, m, q, kalman)
    info = {"n_samples": n_s, "criterion": criterion if order is None else "given",
            "orders": chosen, "kalman_source": model.pop("kalman_source"), **curves}
    if mom.lag_aic is not None:
        info["lag_aic"] = mom.lag_aic
    return CvaModel(past_to_state=jfull[:n].copy(), scaling=mom.scaling, lag=l, order=n,
                    canonical_correlations=s, aic=curves["aicc"], info=info, **model)


def _blocks(sz, kfit, n, m, q):
    """Index sets of x_n(t), u(t), y(t), x_n(t+1) inside z's moments."""
    x = np.arange(n)
    u = kfit + np.arange(m)
    y = kfit + m + np.arange(q)
    xn = kfit + m + q + np.arange(n)
    return x, u, y, xn


def _aic_pair(logdet: float, n_e: int, k: int, m: int, q: int) -> tuple[float, float]:
    """(AIC, AICc) of order k, Larimore's parameter count and small-sample factor."""
    mk = k * (2 * q + m) + m * q + q * (q + 1) / 2
    denom = n_e - (mk / q + (q + 1) / 2)
    f = n_e / denom if denom > 0 else np.inf
    return n_e * logdet + 2 * mk, n_e * logdet + 2 * f * mk


def _logdet(se: np.ndarray) -> float:
    sign, val = np.linalg.slogdet(0.5 * (se + se.T))
    return val if sign > 0 and np.isfinite(val) else np.inf


def _order_curves(sz, s, kfit, kmax, m, q, n_s, l, knee_ratio, trials=None,
                  kalman="regression", margin: int = 3) -> dict:
    """Every criterion's curve over orders 0..kmax and each criterion's choice.

    AIC/AICc use the innovation covariance of each order's *Kalman filter* run over the
    training trials (:func:`innovation_cov`). The covariance of the direct regression of y(t)
    on x_k(t) (curve ``aicc_regression``) is biased low above the true order (each extra
    canonical direction is the one most correlated with the in-sample future), which made AIC
    over-select by 1-4 states on synthetic data. Since that bias only lowers the regression
    curve, the filter curve is evaluated for orders up to the regression AICc order plus
    ``margin`` (the rest stays inf), which bounds the cost.
    """
    reg = np.full(kmax + 1, np.inf)
    for k in range(kmax + 1):
        x, u, y, _ = _blocks(sz, kfit, k, m, q)
        xi = np.concatenate([x, u])
        theta = _lstsq_cov(sz[np.ix_(xi, xi)], sz[np.ix_(xi, y)])
        reg[k] = _aic_pair(_logdet(sz[np.ix_(y, y)] - theta @ sz[np.ix_(xi, y)]), n_s, k, m,
                           q)[1]
    if trials is None:
        aic = np.full(kmax + 1, np.inf)
        aicc = reg.copy()
    else:
        k_eval = min(kmax, int(np.argmin(reg[1:])) + 1 + margin)
        aic = np.full(kmax + 1, np.inf)
        aicc = np.full(kmax + 1, np.inf)
        for k in range(1, k_eval + 1):
            se, n_e = innovation_cov(_state_space(sz, kfit, k, m, q, kalman), trials, m, l)
            aic[k], aicc[k] = _aic_pair(_logdet(se), n_e, k, m, q)
    ks = np.arange(kmax + 1)
    s_next = np.append(s, 0.0)[ks]  # s_{k+1} (0-based s[k])
    svc = s_next**2 + 2 * ks * q * np.log(n_s) / n_s
    floor = math.sqrt(l * (m + q) / n_s)
    ratio = s[:kmax] / np.maximum(np.append(s, 0.0)[1:kmax + 1], floor)
    knee = int(np.argmax(ratio)) + 1 if ratio.size and ratio.max() >= knee_ratio else kmax
    a_k = int(np.argmin(aic[1:])) + 1
    ac_k = int(np.argmin(aicc[1:])) + 1
    orders = {"aic": a_k, "aicc": ac_k, "aicc_regression": int(np.argmin(reg[1:])) + 1,
              "svc": int(np.argmin(svc[1:])) + 1, "knee": knee, "aicc_knee": min(ac_k, knee)}
    return {"aicc": aicc, "aic_plain": aic, "aicc_regression": reg, "svc": svc,
            "knee_ratios": ratio, "orders": orders}


def _state_space(sz, kfit, n, m, q, kalman) -> dict:
    x, u, y, xn = _blocks(sz, kfit, n, m, q)
    xi = np.concatenate([x, u])
    yi = np.concatenate([xn, y])
    theta = _lstsq_cov(sz[np.ix_(xi, xi)], sz[np.ix_(xi, yi)])
    res = sz[np.ix_(yi, yi)] - theta @ sz[np.ix_(xi, yi)]
    res = 0.5 * (res + res.T)
    a, b = theta[:n, :n], theta[:n, n:]
    c, d = theta[n:, :n], theta[n:, n:]
    sww, swe, see = res[:n, :n], res[:n, n:], res[n:, n:]
    see = see + 1e-12 * np.trace(see) / q * np.eye(q)
    k = sla.solve(see, swe.T, assume_a="pos").T
    src, cov = "regression", see
    if kalman == "dare" or np.max(np.abs(np.linalg.eigvals(a - k @ c)), initial=0) >= 1.0:
        try:
            p = sla.solve_discrete_are(a.T, c.T, sww + 1e-12 * np.eye(n), see, s=swe)
            cov = c @ p @ c.T + see
            k = sla.solve(cov, (a @ p @ c.T + swe).T, assume_a="pos").T
            src = "dare"
        except (np.linalg.LinAlgError, ValueError) as err:
            warnings.warn(f"DARE failed ({err}); keeping the regression Kalman gain",
                          CvaWarning, stacklevel=3)
    return {"A": a, "B": b, "C": c, "D": d, "K": k, "noise_cov": cov, "kalman_source": src}


def identify(inputs, outputs, lag: int | None = None, order: int | None = None,
             criterion: str = "aicc_knee", max_order: int | None = None, max_lag: int = 15,
             kalman: str = "regression", knee_ratio: float = 2.5) -> CvaModel:
    """Identify a state-space model by CVA from several independent trials.

    Args:
        inputs: list of (T_i, m) arrays (or one array), the project's input convention (module
            docstring, :func:`align_actions`).
        outputs: list of (T_i, q) arrays, same lengths as ``inputs``.
        lag: past/future length l; ``None`` = AIC on ARX fits up to ``max_lag``.
        order: state dimension; ``None`` = chosen by ``criterion`` up to ``max_order``
            (default ``min(l q, 40)``).
        criterion: one of :data:`CRITERIA` (default ``"aicc_knee"``).
        kalman: ``"regression"`` (K from residuals) or ``"dare"``.
        knee_ratio: smallest ``s_k / s_{k+1}`` that counts as a knee (module docstring).

    Returns:
        The :class:`CvaModel`; ``model.info`` holds every criterion's curve and choice.

    Raises:
        ValueError: NaN/inf, mismatched lengths or channel counts, too few samples for the lag.
    """
    return fit(compute_moments(inputs, outputs, lag, max_lag), order=order,
               criterion=criterion, max_order=max_order, kalman=kalman, knee_ratio=knee_ratio)

__all__ = ["CRITERIA", "CvaModel", "CvaMoments", "CvaWarning", "Scaling", "align_actions",
           "compute_moments", "fit", "fit_scaling", "identify", "select_lag"]
