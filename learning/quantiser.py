"""The quantiser: continuous state components -> 3 partitions each -> one discrete code.

Pure functions and a small frozen container, no I/O beyond ``to_arrays``/``from_arrays``
(the policy file stores the thresholds next to the model they were fitted with).

Decisions:
    * 3 partitions per component (the paper's setting; it does not say where they split).
      Two rules, both fitted on the identification data (:data:`RULES`):
      ``"tercile"`` (the default) splits at the 1/3 and 2/3 quantiles, so each bin held a
      third of that data; ``"kmeans"`` splits midway between the centres of a 1-D 3-means
      clustering of the component (Lloyd's iterations started at the 1/6, 1/2 and 5/6
      quantiles, deterministic). Why the second: terciles of exploration data put the ball
      on the bumper (a cluster of rare, large nearness values) in one bin with the ball
      still to be reached; 3-means gives that cluster its own bin. Measured in
      ``experiments/learner/NOTEBOOK.md`` section 10.
      Component ``j`` falls in bin 0 if ``x_j < lo_j``, 1 if ``lo_j <= x_j < hi_j``, else 2.
    * One object's code, for its first ``k`` components: visible -> ``sum_j bin_j * 3**(k-1-j)``
      (``0 .. 3**k - 1``; the first component is the most significant digit, so adding a
      component ``k+1`` splits every old code ``c`` into the children ``3c, 3c+1, 3c+2``);
      out of view -> ``3**k`` (lost left) or ``3**k + 1`` (lost right), whatever the estimate.
      Objects out of view get their own states instead of sharing the "far left" bin, so
      that the learner can tell "lost" from "far to the left".
    * Lost side: where the object was last seen (its image centroid x, feature 1 of its
      block: negative = left). An object never seen in a trial counts as lost left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_PARTITIONS = 3
RULES = ("tercile", "kmeans")  #: threshold rules of :func:`fit_thresholds`
_KMEANS_ITERATIONS = 100
VISIBLE, LOST_LEFT, LOST_RIGHT = 0, 1, 2


def fit_thresholds(samples: np.ndarray, rule: str = "tercile") -> np.ndarray:
    """Thresholds of each component by ``rule`` (see the module docstring).

    Args:
        samples: identification-data states, shape ``(T, n)`` (T >= 3, finite).
        rule: ``"tercile"`` or ``"kmeans"``.

    Returns:
        ``(n, 2)`` array of ``(lo, hi)`` per component, ``lo <= hi``.
    """
    if rule not in RULES:
        raise ValueError(f"unknown threshold rule {rule!r}; use one of {RULES}")
    x = np.asarray(samples, dtype=float)
    if x.ndim != 2 or x.shape[0] < N_PARTITIONS:
        raise ValueError(f"need samples of shape (T >= 3, n), got {x.shape}")
    x = x[np.all(np.isfinite(x), axis=1)]
    if x.shape[0] < N_PARTITIONS:
        raise ValueError("fewer than 3 finite samples to fit the quantiser on")
    if rule == "kmeans":
        return np.array([_kmeans_thresholds(x[:, j]) for j in range(x.shape[1])]).reshape(-1, 2)
    return np.quantile(x, [1 / 3, 2 / 3], axis=0).T.copy()


def _kmeans_thresholds(x: np.ndarray) -> np.ndarray:
    """``(lo, hi)``: midpoints between the sorted centres of a 1-D 3-means clustering."""
    centres = np.quantile(x, [1 / 6, 1 / 2, 5 / 6])
    for _ in range(_KMEANS_ITERATIONS):
        label = np.abs(x[:, None] - centres[None]).argmin(1)
        new = np.array([x[label == j].mean() if np.any(label == j) else centres[j]
                        for j in range(N_PARTITIONS)])
        new.sort()
        if np.array_equal(new, centres):
            break
        centres = new
    return (centres[:-1] + centres[1:]) / 2


def bins(x: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """Partition index 0..2 of every component: ``x`` ``(..., k)``, thresholds ``(>=k, 2)``."""
    x = np.asarray(x, dtype=float)
    k = x.shape[-1]
    th = np.asarray(thresholds, dtype=float)[:k]
    return (x >= th[:, 0]).astype(np.int64) + (x >= th[:, 1]).astype(np.int64)


def n_codes(k: int) -> int:
    """Number of discrete codes of one object with ``k`` components (plus the 2 lost codes)."""
    return N_PARTITIONS ** int(k) + 2


def object_code(x: np.ndarray, thresholds: np.ndarray, lost: np.ndarray | None = None):
    """Discrete code of one object (see the module docstring).

    Args:
        x: estimated states, ``(B, k)``, ``k >= 0``.
        thresholds: ``(>=k, 2)``.
        lost: ``(B,)`` of VISIBLE / LOST_LEFT / LOST_RIGHT, or None (all visible).

    Returns:
        ``(B,)`` int64 codes in ``0 .. 3**k + 1``.
    """
    x = np.asarray(x, dtype=float)
    k = x.shape[-1]
    weights = N_PARTITIONS ** np.arange(k - 1, -1, -1, dtype=np.int64)
    code = bins(x, thresholds) @ weights if k else np.zeros(x.shape[0], np.int64)
    if lost is not None:
        lost = np.asarray(lost)
        base = N_PARTITIONS**k
        code = np.where(lost == LOST_LEFT, base, np.where(lost == LOST_RIGHT, base + 1, code))
    return code.astype(np.int64)


def leading_code(code: np.ndarray, k: int, keep: int) -> np.ndarray:
    """The code of the first ``keep`` components from a code of ``k`` components.

    The first component is the most significant digit, so this is the parent code of
    :func:`grow_code_map` applied ``k - keep`` times: visible ``c -> c // 3**(k - keep)``,
    lost left / right -> the lost codes ``3**keep`` / ``3**keep + 1``.

    Args:
        code: ``(B,)`` codes in ``0 .. 3**k + 1``.
        k: components of ``code``.
        keep: ``0 <= keep <= k``.
    """
    if not 0 <= keep <= k:
        raise ValueError(f"keep must be in 0..{k}, got {keep}")
    code = np.asarray(code, dtype=np.int64)
    base = N_PARTITIONS**k
    return np.where(code >= base, code - base + N_PARTITIONS**keep,
                    code // N_PARTITIONS ** (k - keep)).astype(np.int64)


def grow_code_map(k: int) -> np.ndarray:
    """For each code with ``k + 1`` components, the code with ``k`` it refines.

    Returns:
        ``(3**(k+1) + 2,)`` int64 index array: ``old = map[new]``.
    """
    new_visible = np.arange(N_PARTITIONS ** (k + 1))
    return np.concatenate([new_visible // N_PARTITIONS,
                           [N_PARTITIONS**k, N_PARTITIONS**k + 1]]).astype(np.int64)


@dataclass(frozen=True)
class Quantiser:
    """Thresholds per object (``"ball"``, ``"goal"``, ``"keeper"``), each ``(n_obj, 2)``."""

    thresholds: dict[str, np.ndarray]

    @classmethod
    def fit(cls, states: dict[str, np.ndarray], rule: str = "tercile") -> Quantiser:
        """Fit on identification-data states ``{obj: (T, n_obj)}`` by ``rule``."""
        return cls({obj: fit_thresholds(x, rule) for obj, x in states.items()})

    def dims(self) -> dict[str, int]:
        return {obj: int(th.shape[0]) for obj, th in self.thresholds.items()}

    def code(self, obj: str, x: np.ndarray, lost=None) -> np.ndarray:
        """Code of ``obj`` from its first ``x.shape[-1]`` components (see :func:`object_code`)."""
        th = self._th(obj)
        if x.shape[-1] > th.shape[0]:
            raise ValueError(f"{obj}: {x.shape[-1]} components given, the quantiser has "
                             f"{th.shape[0]}")
        return object_code(x, th, lost)

    def _th(self, obj: str) -> np.ndarray:
        try:
            return self.thresholds[obj]
        except KeyError:
            raise ValueError(f"the quantiser has no object {obj!r}; it has "
                             f"{sorted(self.thresholds)}") from None

    def to_arrays(self, prefix: str = "quantiser/") -> dict[str, np.ndarray]:
        return {prefix + obj: np.asarray(th) for obj, th in self.thresholds.items()}

    @classmethod
    def from_arrays(cls, arrays, prefix: str = "quantiser/") -> Quantiser:
        th = {k[len(prefix):]: np.asarray(arrays[k], float) for k in arrays
              if k.startswith(prefix)}
        if not th:
            raise ValueError("no quantiser thresholds in the file")
        return cls(th)


class LostTracker:
    """Per-trial "where was it last seen" for one object, batched.

    ``update(visible, centroid_x)`` returns VISIBLE / LOST_LEFT / LOST_RIGHT per trial.
    """

    def __init__(self, batch: int) -> None:
        self.last_right = np.zeros(int(batch), dtype=bool)

    def reset(self, mask=None) -> None:
        if mask is None:
            self.last_right[:] = False
        else:
            self.last_right[np.asarray(mask, bool)] = False

    def update(self, visible: np.ndarray, centroid_x: np.ndarray) -> np.ndarray:
        visible = np.asarray(visible, bool)
        self.last_right = np.where(visible, np.asarray(centroid_x) > 0, self.last_right)
        return np.where(visible, VISIBLE, np.where(self.last_right, LOST_RIGHT, LOST_LEFT))
