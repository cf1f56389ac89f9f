"""Numba kernels of the learner's per-step pipeline (training and frozen evaluation).

Why: at batch 1024 one control step of the learner was ~40 numpy calls per object and per
decision (estimator ring buffer, prediction, lost flags, quantiser, conflict test, greedy
choice, history bookkeeping), each a few microseconds of overhead on 1024 rows; the learner
took more time than the simulator. These kernels do the same arithmetic row by row in one
call each, compiled with the project's :func:`sim.numba_jit.jit` (on-disk cache).

Same arithmetic as the numpy code they replace (checked against it in
``tests/learning/test_kernels.py``): the CVA state ``x = W window - c`` and the prediction
``y = C' x + D' u + y_off`` are the same sums (summed in index order, so they can differ
from the BLAS products in the last bit); the quantiser, the lost flags, the coordination
(conflict test, ``Q_shoot + Q_avoid``), the greedy tie-break and the lambda-returns are the
same operations in the same order, so equal bit for bit. The random numbers are drawn by the
callers with the same calls, in the same order and shapes, as the numpy code.
"""

from __future__ import annotations

import numpy as np

from sim.numba_jit import jit

VISIBLE, LOST_LEFT, LOST_RIGHT = 0, 1, 2  # as learning.quantiser


# --- CVA state estimator ------------------------------------------------------------------
def pad_columns(wt: np.ndarray) -> np.ndarray:
    """``wt`` ``(K, n)`` with zero columns appended up to a multiple of 4 (the kernels sum
    four outputs at once; the padding outputs are never written)."""
    k, n = wt.shape
    out = np.zeros((k, -(-n // 4) * 4))
    out[:, :n] = wt
    return out


@jit
def _state_row(flat, b, start, wt, c, x):
    """``x[b] = W @ window - c`` with the window ``flat[b, start:start + K]`` (the ring rows
    ``i .. i+l-1`` of a C-contiguous ``(B, 2l, m+q)`` buffer seen as ``(B, 2l(m+q))``,
    oldest first); ``wt`` is ``W.T`` ``(K, n)`` padded by :func:`pad_columns`.

    Each output is summed over the window in index order, four outputs at a time in
    registers (independent chains of adds; fastmath stays off, so the order is kept).
    """
    n = x.shape[1]
    for j0 in range(0, wt.shape[1], 4):
        a0 = a1 = a2 = a3 = 0.0
        for k in range(wt.shape[0]):
            v = flat[b, start + k]
            a0 += v * wt[k, j0]
            a1 += v * wt[k, j0 + 1]
            a2 += v * wt[k, j0 + 2]
            a3 += v * wt[k, j0 + 3]
        x[b, j0] = a0 - c[j0]
        if j0 + 1 < n:
            x[b, j0 + 1] = a1 - c[j0 + 1]
        if j0 + 2 < n:
            x[b, j0 + 2] = a2 - c[j0 + 2]
        if j0 + 3 < n:
            x[b, j0 + 3] = a3 - c[j0 + 3]


@jit
def _flat(buf):
    return buf.reshape((buf.shape[0], buf.shape[1] * buf.shape[2]))


@jit
def estimator_fill(buf, rows, mask, i, l, wt, c, x):
    """Fill the whole ring of the rows where ``mask`` with ``rows[b]`` (or ``rows[0]`` if it
    has one row) and recompute their states at ring position ``i``."""
    one = rows.shape[0] == 1
    flat = _flat(buf)
    start = i * buf.shape[2]
    for b in range(buf.shape[0]):
        if not mask[b]:
            continue
        src = 0 if one else b
        for t in range(buf.shape[1]):
            for e in range(buf.shape[2]):
                buf[b, t, e] = rows[src, e]
        _state_row(flat, b, start, wt, c, x)


@jit
def estimator_state(buf, i, l, wt, c, x):
    """States of every row at ring position ``i``."""
    flat = _flat(buf)
    for b in range(buf.shape[0]):
        _state_row(flat, b, i * buf.shape[2], wt, c, x)


@jit
def estimator_push(buf, i, l, u, y, wt, c, x):
    """Write sample ``[u[b], y[b]]`` at ring slot ``i`` (and its copy ``i + l``), then the
    states at the next position."""
    m, q = u.shape[1], y.shape[1]
    nxt = i + 1 if i + 1 < l else 0
    flat = _flat(buf)
    for b in range(buf.shape[0]):
        for e in range(m):
            buf[b, i, e] = u[b, e]
            buf[b, i + l, e] = u[b, e]
        for e in range(q):
            buf[b, i, m + e] = y[b, e]
            buf[b, i + l, m + e] = y[b, e]
        _state_row(flat, b, nxt * buf.shape[2], wt, c, x)


@jit
def _predict_one(x, b, u, cy, dy, yoff, e):
    """Entry ``e`` of ``x[b] @ cy.T + u[b] @ dy.T + yoff`` (that association)."""
    s1 = 0.0
    for j in range(cy.shape[1]):
        s1 += x[b, j] * cy[e, j]
    s2 = 0.0
    for j in range(dy.shape[1]):
        s2 += u[b, j] * dy[e, j]
    return (s1 + s2) + yoff[e]


@jit
def estimator_predict(x, u, cy, dy, yoff, out):
    for b in range(x.shape[0]):
        for e in range(cy.shape[0]):
            out[b, e] = _predict_one(x, b, u, cy, dy, yoff, e)


@jit
def object_step(buf, i, l, wt, c, cy, dy, yoff, x, u, feats, f0, last_right, th, kdim,
                code, lost):
    """One object's whole state pipeline for every row (:meth:`learning.policy.StateCoder`).

    Visible (``feats[b, f0] > 0``): the sample is the feature block ``feats[b, f0:f0+q]``;
    else the model's prediction from the previous state (zero innovation). Then the ring
    write, the new state ``x[b]``, the lost flag (last seen side: centroid x, ``f0 + 1``)
    and the quantiser code of the first ``kdim`` components.
    """
    m, q = u.shape[1], cy.shape[0]
    nxt = i + 1 if i + 1 < l else 0
    base = 1
    for _ in range(kdim):
        base *= 3
    flat = _flat(buf)
    start = nxt * buf.shape[2]
    for b in range(buf.shape[0]):
        vis = feats[b, f0] > 0
        for e in range(m):
            buf[b, i, e] = u[b, e]
        if vis:
            for e in range(q):
                buf[b, i, m + e] = feats[b, f0 + e]
        else:  # uses x[b] before this row's state is overwritten below
            for e in range(q):
                buf[b, i, m + e] = _predict_one(x, b, u, cy, dy, yoff, e)
        for e in range(m + q):
            buf[b, i + l, e] = buf[b, i, e]
        _state_row(flat, b, start, wt, c, x)
        if vis:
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


# --- decisions ----------------------------------------------------------------------------
@jit
def decision_mask(bc, gc, kc, n_goal, n_keeper, active, has_prev, held, hold, hold_cap,
                  shoot, comb, decide):
    """Shooting and combined states of every row and which rows decide now (held action
    over: first decision, discrete state changed, or the hold cap). Returns the count."""
    nd = 0
    for b in range(bc.shape[0]):
        s = bc[b] * n_goal + gc[b]
        cb = s * n_keeper + kc[b]
        shoot[b], comb[b] = s, cb
        dd = active[b] and ((not has_prev[b]) or cb != held[b] or hold[b] >= hold_cap)
        decide[b] = dd
        if dd:
            nd += 1
    return nd


@jit
def _argmax_first(v):
    best, arg = v[0], 0
    for a in range(1, v.shape[0]):
        if v[a] > best:
            best, arg = v[a], a
    return arg


@jit
def mark_conflicts(rows, shoot, kc, comb, q_shoot, q_avoid, q_comb, relearn, margin):
    """:meth:`learning.modular.ModularQ.mark_conflicts` for ``rows`` (not for ``plain``)."""
    na = q_shoot.shape[1]
    for j in range(rows.shape[0]):
        b = rows[j]
        s, k, cb = shoot[b], kc[b], comb[b]
        if relearn[cb]:
            continue
        a_shoot = _argmax_first(q_shoot[s])
        top = q_avoid[k, 0]
        for a in range(1, na):
            if q_avoid[k, a] > top:
                top = q_avoid[k, a]
        if q_avoid[k, a_shoot] < top - margin:
            for a in range(na):
                q_comb[cb, a] = q_shoot[s, a] + q_avoid[k, a]
            relearn[cb] = True


@jit
def choose_actions(rows, shoot, kc, comb, q_shoot, q_avoid, q_comb, relearn, escape, act,
                   has_prev, held, r_ties, r_eps, r_act, epsilon):
    """Epsilon-greedy actions of ``rows`` on the values the robot acts on
    (:meth:`learning.modular.ModularQ.action_values`, optionally
    :func:`learning.qlearning.escape_values`, then :func:`learning.qlearning.epsilon_greedy`
    with its random numbers given: ``r_ties`` (d, A), ``r_eps`` (d,), ``r_act`` (d,));
    writes ``act[rows]``."""
    na = q_shoot.shape[1]
    v = np.empty(na)
    for j in range(rows.shape[0]):
        b = rows[j]
        s, k, cb = shoot[b], kc[b], comb[b]
        if relearn[cb]:
            for a in range(na):
                v[a] = q_comb[cb, a]
        else:
            for a in range(na):
                v[a] = q_shoot[s, a] + q_avoid[k, a]
        if escape and has_prev[b] and cb == held[b]:
            v[act[b]] = -np.inf
        best = v[0]
        for a in range(1, na):
            if v[a] > best:
                best = v[a]
        lim = best - 1e-12
        for a in range(na):
            v[a] = (1.0 if v[a] >= lim else 0.0) * r_ties[j, a]
        greedy = _argmax_first(v)
        act[b] = r_act[j] if r_eps[j] < epsilon else greedy


@jit
def after_step(active, goal, ball_out, timeout, collision, hold, r_goal, r_coll, collided,
               act, action_v, action_phi, u_prev, ended, reward_goal, reward_collision):
    """Bookkeeping after one simulator step: hold counters, summed rewards, contact flags,
    the action codes fed to the estimators next, and which trials ended. Returns
    ``(active steps, ended count)``."""
    steps, ne = 0, 0
    for b in range(active.shape[0]):
        if active[b]:
            steps += 1
        hold[b] += 1
        r_goal[b] += reward_goal * (1.0 if goal[b] else 0.0)
        r_coll[b] += reward_collision * (1.0 if collision[b] else 0.0)
        collided[b] = collided[b] or collision[b]
        u_prev[b, 0] = action_v[act[b]]
        u_prev[b, 1] = action_phi[act[b]]
        e = active[b] and (goal[b] or ball_out[b] or timeout[b])
        ended[b] = e
        if e:
            ne += 1
    return steps, ne


# --- lambda-return histories --------------------------------------------------------------
@jit
def history_push(buf, length, rows, prev_s, prev_k, act, r_goal, r_coll):
    """Append ``(s, k, a, r_goal, r_coll)`` of each row in ``rows`` to its trial history
    (dropped if the history is full, which cannot happen with cap > steps per trial)."""
    cap = buf.shape[1]
    for j in range(rows.shape[0]):
        b = rows[j]
        t = length[b]
        if t >= cap:
            continue
        buf[b, t, 0] = prev_s[b]
        buf[b, t, 1] = prev_k[b]
        buf[b, t, 2] = act[b]
        buf[b, t, 3] = r_goal[b]
        buf[b, t, 4] = r_coll[b]
        length[b] = t + 1


@jit
def history_finish(buf, length, rows, pend, p_rows, offsets, p_trials):
    """Move the non-empty histories of ``rows`` to the pending queue (``pend`` rows from
    ``p_rows``, trial ends in ``offsets[p_trials + 1 ...]``); returns the new
    ``(p_rows, p_trials)``. The caller makes ``pend`` and ``offsets`` large enough."""
    for j in range(rows.shape[0]):
        b = rows[j]
        t = length[b]
        if t:
            for r in range(t):
                for e in range(5):
                    pend[p_rows + r, e] = buf[b, r, e]
            p_rows += t
            p_trials += 1
            offsets[p_trials] = p_rows
        length[b] = 0
    return p_rows, p_trials


@jit
def _max_row(q, s):
    best = q[s, 0]
    for a in range(1, q.shape[1]):
        if q[s, a] > best:
            best = q[s, a]
    return best


@jit
def lambda_targets(pend, offsets, n_trials, q_shoot, q_avoid, q_comb, relearn, n_keeper,
                   gamma, lam, t_shoot, t_avoid, t_comb):
    """Offline lambda-returns of every pending trial for the three modules (the flush of
    :class:`learning.train._Histories`: :meth:`learning.modular.ModularQ.next_values` then
    :func:`learning.qlearning.lambda_returns`), in pending order. ``t_comb`` is computed
    where the transition's state is in the re-learning region (0 elsewhere, unused)."""
    g1 = gamma * (1.0 - lam)
    gl = gamma * lam
    na = q_shoot.shape[1]
    for tr in range(n_trials):
        p0, p1 = offsets[tr], offsets[tr + 1]
        gs, ga, gc = 0.0, 0.0, 0.0
        for p in range(p1 - 1, p0 - 1, -1):
            last = p == p1 - 1
            s, k = int(pend[p, 0]), int(pend[p, 1])
            rg, rc = pend[p, 3], pend[p, 4]
            vs, va, vc = 0.0, 0.0, 0.0
            rel = relearn[s * n_keeper + k]
            if not last:
                ns, nk = int(pend[p + 1, 0]), int(pend[p + 1, 1])
                vs = _max_row(q_shoot, ns)
                va = _max_row(q_avoid, nk)
                if rel:
                    cn = ns * n_keeper + nk
                    if relearn[cn]:
                        vc = _max_row(q_comb, cn)
                    else:
                        vc = q_shoot[ns, 0] + q_avoid[nk, 0]
                        for a in range(1, na):
                            w = q_shoot[ns, a] + q_avoid[nk, a]
                            if w > vc:
                                vc = w
            gs = (rg + g1 * vs) + gl * (0.0 if last else gs)
            ga = (rc + g1 * va) + gl * (0.0 if last else ga)
            gc = ((rg + rc) + g1 * vc) + gl * (0.0 if last else gc)
            t_shoot[p], t_avoid[p], t_comb[p] = gs, ga, gc
