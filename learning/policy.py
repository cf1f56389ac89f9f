"""A learned policy and the state pipeline it was learned on; save and load.

State pipeline (the same in training and on the robot, batched over ``B`` trials):
``features (B, 20)`` -> per-object CVA state estimators (ball from the ball block, goal from
the goal block, keeper from the robot block; input = the learner's previous action codes
``(v, phi)``) -> lost flags from the features' visibility (``area > 0``) -> quantiser ->
codes. While an object is out of view its estimator is fed its own predicted output (zero
innovation: the state coasts on the model) instead of the all-zero feature vector, and its
code is the lost-left / lost-right code.

State used: the first ``keeper_dim`` keeper components (``1..n_keeper``), all ball and goal
components of the model.

A :class:`LearnedPolicy` bundles the model, the quantiser, the modular Q tables and the
settings the tables were learned with. Its file (``.npz``) embeds the model, so a policy is
self-contained; loading it together with a separately given model file checks that the model
is the one the policy was learned with (fingerprint over the model's matrices) and refuses
otherwise.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from learning import kernels
from learning.modular import ModularQ
from learning.quantiser import LostTracker, Quantiser, leading_code, n_codes
from spec.features import FEATURE_SLICES, OBJECTS
from spec.kinematics import ACTION_PHI, ACTION_V

FORMAT = "soccerbot.policy"
VERSION = 1


class PolicyError(ValueError):
    """A policy or model file that cannot be used (missing, wrong format, mismatched)."""


def action_codes(actions) -> np.ndarray:
    """``(B, 2)`` codes ``(v, phi)`` of action indices (the CVA models' inputs)."""
    a = np.asarray(actions, np.int64)
    return np.stack([ACTION_V[a], ACTION_PHI[a]], axis=-1)


def model_fingerprint(models: dict) -> str:
    """sha256 over every object's model matrices and scaling (hex, 16 chars)."""
    h = hashlib.sha256()
    for obj in sorted(models):
        m = models[obj]
        h.update(obj.encode())
        for arr in (m.A, m.B, m.C, m.D, m.K, m.scaling.u_mean, m.scaling.u_std,
                    m.scaling.y_mean, m.scaling.y_std):
            h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


_ALL = np.zeros(0, dtype=bool)  #: :func:`learning.kernels.object_step`'s "every stream"


class StateCoder:
    """features -> codes for ``batch`` trials (see the module docstring).

    Each step is one numba call per object (:func:`learning.kernels.object_step`: prediction
    for lost rows, ring write, state, lost flag, code), the same arithmetic as
    :class:`learning.estimator.BatchStateEstimator` + :class:`learning.quantiser.LostTracker`
    + :meth:`learning.quantiser.Quantiser.code` (``tests/learning/test_kernels.py``).

    Args:
        models: ``{"ball": CvaModel, "goal": CvaModel, "keeper": CvaModel}``.
        quantiser: thresholds fitted on the models' states over the identification data.
        keeper_dim: keeper components used, ``1..models["keeper"].order``.
    """

    def __init__(self, models: dict, quantiser: Quantiser, keeper_dim: int, batch: int) -> None:
        check_dim(keeper_dim, models["keeper"].order)
        self.models, self.quantiser = models, quantiser
        self.keeper_dim = int(keeper_dim)
        self.batch = int(batch)
        from learning.estimator import BatchStateEstimator

        self.est = {obj: BatchStateEstimator(models[obj], batch) for obj in OBJECTS}
        self.lost = {obj: LostTracker(batch) for obj in OBJECTS}
        self._f0 = {obj: FEATURE_SLICES[obj].start for obj in OBJECTS}
        self._th = {obj: np.ascontiguousarray(quantiser._th(obj), dtype=float)
                    for obj in OBJECTS}
        self._code = {obj: np.zeros(self.batch, np.int64) for obj in OBJECTS}
        self._lost = {obj: np.zeros(self.batch, np.int64) for obj in OBJECTS}

    def reset(self, mask=None) -> None:
        for obj in OBJECTS:
            self.est[obj].reset(mask=mask)
            self.lost[obj].reset(mask)

    def _step(self, u_prev_codes, features, only=None) -> None:
        """One step of every object's pipeline (:func:`learning.kernels.object_step`):
        states in ``self.est[obj].state``, codes in ``self._code``, flags in ``self._lost``
        (with ``only``, of those streams; the others' are left stale)."""
        f = np.ascontiguousarray(features, dtype=float)
        if f.shape != (self.batch, 20):
            raise ValueError(f"features must be shape ({self.batch}, 20), got {f.shape}")
        u = np.asarray(u_prev_codes, dtype=float)
        if u.shape != (self.batch, 2):
            u = np.broadcast_to(u, (self.batch, 2))
        u = np.ascontiguousarray(u)
        for obj in OBJECTS:
            est, th = self.est[obj], self._th[obj]
            kdim = self.keeper_dim if obj == "keeper" else est.n
            if kdim > th.shape[0]:
                raise ValueError(f"{obj}: {kdim} components given, the quantiser has "
                                 f"{th.shape[0]}")
            i = est._i
            kernels.object_step(est._buf, i, est.l, est._wt, est._c, est._cy, est._dy,
                                est._yoff, est._acc, est._x, u, f, self._f0[obj],
                                self.lost[obj].last_right, th, kdim, self._code[obj],
                                self._lost[obj], _ALL if only is None else only)
            est._i = i + 1 if i + 1 < est.l else 0

    def states(self, u_prev_codes, features) -> tuple[dict, dict]:
        """Continuous states ``{obj: (B, n_obj)}`` and lost flags ``{obj: (B,)}``."""
        self._step(u_prev_codes, features)
        return ({obj: self.est[obj].state.copy() for obj in OBJECTS},
                {obj: self._lost[obj].copy() for obj in OBJECTS})

    def codes(self, u_prev_codes, features, only=None) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
        """``(ball_code, goal_code, keeper_code)``, each ``(B,)`` int64.

        ``only``: ``(B,)`` bool, the streams whose codes are wanted (a trial loop's running
        trials); the others' codes and estimator states are then left stale, so those
        streams must be reset before they are used again. Measured: an evaluation's last
        trials run with most of the batch finished, and coding those streams was a sixth of
        its time.
        """
        self._step(u_prev_codes, features, only)
        return tuple(self._code[obj].copy() for obj in OBJECTS)


def check_dim(k: int, n: int) -> int:
    """``k`` as an int if ``1 <= k <= n``, else a clear :class:`ValueError`."""
    if int(k) != k or not 1 <= int(k) <= n:
        raise ValueError(f"keeper state dimension must be an integer in 1..{n} (the model's "
                         f"keeper order), got {k}")
    return int(k)


def check_hold_on(hold_on, q: ModularQ) -> dict[str, int] | None:
    """Validate the ``hold_on`` departure: ``{object: leading components}`` (objects left out
    keep all their components), or None (the paper's: any change of the discrete state).

    Returns:
        ``{obj: keep}`` for all three objects, ``keep`` capped at the object's dimension
        (the keeper's grows), or None.
    """
    if hold_on is None:
        return None
    if not isinstance(hold_on, dict):
        raise ValueError(f"hold_on must be a mapping object -> components, got {hold_on!r}")
    bad = sorted(set(hold_on) - set(OBJECTS))
    if bad:
        raise ValueError(f"hold_on: unknown object(s) {bad}; use {list(OBJECTS)}")
    dims = {"ball": q.ball_dim, "goal": q.goal_dim, "keeper": q.keeper_dim}
    out = {}
    for obj in OBJECTS:
        keep = hold_on.get(obj, dims[obj])
        if isinstance(keep, bool) or not isinstance(keep, int) or keep < 0:
            raise ValueError(f"hold_on[{obj!r}] must be an int >= 0, got {keep!r}")
        out[obj] = min(keep, dims[obj])
    return out


def parse_hold_on(text: str | None) -> dict[str, int] | None:
    """``"ball=1,goal=2"`` (a command line's ``--hold-on``) -> ``{"ball": 1, "goal": 2}``;
    None or ``""`` -> None. The objects and counts are checked against a policy later
    (:func:`check_hold_on`)."""
    if not text:
        return None
    out = {}
    for part in text.split(","):
        obj, sep, val = part.partition("=")
        obj = obj.strip()
        if not sep or not val.strip().isdigit():
            raise ValueError(f"--hold-on: expected OBJECT=COUNT items like 'ball=1,goal=2', "
                             f"got {part!r}")
        if obj not in OBJECTS:
            raise ValueError(f"--hold-on: unknown object {obj!r}; use {list(OBJECTS)}")
        out[obj] = int(val)
    return out


def hold_codes(q: ModularQ, ball_code, goal_code, keeper_code, hold_on: dict) -> np.ndarray:
    """The state whose change ends a held action under the ``hold_on`` departure: the
    combined code of each object's first ``hold_on[obj]`` components (lost codes kept).

    Why (``experiments/learner/NOTEBOOK.md`` section 10.6): on the quantised CVA state a change of
    any component ends a hold, and the ball's later components change every few periods
    while the robot pushes; that many decisions make one-step targets mostly noise.
    ``hold_on`` is checked once by the caller (:func:`check_hold_on`), not per step here;
    each count is capped at the object's current dimension (the keeper's grows).
    """
    keep = _hold_keep(q, hold_on)
    lb = leading_code(ball_code, q.ball_dim, keep["ball"])
    lg = leading_code(goal_code, q.goal_dim, keep["goal"])
    lk = leading_code(keeper_code, q.keeper_dim, keep["keeper"])
    return (lb * n_codes(keep["goal"]) + lg) * n_codes(keep["keeper"]) + lk


def _hold_keep(q: ModularQ, hold_on: dict) -> dict[str, int]:
    dims = {"ball": q.ball_dim, "goal": q.goal_dim, "keeper": q.keeper_dim}
    return {obj: min(int(hold_on.get(obj, dim)), dim) for obj, dim in dims.items()}


def hold_params(q: ModularQ, hold_on: dict | None) -> np.ndarray:
    """:func:`hold_codes` as the parameters of :func:`learning.kernels.decision_rows`
    (``(11,)`` int64: per object ``3**dim``, ``3**keep``, ``3**(dim - keep)``, then the goal's
    and the keeper's ``n_codes(keep)``), or ``(0,)`` without ``hold_on``. Made again when the
    keeper's axis grows."""
    if hold_on is None:
        return np.zeros(0, np.int64)
    keep = _hold_keep(q, hold_on)
    dims = (q.ball_dim, q.goal_dim, q.keeper_dim)
    out = []
    for obj, k in zip(OBJECTS, dims):
        out += [3**k, 3 ** keep[obj], 3 ** (k - keep[obj])]
    return np.array(out + [n_codes(keep["goal"]), n_codes(keep["keeper"])], np.int64)


@dataclass
class LearnedPolicy:
    """Model + quantiser + modular Q tables + how they were learned.

    Attributes:
        models: per-object CVA models.
        quantiser: thresholds per object.
        q: the modular Q tables (its ``keeper_dim`` is the policy's keeper dimension).
        hold_cap: longest an action is held while the discrete state does not change (steps).
        meta: free-form JSON-able settings (mode, seed, speed reached, ...); ``hold_on``
            (see :func:`hold_codes`), ``escape`` and ``pocket`` say how it acts.
    """

    models: dict
    quantiser: Quantiser
    q: ModularQ
    hold_cap: int = 20
    meta: dict = field(default_factory=dict)

    @property
    def keeper_dim(self) -> int:
        return self.q.keeper_dim

    def fingerprint(self) -> str:
        return model_fingerprint(self.models)

    def coder(self, batch: int) -> StateCoder:
        return StateCoder(self.models, self.quantiser, self.keeper_dim, batch)

    def save(self, path) -> Path:
        path = Path(path)
        arrays = {**self.quantiser.to_arrays(), **self.q.to_arrays()}
        with tempfile.TemporaryDirectory() as tmp:
            for obj, m in self.models.items():
                mp = Path(tmp) / f"{obj}.npz"
                m.save(mp)
                arrays[f"model/{obj}"] = np.frombuffer(mp.read_bytes(), dtype=np.uint8)
        meta = {"format": FORMAT, "version": VERSION, "fingerprint": self.fingerprint(),
                "hold_cap": self.hold_cap, "meta": self.meta}
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path, models: dict | None = None) -> LearnedPolicy:
        """Read a policy; with ``models`` given, check they are the policy's own.

        Raises:
            PolicyError: missing file, not a policy, or ``models`` do not match.
        """
        from learning.cva import CvaModel

        path = Path(path)
        if not path.is_file():
            raise PolicyError(f"policy file {path} does not exist; train one with "
                              f"`soccerbot train --out RUN` (it writes RUN/policy.npz)")
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                arrays = {k: z[k] for k in z.files if k != "meta"}
        except (OSError, ValueError, KeyError) as err:
            raise PolicyError(f"{path} is not a soccerbot policy file ({err})") from err
        if meta.get("format") != FORMAT or meta.get("version") != VERSION:
            raise PolicyError(f"{path}: not a {FORMAT} v{VERSION} file (found "
                              f"{meta.get('format')!r} v{meta.get('version')!r})")
        own = {}
        with tempfile.TemporaryDirectory() as tmp:
            for obj in OBJECTS:
                mp = Path(tmp) / f"{obj}.npz"
                mp.write_bytes(arrays.pop(f"model/{obj}").tobytes())
                own[obj] = CvaModel.load(mp)
        if models is not None:
            given = model_fingerprint(models)
            if given != meta["fingerprint"]:
                raise PolicyError(
                    f"the model given (fingerprint {given}) is not the one policy {path} was "
                    f"learned with ({meta['fingerprint']}); use that model or retrain")
        q = ModularQ.from_arrays(arrays)
        if q.keeper_dim > own["keeper"].order:
            raise PolicyError(f"{path}: keeper dimension {q.keeper_dim} exceeds the model's "
                              f"keeper order {own['keeper'].order}")
        return cls(own, Quantiser.from_arrays(arrays), q, int(meta["hold_cap"]),
                   meta.get("meta", {}))


def load_models(path) -> dict:
    """Per-object models from a model file (a ``learning.local_model`` file or a folder of
    ``ball.npz``, ``goal.npz``, ``keeper.npz`` CVA models)."""
    from learning.cva import CvaModel

    path = Path(path)
    if path.is_dir():
        missing = [o for o in OBJECTS if not (path / f"{o}.npz").is_file()]
        if missing:
            raise PolicyError(f"model folder {path} lacks {missing}; run `soccerbot identify`")
        return {o: CvaModel.load(path / f"{o}.npz") for o in OBJECTS}
    if not path.exists():
        raise PolicyError(f"model file {path} does not exist; run `soccerbot identify` first")
    raise PolicyError(f"{path}: expected a folder with ball.npz, goal.npz, keeper.npz")

