"""Numba kernels of the batched trial loop's bookkeeping (:func:`learning.train.run_trials`)
and of the estimators' sparse step, beside :mod:`learning.kernels`.

Why: with 1,024 trials in flight a training step restarted a few trials with a dozen numpy
scatters, and an evaluation's last steps ran the estimators of a whole batch of which most
trials had finished. The same arithmetic as the code they replace (``tests/learning/
test_seeded_runs.py``: a seeded run's tables, bins and evaluations are unchanged bit for
bit).
"""

from __future__ import annotations

from learning.quantiser import LOST_LEFT, LOST_RIGHT, VISIBLE
from sim.numba_jit import jit


@jit
def object_rows(buf, i, l, wt, c, cy, dy, yoff, x, u, feats, f0, last_right, th, kdim, base,
                code, lost, only):
    """:func:`learning.kernels.object_step` for the streams ``only``, one at a time: the same
    sample, the same state sums in the same order (as ``learning.kernels._state_one``: each
    output summed over the window, oldest slot first, entry by entry), the same code."""
    m, q = u.shape[1], cy.shape[0]
    nxt = i + 1 if i + 1 < l else 0
    for b in range(buf.shape[2]):
        if not only[b]:
            continue
        for e in range(m):
            buf[i, e, b] = u[b, e]
        seen = feats[b, f0] > 0
        for e in range(q):
            if seen:
                buf[i, m + e, b] = feats[b, f0 + e]
            else:  # the prediction from the state before this step (object_step's)
                s1 = 0.0
                for jj in range(cy.shape[1]):
                    s1 += x[b, jj] * cy[e, jj]
                s2 = 0.0
                for jj in range(m):
                    s2 += u[b, jj] * dy[e, jj]
                buf[i, m + e, b] = (s1 + s2) + yoff[e]
        d = buf.shape[1]
        for j in range(wt.shape[1]):  # the state at the next ring position
            a = 0.0
            for r in range(l):
                t = nxt + r if nxt + r < l else nxt + r - l
                for e in range(d):
                    a += buf[t, e, b] * wt[r * d + e, j]
            x[b, j] = a - c[j]
        if seen:
            last_right[b] = feats[b, f0 + 1] > 0
            lost[b] = VISIBLE
            cd = 0
            for j in range(kdim):
                cd = cd * 3 + (1 if x[b, j] >= th[j, 0] else 0) + (
                    1 if x[b, j] >= th[j, 1] else 0)
            code[b] = cd
        elif last_right[b]:
            lost[b], code[b] = LOST_RIGHT, base + 1
        else:
            lost[b], code[b] = LOST_LEFT, base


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
