"""Numba kernels of the learner's per-step pipeline (training and frozen evaluation).

Why: at batch 1024 one control step of the learner was ~40 numpy calls per object and per
decision (estimator ring buffer, prediction, lost flags, quantiser, conflict test, greedy
choice, history bookkeeping), each a few microseconds of overhead on 1024 rows; the learner
took more time than the simulator. These kernels do the same arithmetic row by row in one
call each, compiled with the project's :func:`spec.numba_jit.jit` (on-disk cache).

Same arithmetic as the numpy code they replace (checked against it in
``tests/learning/test_kernels.py``): the CVA state ``x = W window - c`` and the prediction
``y = C' x + D' u + y_off`` are the same sums (summed in index order, so they can differ
from the BLAS products in the last bit); the quantiser, the lost flags, the coordination
(conflict test, ``Q_shoot + Q_avoid``), the greedy tie-break and the lambda-returns are the
same operations in the same order, so equal bit for bit. The random numbers are drawn by the
callers with the same calls, in the same order and shapes, as the numpy code. A seeded
training run gives bit-identical Q tables before and after (checked at 2,000 and 10,000
trials: lambda 0.8, one-step, plain, escape in training, axis growth).

Measured (10,000 trials, batch 1024, lambda 0.8, this 2-core machine): the learner's share of
a training step fell from ~4.4 s to ~1.2 s (cProfile), a whole run from 448 k to ~840 k
trial-steps/s; the 80,000-trial ``benchmarks/bench_learning.py`` run from 54 s to 30-33 s
(then, with the simulator's kernels and the one-step update's scatter, 25-26 s one-step and
22-24 s with lambda 0.8, on one core with the other busy).
Lessons: small jitted helpers called per entry are not inlined (a call costs more than the
work), so hot loops are written out; slot rows 8 kB apart alias in the L1 cache, so writes go
entry-major; fastmath stays off so that sums keep their order. Summing the window in blocks
of 128 streams (to keep the sums in L1) made ``_state_all`` 1.8 times slower: not done.
"""

from __future__ import annotations

import numba
import numpy as np

from learning.quantiser import LOST_LEFT, LOST_RIGHT, VISIBLE
from spec.numba_jit import jit


# --- CVA state estimator ------------------------------------------------------------------
# Ring buffer layout: ``buf[t, e, b]``, ``(l, m+q, B)`` C-contiguous (slot, sample entry
# ``[u, y]``, stream), so that the window sums run over contiguous streams (vectorised by
# LLVM across streams; each stream's own sum keeps its order). The window at ring position
# ``i`` is the slots ``i, i+1, .., i+l-1`` (mod l), oldest first; each slot row is contiguous,
# so the ring needs no doubled copy. ``wt`` is ``W.T`` ``(K, n)`` with ``K = l(m+q)`` in
# window order (slot ``r`` oldest first, then entry ``e``).
@jit
def _state_all(buf, i, l, wt, c, acc, x):
    """``x[b] = W @ window_b - c`` for every stream, window = slots ``i .. i+l-1``;
    ``acc`` ``(n, B)`` scratch. Each output is summed over the window in index order."""
    d, nb, n = buf.shape[1], buf.shape[2], wt.shape[1]
    for j in range(n):
        for b in range(nb):
            acc[j, b] = 0.0
    for r in range(l):  # the window is read once (a slot row stays in L1 for the n outputs)
        t = i + r if i + r < l else i + r - l
        for e in range(d):
            for j in range(n):
                w = wt[r * d + e, j]
                for b in range(nb):
                    acc[j, b] += buf[t, e, b] * w
    for j in range(n):
        for b in range(nb):
            x[b, j] = acc[j, b] - c[j]


@jit
def _state_one(buf, b, i, l, wt, c, x):
    """:func:`_state_all` for one stream ``b`` (the same sums in the same order)."""
    d = buf.shape[1]
    for j in range(wt.shape[1]):
        a = 0.0
        for r in range(l):
            t = i + r if i + r < l else i + r - l
            for e in range(d):
                a += buf[t, e, b] * wt[r * d + e, j]
        x[b, j] = a - c[j]


@jit
def estimator_fill(buf, rows, mask, i, l, wt, c, x):
    """Fill the whole ring of the streams where ``mask`` with ``rows[b]`` (or ``rows[0]``
    if it has one row) and recompute their states at ring position ``i``."""
    one = rows.shape[0] == 1
    for b in range(buf.shape[2]):
        if not mask[b]:
            continue
        src = 0 if one else b
        for t in range(buf.shape[0]):
            for e in range(buf.shape[1]):
                buf[t, e, b] = rows[src, e]
        _state_one(buf, b, i, l, wt, c, x)


@jit
def estimator_state(buf, i, l, wt, c, acc, x):
    """States of every stream at ring position ``i``."""
    _state_all(buf, i, l, wt, c, acc, x)


@jit
def estimator_push(buf, i, l, u, y, wt, c, acc, x):
    """Write sample ``[u[b], y[b]]`` at ring slot ``i``, then the states at the next
    position."""
    m, q = u.shape[1], y.shape[1]
    for e in range(m):
        for b in range(buf.shape[2]):
            buf[i, e, b] = u[b, e]
    for e in range(q):
        for b in range(buf.shape[2]):
            buf[i, m + e, b] = y[b, e]
    _state_all(buf, i + 1 if i + 1 < l else 0, l, wt, c, acc, x)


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
def object_step(buf, i, l, wt, c, cy, dy, yoff, acc, x, u, feats, f0, last_right, th, kdim,
                code, lost, only):
    """One object's whole state pipeline for every stream
    (:meth:`learning.policy.StateCoder.codes`).

    Visible (``feats[b, f0] > 0``): the sample is the feature block ``feats[b, f0:f0+q]``;
    else the model's prediction from the previous state (zero innovation). Then the ring
    write, the new state ``x[b]``, the lost flag (last seen side: centroid x, ``f0 + 1``)
    and the quantiser code of the first ``kdim`` components.

    ``only``: ``(B,)`` bool, the streams that need their codes (a trial loop's running
    trials), or ``(0,)``: all. With fewer than a third of the streams wanted, only those are
    stepped, their states one by one (:func:`_state_one`: the same sums per stream); the
    others are left stale (ring, state, code), so they must not be continued. Else every
    stream is stepped, the states all at once.
    """
    m, q, nb = u.shape[1], cy.shape[0], buf.shape[2]
    base = 1
    for _ in range(kdim):
        base *= 3
    sparse = False
    if only.shape[0]:
        n_only = 0
        for b in range(nb):
            if only[b]:
                n_only += 1
        sparse = 3 * n_only < nb
    for e in range(m):  # entry-major: the slot's rows are B * 8 bytes apart
        for b in range(nb):
            if not (sparse and not only[b]):
                buf[i, e, b] = u[b, e]
    gone = np.empty(nb, np.int64)
    n_gone = 0
    for b in range(nb):
        if not feats[b, f0] > 0 and not (sparse and not only[b]):
            gone[n_gone] = b
            n_gone += 1
    for e in range(q):
        for b in range(nb):
            if not (sparse and not only[b]):
                buf[i, m + e, b] = feats[b, f0 + e]
    pred = np.empty((n_gone, q))  # out of view: from x[b] before it is overwritten below
    for j in range(n_gone):  # _predict_one written out (a call per entry costs more)
        b = gone[j]
        for e in range(q):
            s1 = 0.0
            for jj in range(cy.shape[1]):
                s1 += x[b, jj] * cy[e, jj]
            s2 = 0.0
            for jj in range(m):
                s2 += u[b, jj] * dy[e, jj]
            pred[j, e] = (s1 + s2) + yoff[e]
    for e in range(q):  # entry-major again (slot rows 8 kB apart alias in the L1 cache)
        for j in range(n_gone):
            buf[i, m + e, gone[j]] = pred[j, e]
    nxt = i + 1 if i + 1 < l else 0
    if sparse:
        for b in range(nb):
            if only[b]:
                _state_one(buf, b, nxt, l, wt, c, x)
    else:
        _state_all(buf, nxt, l, wt, c, acc, x)
    for b in range(nb):
        if sparse and not only[b]:
            continue
        if feats[b, f0] > 0:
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
@numba.njit(inline="always")
def _leading(code, base, low, div):
    """:func:`learning.quantiser.leading_code` of one code (``base = 3**k``, ``low =
    3**keep``, ``div = 3**(k - keep)``)."""
    return code - base + low if code >= base else code // div


@jit
def decision_rows(bc, gc, kc, n_goal, n_keeper, active, has_prev, held, hold, hold_cap,
                  shoot, comb, rows, upd, hc, hp):
    """Shooting and combined states of every row; the rows that decide now (held action
    over: first decision, discrete state changed, or the hold cap) into ``rows`` and those of
    them that close a previous decision into ``upd``. Returns the two counts. With ``hp``
    (:func:`learning.policy.hold_params`; ``(0,)``: none) the state whose change ends a hold
    is the row's hold code (the ``hold_on`` departure, :func:`learning.policy.hold_codes`,
    the same integer arithmetic), written to ``hc``; else the combined state."""
    nd, nu = 0, 0
    use_hc = hp.shape[0] > 0
    for b in range(bc.shape[0]):
        s = bc[b] * n_goal + gc[b]
        cb = s * n_keeper + kc[b]
        shoot[b], comb[b] = s, cb
        key = cb
        if use_hc:
            key = ((_leading(bc[b], hp[0], hp[1], hp[2]) * hp[9]
                    + _leading(gc[b], hp[3], hp[4], hp[5])) * hp[10]
                   + _leading(kc[b], hp[6], hp[7], hp[8]))
            hc[b] = key
        if active[b] and ((not has_prev[b]) or key != held[b] or hold[b] >= hold_cap):
            rows[nd] = b
            nd += 1
            if has_prev[b]:
                upd[nu] = b
                nu += 1
    return nd, nu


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
                   has_prev, held, r_ties, r_eps, r_act, epsilon, prev_s, prev_k, hold,
                   r_goal, r_coll, hc, use_hc):
    """Epsilon-greedy actions of ``rows`` on the values the robot acts on
    (:meth:`learning.modular.ModularQ.action_values`, optionally
    :func:`learning.qlearning.escape_values`, then :func:`learning.qlearning.epsilon_greedy`
    with its random numbers given: ``r_ties`` (d, A), ``r_eps`` (d,), ``r_act`` (d,));
    writes ``act[rows]`` and starts the new decision of each row (its state, the held
    combined state or with ``use_hc`` its hold code ``hc``, hold counter and summed rewards
    reset, ``has_prev``)."""
    na = q_shoot.shape[1]
    v = np.empty(na)
    for j in range(rows.shape[0]):
        b = rows[j]
        s, k, cb = shoot[b], kc[b], comb[b]
        key = hc[b] if use_hc else cb
        if relearn[cb]:
            for a in range(na):
                v[a] = q_comb[cb, a]
        else:
            for a in range(na):
                v[a] = q_shoot[s, a] + q_avoid[k, a]
        if escape and has_prev[b] and key == held[b]:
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
        prev_s[b], prev_k[b], held[b] = s, k, key
        hold[b] = 0
        r_goal[b] = 0.0
        r_coll[b] = 0.0
        has_prev[b] = True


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


# --- batched Q update ----------------------------------------------------------------------
@jit
def batched_update(q, keys, target, decay_of_count):
    """:func:`learning.qlearning.batched_update` in place: the entries hit ``m`` times move
    with weight ``decay_of_count[m]`` (``(1 - alpha)**m``, computed by numpy's power, whose
    last bit differs from ``pow``) towards the mean of their targets, summed in input order
    (as ``np.bincount``). ``keys`` = sorted ``(s * A + a) * n + i`` over the ``n`` updates
    ``i`` (numpy's sort: an entry's updates come together, in input order)."""
    n = keys.shape[0]
    _update_groups(q, keys // n, target[keys % n], decay_of_count)


@jit
def _update_groups(q, entry, target, decay_of_count):
    """The update itself: ``entry`` (flat ``s * A + a``) sorted so that an entry's updates
    come together, ``target`` in the same order; each entry moves once, towards the mean of
    its targets summed in that order."""
    na = q.shape[1]
    n = entry.shape[0]
    j = 0
    while j < n:
        f = entry[j]
        tot = 0.0
        cnt = 0
        while j < n and entry[j] == f:
            tot += target[j]
            cnt += 1
            j += 1
        mean = tot / cnt
        decay = decay_of_count[cnt]
        r, c = f // na, f % na
        q[r, c] = decay * q[r, c] + (1.0 - decay) * mean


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


@numba.njit(inline="always")
def _acted_value(q_shoot, q_avoid, q_comb, relearn, ns, nk, n_keeper):
    """Greedy value of the state the robot acts on: ``Q_comb`` where ``(ns, nk)`` relearns,
    else ``Q_shoot + Q_avoid`` (:meth:`learning.modular.ModularQ.action_values`, max)."""
    cn = ns * n_keeper + nk
    if relearn[cn]:
        return _max_row(q_comb, cn)
    best = q_shoot[ns, 0] + q_avoid[nk, 0]
    for a in range(1, q_shoot.shape[1]):
        w = q_shoot[ns, a] + q_avoid[nk, a]
        if w > best:
            best = w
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
                    vc = _acted_value(q_shoot, q_avoid, q_comb, relearn, ns, nk, n_keeper)
            gs = (rg + g1 * vs) + gl * (0.0 if last else gs)
            ga = (rc + g1 * va) + gl * (0.0 if last else ga)
            gc = ((rg + rc) + g1 * vc) + gl * (0.0 if last else gc)
            t_shoot[p], t_avoid[p], t_comb[p] = gs, ga, gc


# --- one-step Q update (the paper's learner) ------------------------------------------------
@jit
def one_step_update_rows(rows, shoot_s, keeper_s, act, r_goal, r_coll, next_s, next_k,
                         terminal, q_shoot, q_avoid, q_comb, relearn, n_keeper, gamma,
                         decay_of_count, tot, cnt, consistent=False):
    """:func:`one_step_update` of the transitions ``rows`` of per-trial arrays (gathered
    here, in the order of ``rows``, instead of by numpy fancy indexing in the caller);
    ``terminal``: one flag for all of them."""
    m = rows.shape[0]
    g = np.empty((5, m), np.int64)
    rg, rc = np.empty(m), np.empty(m)
    term = np.full(m, terminal)
    for j in range(m):
        b = rows[j]
        g[0, j], g[1, j], g[2, j] = shoot_s[b], keeper_s[b], act[b]
        g[3, j], g[4, j] = next_s[b], next_k[b]
        rg[j], rc[j] = r_goal[b], r_coll[b]
    return one_step_update(g[0], g[1], g[2], rg, rc, g[3], g[4], term, q_shoot, q_avoid,
                           q_comb, relearn, n_keeper, gamma, decay_of_count, tot, cnt,
                           consistent)


@jit
def _grouped_update(q, s, a, t, rows, decay_of_count, tot, cnt):
    """:func:`batched_update` on the transitions ``rows`` (indices into ``s, a, t``): each
    entry's targets summed in input order, scattered into ``tot`` / ``cnt`` (all-zero scratch
    of at least ``q.size`` entries, left all-zero): the same sums, from 0.0 in input order, as
    :func:`_update_groups` after a stable sort (which this replaced: no sort, no copies)."""
    na = q.shape[1]
    touched = np.empty(rows.shape[0], np.int64)
    nt = 0
    for j in range(rows.shape[0]):
        r = rows[j]
        f = s[r] * na + a[r]
        if cnt[f] == 0:
            touched[nt] = f
            nt += 1
        tot[f] += t[r]
        cnt[f] += 1
    for i in range(nt):
        f = touched[i]
        c = cnt[f]
        mean = tot[f] / c
        decay = decay_of_count[c]
        r, col = f // na, f % na
        q[r, col] = decay * q[r, col] + (1.0 - decay) * mean
        tot[f] = 0.0
        cnt[f] = 0


@jit
def one_step_update(shoot_s, keeper_s, act, r_goal, r_coll, next_s, next_k, terminal, q_shoot,
                    q_avoid, q_comb, relearn, n_keeper, gamma, decay_of_count, tot, cnt,
                    consistent=False):
    """:meth:`learning.modular.ModularQ.update` in one call: the next states' values (the
    modules' greedy values; the value acted on where the transition's state relearns), the
    one-step targets ``r + gamma V`` (``r`` where terminal), then every table's batched
    update, all targets computed before any table changes. Same operations in the same order
    as the numpy code (``tests/learning/test_kernels.py`` checks bit equality). ``tot``,
    ``cnt``: all-zero float / int scratch of at least ``q_comb.size`` entries (left all-zero,
    :func:`_grouped_update`). Returns 0, or
    the 1-based position among ``shoot_s, keeper_s, act, next_s, next_k`` of an index outside
    its table (then nothing was changed).

    ``consistent``: the consistent Bellman operator (Bellemare et al., AAAI 2016): where a
    module's next state is its state, the target bootstraps from the action taken,
    ``gamma Q(s, a)``, instead of ``gamma max_b Q(s, b)``."""
    m = shoot_s.shape[0]
    na, ns_, nk_ = q_shoot.shape[1], q_shoot.shape[0], q_avoid.shape[0]
    for j in range(m):  # every index checked before any table changes; 1-based culprit
        if not 0 <= shoot_s[j] < ns_:
            return 1
        if not 0 <= keeper_s[j] < nk_:
            return 2
        if not 0 <= act[j] < na:
            return 3
        if not 0 <= next_s[j] < ns_:
            return 4
        if not 0 <= next_k[j] < nk_:
            return 5
    t_shoot, t_avoid, t_comb = np.empty(m), np.empty(m), np.empty(m)
    comb = np.empty(m, np.int64)
    n_rel = 0
    for j in range(m):
        comb[j] = shoot_s[j] * n_keeper + keeper_s[j]
        ns, nk = next_s[j], next_k[j]
        same_s = consistent and ns == shoot_s[j]
        same_k = consistent and nk == keeper_s[j]
        a = act[j]
        v_shoot = q_shoot[ns, a] if same_s else _max_row(q_shoot, ns)
        v_avoid = q_avoid[nk, a] if same_k else _max_row(q_avoid, nk)
        v_comb = 0.0
        if relearn[comb[j]]:
            n_rel += 1
            if same_s and same_k:
                v_comb = q_comb[comb[j], a]
            else:
                v_comb = _acted_value(q_shoot, q_avoid, q_comb, relearn, ns, nk, n_keeper)
        r_sum = r_goal[j] + r_coll[j]
        if terminal[j]:
            t_shoot[j], t_avoid[j], t_comb[j] = r_goal[j] + 0.0, r_coll[j] + 0.0, r_sum + 0.0
        else:
            t_shoot[j] = r_goal[j] + gamma * v_shoot
            t_avoid[j] = r_coll[j] + gamma * v_avoid
            t_comb[j] = r_sum + gamma * v_comb
    rows = np.arange(m)
    _grouped_update(q_shoot, shoot_s, act, t_shoot, rows, decay_of_count, tot, cnt)
    _grouped_update(q_avoid, keeper_s, act, t_avoid, rows, decay_of_count, tot, cnt)
    if n_rel:
        rel_rows = np.empty(n_rel, np.int64)
        i = 0
        for j in range(m):
            if relearn[comb[j]]:
                rel_rows[i] = j
                i += 1
        _grouped_update(q_comb, comb, act, t_comb, rel_rows, decay_of_count, tot, cnt)
    return 0
