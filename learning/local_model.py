"""Per-object local predictive models (the paper's goalkeeper, ball and goal models).

Each object gets its own CVA model (:mod:`learning.cva`) from its own image features plus the
learner's action codes ``u = (v, phi)`` (m = 2):

==========  ===============================  =============
object      features (:mod:`spec.features`)  paper's order
==========  ===============================  =============
``keeper``  5: area, x, y, width, height     4
``ball``    4: area, x, y, radius            4
``goal``    11: area, x, y, 4 corners        2
==========  ===============================  =============

Inputs follow the CVA time convention (``u[t]`` = the action in effect while ``features[t]``
was captured; :func:`learning.cva.align_actions` shifts a log of chosen actions).

Each model's state is ordered by canonical correlation, so the paper's "first k keeper
components" is :meth:`LocalPredictiveModel.state` ``(obj, k)`` on a live stream, or
:meth:`LocalPredictiveModel.projection` ``(obj, k)`` for the matrix itself.

Files: ``MODEL_DIR/local_model.json`` (format name, version, objects, slices, orders, the
criteria's choices) next to one ``MODEL_DIR/<object>.npz`` per object (:meth:`CvaModel.save`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from learning import cva
from learning.estimator import BatchStateEstimator, StateEstimator
from spec.features import FEATURE_DIM, FEATURE_SLICES

FORMAT = "soccerbot.local_model"
FORMAT_VERSION = 1
N_FEATURES = FEATURE_DIM
#: object name -> slice of the 20-feature vector, in the order the models are identified
OBJECT_SLICES: dict[str, slice] = {o: FEATURE_SLICES[o] for o in ("keeper", "ball", "goal")}
OBJECTS = tuple(OBJECT_SLICES)
PAPER_ORDERS = {"keeper": 4, "ball": 4, "goal": 2}


@dataclass
class LocalPredictiveModel:
    """The three per-object CVA models and one live estimator per object.

    Attributes:
        models: object name -> :class:`learning.cva.CvaModel`.
    """

    models: dict[str, cva.CvaModel]
    _est: dict[str, StateEstimator] = field(default_factory=dict, repr=False)

    def __post_init__(self):
        unknown = set(self.models) - set(OBJECT_SLICES)
        if unknown:
            raise ValueError(f"unknown objects {sorted(unknown)}; expected {OBJECTS}")
        self._est = {o: StateEstimator(m) for o, m in self.models.items()}

    # --------------------------------------------------------------------- identification
    @classmethod
    def identify(cls, inputs, features, objects=OBJECTS, lag: int | None = None,
                 orders: dict[str, int] | None = None, criterion: str = "aicc_knee",
                 max_order: int | None = None, max_lag: int = 15) -> LocalPredictiveModel:
        """Identify every object's model from the same trials.

        Args:
            inputs: list of (T_i, 2) action codes (CVA input convention).
            features: list of (T_i, 20) feature vectors.
            lag: common lag, or None for each object's ARX-AIC lag.
            orders: fixed orders per object (missing objects: chosen by ``criterion``).
        """
        feats = [np.asarray(f, dtype=float) for f in features]
        for i, f in enumerate(feats):
            if f.ndim != 2 or f.shape[1] != N_FEATURES:
                raise ValueError(f"trial {i}: features must be (T, {N_FEATURES}), got {f.shape}")
        orders = orders or {}
        models = {}
        for obj in objects:
            sl = OBJECT_SLICES[obj]
            models[obj] = cva.identify(inputs, [f[:, sl] for f in feats], lag=lag,
                                       order=orders.get(obj), criterion=criterion,
                                       max_order=max_order, max_lag=max_lag)
        return cls(models)

    # ----------------------------------------------------------------------------- access
    def order(self, obj: str) -> int:
        return self._model(obj).order

    def _model(self, obj: str) -> cva.CvaModel:
        if obj not in self.models:
            raise ValueError(f"no model for {obj!r}; have {sorted(self.models)}")
        return self.models[obj]

    def _k(self, obj: str, k: int | None) -> int:
        n = self.order(obj)
        if k is None:
            return n
        if not 0 <= int(k) <= n:
            raise ValueError(f"{obj} model has {n} state components, asked for k={k}")
        return int(k)

    def projection(self, obj: str, k: int | None = None) -> np.ndarray:
        """(k, l(m+q)) rows of ``J`` (scaled past -> first k state components)."""
        return self._model(obj).past_to_state[:self._k(obj, k)]

    @staticmethod
    def features_of(obj: str, features: np.ndarray) -> np.ndarray:
        """The object's slice of (..., 20) feature vectors."""
        return np.asarray(features)[..., OBJECT_SLICES[obj]]

    # --------------------------------------------------------------------- live estimation
    def reset(self, u0=None, features0=None) -> None:
        """Reset every object's estimator (past = ``u0``/``features0``, or rest/means)."""
        for obj, est in self._est.items():
            est.reset(u0, None if features0 is None else self.features_of(obj, features0))

    def update(self, u_prev: np.ndarray, features: np.ndarray) -> None:
        """Push one step: ``u_prev`` (2,), ``features`` (20,) raw."""
        f = np.asarray(features, dtype=float)
        for obj, est in self._est.items():
            est.update(u_prev, f[OBJECT_SLICES[obj]])

    def state(self, obj: str, k: int | None = None) -> np.ndarray:
        """First ``k`` (default all) state components of ``obj`` after the last update (view)."""
        k = self._k(obj, k)
        return self._est[obj].state[:k]

    def predict(self, obj: str, u_next: np.ndarray) -> np.ndarray:
        """``obj``'s features the model expects next under action ``u_next``."""
        self._model(obj)
        return self._est[obj].predict(u_next)

    def batch_estimators(self, batch: int) -> dict[str, BatchStateEstimator]:
        """Fresh batched estimators, one per object (feed each its feature slice)."""
        return {o: BatchStateEstimator(m, batch) for o, m in self.models.items()}

    # ----------------------------------------------------------------------------- files
    def save(self, model_dir: str | Path) -> Path:
        """Write ``local_model.json`` and one ``<object>.npz`` per object into ``model_dir``."""
        d = Path(model_dir)
        d.mkdir(parents=True, exist_ok=True)
        meta = {"format": FORMAT, "version": FORMAT_VERSION, "objects": {}}
        for obj, m in self.models.items():
            m.save(d / f"{obj}.npz")
            sl = OBJECT_SLICES[obj]
            meta["objects"][obj] = {"file": f"{obj}.npz", "features": [sl.start, sl.stop],
                                    "order": m.order, "lag": m.lag,
                                    "orders_by_criterion": m.info.get("orders", {}),
                                    "criterion": m.info.get("criterion"),
                                    "paper_order": PAPER_ORDERS[obj]}
        (d / "local_model.json").write_text(json.dumps(meta, indent=2))
        return d

    @classmethod
    def load(cls, model_dir: str | Path) -> LocalPredictiveModel:
        """Read a model directory written by :meth:`save`."""
        d = Path(model_dir)
        path = d / "local_model.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path} not found: is {d} a model directory written by "
                                    "`soccerbot identify`?")
        meta = json.loads(path.read_text())
        if meta.get("format") != FORMAT or meta.get("version") != FORMAT_VERSION:
            raise ValueError(f"{path}: not a {FORMAT} v{FORMAT_VERSION} file (found "
                             f"{meta.get('format')!r} v{meta.get('version')!r}); re-identify")
        models = {}
        for obj, entry in meta["objects"].items():
            sl = OBJECT_SLICES.get(obj)
            if sl is None or [sl.start, sl.stop] != entry["features"]:
                raise ValueError(f"{path}: object {obj!r} uses features {entry['features']}, "
                                 "which this version does not know")
            models[obj] = cva.CvaModel.load(d / entry["file"])
        return cls(models)
