"""Numba kernels of the batched trial loop's bookkeeping (:func:`learning.train.run_trials`),
beside :mod:`learning.kernels`.

Why: with 1,024 trials in flight a training step restarted a few trials with a dozen numpy
scatters. The same assignments as the code they replace (``tests/learning/
test_seeded_runs.py``: a seeded run's tables, bins and evaluations are unchanged bit for
bit).
"""

from __future__ import annotations

from spec.numba_jit import jit


@jit
def restart_rows(rows, started, serial, trial_speed, speed, trial_diff, difficulty, u_prev, act,
                 has_prev, collided, hold, mask):
    """The trial loop's bookkeeping of the trials ``rows`` started anew (serials from
    ``started`` on, their keeper speed and start difficulty, no action or decision yet);
    ``mask`` ``(B,)`` becomes the bool mask of ``rows``."""
    for b in range(mask.shape[0]):
        mask[b] = False
    for j in range(rows.shape[0]):
        b = rows[j]
        mask[b] = True
        serial[b] = started + j
        trial_speed[b], trial_diff[b] = speed, difficulty
        u_prev[b, 0] = u_prev[b, 1] = 0.0
        act[b] = 0
        has_prev[b] = collided[b] = False
        hold[b] = 0
