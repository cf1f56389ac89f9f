"""Online CVA state estimators: the seed's eq. (2), ``x = J p``, from a ring buffer.

Time convention (see :mod:`learning.cva`): call ``update(u_prev, y)`` with the new observation
``y`` and the action ``u_prev`` that was in effect while it was captured (the one chosen after
the previous observation). The returned state is then the model's ``x(t+1) = J p(t+1)``, built
from the last ``l`` inputs and outputs including the newest, so the next action can be chosen
from it. :meth:`StateEstimator.predict` gives the model's next observation for a candidate
next action, ``y(t+1) = C x(t+1) + D u(t+1)``, so the prediction error can be watched live.

Cost per step: the new sample is written twice into a doubled ring buffer (so the last ``l``
samples are always one contiguous block) and one ``(n, l(m+q))`` matrix-vector product gives
the state; the model's scaling is folded into that matrix and an offset. (The batched
estimator keeps one ring slot per row of all streams instead, see :mod:`learning.kernels`.)
Nothing is allocated per step. The returned array is the estimator's own buffer: it is
overwritten by the next call, so copy it if you keep it.

Before ``l`` samples have arrived the buffer holds the values given to :meth:`reset` (default:
input 0 = "stop", output = the model's mean), i.e. "at rest before the trial began".
"""

from __future__ import annotations

import numpy as np

from learning import kernels
from learning.cva import CvaModel


def _folded(model: CvaModel) -> tuple[np.ndarray, np.ndarray]:
    """``(W, c)`` with ``x = W @ window.ravel() - c``; window (l, m+q) raw samples, oldest
    first, each row ``[u, y]``."""
    l, m, q = model.lag, model.n_inputs, model.n_outputs
    n = model.order
    j = model.past_to_state  # columns: u(t-1..t-l) then y(t-1..t-l), newest first
    w = np.zeros((n, l, m + q))
    sc = model.scaling
    for age in range(l):  # age 0 = newest sample = window row l-1
        row = l - 1 - age
        w[:, row, :m] = j[:, age * m:(age + 1) * m] / sc.u_std
        w[:, row, m:] = j[:, l * m + age * q:l * m + (age + 1) * q] / sc.y_std
    mean = np.concatenate([sc.u_mean, sc.y_mean])
    c = np.einsum("nld,d->n", w, mean)
    return np.ascontiguousarray(w.reshape(n, l * (m + q))), c


class _Base:
    def __init__(self, model: CvaModel):
        if model.past_to_state.shape != (model.order, model.lag * (model.n_inputs
                                                                    + model.n_outputs)):
            raise ValueError("model has no usable past_to_state matrix (shape "
                             f"{model.past_to_state.shape}); identify it with learning.cva")
        self.model = model
        self.n, self.l = model.order, model.lag
        self.m, self.q = model.n_inputs, model.n_outputs
        self._w, self._c = _folded(model)
        sc = model.scaling
        self._cy = sc.y_std[:, None] * model.C
        self._dy = sc.y_std[:, None] * model.D / sc.u_std
        self._yoff = sc.y_mean - self._dy @ sc.u_mean
        self._default = np.concatenate([np.zeros(self.m), sc.y_mean])

    def _fill(self, u0, y0) -> np.ndarray:
        row = self._default.copy()
        if u0 is not None:
            row[:self.m] = self._check(u0, self.m, "u0")
        if y0 is not None:
            row[self.m:] = self._check(y0, self.q, "y0")
        return row

    @staticmethod
    def _check(a, size, name):
        a = np.asarray(a, dtype=float)
        if a.shape[-1] != size:
            raise ValueError(f"{name} must have {size} entries in its last axis, got {a.shape}")
        return a


class StateEstimator(_Base):
    """Finite-memory CVA state for one stream.

    Args:
        model: an identified :class:`learning.cva.CvaModel`.
    """

    def __init__(self, model: CvaModel):
        super().__init__(model)
        self._buf = np.empty((2 * self.l, self.m + self.q))
        self._x = np.empty(self.n)
        self._yhat = np.empty(self.q)
        self.reset()

    def reset(self, u0=None, y0=None) -> np.ndarray:
        """Fill the past with ``u0`` (default 0) and ``y0`` (default the model mean).

        Returns:
            (n,) the state of that past.
        """
        self._buf[:] = self._fill(u0, y0)
        self._i = 0
        return self._state()

    def _state(self) -> np.ndarray:
        win = self._buf[self._i:self._i + self.l].reshape(-1)
        np.dot(self._w, win, out=self._x)
        self._x -= self._c
        return self._x

    def update(self, u_prev: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Push one sample; returns the (n,) state (the estimator's buffer, see module doc).

        Args:
            u_prev: (m,) raw action codes in effect while ``y`` was captured.
            y: (q,) raw observation.
        """
        i, l, m, b = self._i, self.l, self.m, self._buf
        b[i, :m] = u_prev
        b[i, m:] = y
        b[i + l] = b[i]
        self._i = i + 1 if i + 1 < l else 0
        return self._state()

    @property
    def state(self) -> np.ndarray:
        """(n,) the current state (same buffer as returned by :meth:`update`)."""
        return self._x

    def predict(self, u_next: np.ndarray) -> np.ndarray:
        """(q,) raw observation the model expects next if action ``u_next`` is applied."""
        np.dot(self._cy, self._x, out=self._yhat)
        self._yhat += self._dy @ np.asarray(u_next, dtype=float)
        self._yhat += self._yoff
        return self._yhat


class BatchStateEstimator(_Base):
    """The same estimator for ``batch`` independent streams (the fast simulator's trials).

    The per-step work runs in :mod:`learning.kernels` (numba, one call per step instead of a
    dozen numpy calls): the same sums, in index order, so a state may differ from the online
    estimator's BLAS product in the last bit (tests compare them to 1e-10).

    Args:
        model: an identified :class:`learning.cva.CvaModel`.
        batch: number of streams B.
    """

    def __init__(self, model: CvaModel, batch: int):
        super().__init__(model)
        if int(batch) < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        self.batch = int(batch)
        self._buf = np.empty((self.l, self.m + self.q, self.batch))  # kernels' layout
        self._x = np.empty((self.batch, self.n))
        self._acc = np.empty((self.n, self.batch))
        self._wt = np.ascontiguousarray(self._w.T)
        self.reset()

    def reset(self, mask=None, u0=None, y0=None) -> np.ndarray:
        """Reset all streams, or those where ``mask`` (B,) bool is true.

        ``u0`` (m,) or (B, m) and ``y0`` (q,) or (B, q) fill the past (defaults as
        :meth:`StateEstimator.reset`). The ring position is shared by all streams, so a reset
        fills the whole buffer of the selected streams.

        Returns:
            (B, n) states.
        """
        if u0 is None and y0 is None:
            rows = self._default[None, :]
        else:
            rows = np.broadcast_to(self._default, (self.batch, self.m + self.q)).copy()
            if u0 is not None:
                rows[:, :self.m] = self._check(u0, self.m, "u0")
            if y0 is not None:
                rows[:, self.m:] = self._check(y0, self.q, "y0")
        if mask is None:
            sel = np.ones(self.batch, bool)
            self._i = 0
        else:
            sel = np.asarray(mask, dtype=bool)
            if sel.shape != (self.batch,):
                raise ValueError(f"mask must be shape ({self.batch},), got {sel.shape}")
        kernels.estimator_fill(self._buf, rows, sel, self._i, self.l, self._wt, self._c,
                               self._x)
        return self._x

    def _state(self) -> np.ndarray:
        kernels.estimator_state(self._buf, self._i, self.l, self._wt, self._c, self._acc,
                                self._x)
        return self._x

    def _rows(self, a, size: int, name: str) -> np.ndarray:
        """``a`` as a C-contiguous float ``(B, size)`` array (``(size,)`` is broadcast)."""
        a = self._check(a, size, name)
        if a.shape != (self.batch, size):
            a = np.broadcast_to(a, (self.batch, size))
        return np.ascontiguousarray(a)

    def update(self, u_prev: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Push one sample per stream: ``u_prev`` (B, m), ``y`` (B, q) raw; returns (B, n)."""
        kernels.estimator_push(self._buf, self._i, self.l, self._rows(u_prev, self.m, "u_prev"),
                               self._rows(y, self.q, "y"), self._wt, self._c, self._acc,
                               self._x)
        self._i = self._i + 1 if self._i + 1 < self.l else 0
        return self._x

    @property
    def state(self) -> np.ndarray:
        """(B, n) the current states (the estimator's buffer)."""
        return self._x

    def predict(self, u_next: np.ndarray) -> np.ndarray:
        """(B, q) raw next observations expected for actions ``u_next`` (B, m)."""
        out = np.empty((self.batch, self.q))
        kernels.estimator_predict(self._x, self._rows(u_next, self.m, "u_next"), self._cy,
                                  self._dy, self._yoff, out)
        return out
