"""CVA benchmark: order selection over seeds, and a peer comparison on identical data.

1. Order selection: random systems of known order (m = 2 inputs in {-1, 0, 1}), for several
   (n, q), the fraction of seeds where each criterion finds the true order, and the 1- and
   10-step NRMSE on held-out data relative to the true system's Kalman predictor.
2. Peers on the same data (N = 20,000 samples, q = 20, m = 2, n = 10, l = 10): learning.cva,
   SIPPY (sippy-unipi) CVA / N4SID / MOESP with the order fixed to the truth, and nfoursid
   (on N = 5,000 only: its full SVD needs O(N^2) memory). Identification time and held-out
   k-step NRMSE side by side.
3. Memory of learning.cva.identify against N (tracemalloc peak).

Run: ``python benchmarks/bench_cva.py [--quick]``. Times vary 2-3x between runs on a shared
machine: compare only within one run.
"""

from __future__ import annotations

import sys
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from learning import cva, cva_predict  # noqa: E402
from learning import testing as cs  # noqa: E402
from learning.cva import CvaModel, Scaling  # noqa: E402


def _raw_model(a, b, c, d, k) -> CvaModel:
    n, m, q = a.shape[0], b.shape[1], c.shape[0]
    sc = Scaling(np.zeros(m), np.ones(m), np.zeros(q), np.ones(q))
    return CvaModel(A=a, B=b, C=c, D=d, K=k, noise_cov=np.eye(q), past_to_state=np.zeros((n, 0)),
                    scaling=sc, lag=0, order=n, canonical_correlations=np.zeros(0),
                    aic=np.zeros(0))


def _errors(model, ut, yt, ks=(1, 10)):
    return [cva_predict.nrmse(yt, cva_predict.predict_k_step(model, ut, yt, k), burn_in=100)
            for k in ks]


def order_selection(seeds: int) -> None:
    print(f"\n## order selection over {seeds} seeds (noise std 0.1, 5 trials)")
    print(f"{'n':>3} {'q':>3} {'N':>6} {'lag':>5} | {'aicc':>5} {'aic':>5} {'svc':>5} "
          f"{'knee':>5} {'dflt':>5} | {'e1/true':>8} {'e10/true':>8} | {'time s':>6}")
    for n, q, total, lag in [(2, 2, 5000, None), (4, 4, 5000, None), (6, 2, 5000, None),
                             (8, 10, 10000, None), (16, 20, 20000, 5), (16, 20, 20000, None)]:
        hits = dict.fromkeys(["aicc", "aic", "svc", "knee", "default"], 0)
        r1, r10, ts = [], [], []
        for seed in range(seeds):
            rng = np.random.default_rng(1000 + seed)
            sys_ = cs.random_system(n, 2, q, rng, noise_std=0.1)
            us, ys = cs.make_trials(sys_, 5, total // 5, rng)
            ut, yt = cs.make_trials(sys_, 1, 3000, rng)
            t0 = time.perf_counter()
            m = cva.identify(us, ys, lag=lag)
            ts.append(time.perf_counter() - t0)
            for key in ("aicc", "aic", "svc", "knee"):
                hits[key] += m.info["orders"][key] == n
            hits["default"] += m.order == n
            e = _errors(m, ut[0], yt[0])
            e0 = _errors(cs.true_predictor(sys_), ut[0], yt[0])
            r1.append(e[0] / e0[0])
            r10.append(e[1] / e0[1])
        pct = {k: f"{100 * v / seeds:4.0f}%" for k, v in hits.items()}
        print(f"{n:>3} {q:>3} {total:>6} {str(lag or 'AIC'):>5} | {pct['aicc']:>5} "
              f"{pct['aic']:>5} {pct['svc']:>5} {pct['knee']:>5} {pct['default']:>5} | "
              f"{np.max(r1):8.3f} {np.max(r10):8.3f} | {np.mean(ts):6.2f}", flush=True)
    print("(e/true: worst seed's held-out NRMSE over the true Kalman predictor's)")


def peers(quick: bool) -> None:
    n, q, m, lag, total = 10, 20, 2, 10, 20000
    rng = np.random.default_rng(7)
    sys_ = cs.random_system(n, m, q, rng, noise_std=0.1)
    u = cs.random_inputs(total, m, rng)
    y = cs.simulate(sys_, u, rng)
    ut = cs.random_inputs(5000, m, rng)
    yt = cs.simulate(sys_, ut, rng)
    truth = _errors(cs.true_predictor(sys_), ut, yt)
    print(f"\n## peers: N = {total}, q = {q}, m = {m}, n = {n}, l = {lag} "
          "(held-out 5,000 samples; order fixed to the truth for all, ours also by AICc)")
    print(f"{'method':<28} {'time s':>8} {'NRMSE k=1':>10} {'NRMSE k=10':>11}")
    print(f"{'true Kalman predictor':<28} {'-':>8} {truth[0]:10.4f} {truth[1]:11.4f}")
    rows = {}
    t0 = time.perf_counter()
    mod = cva.identify([u], [y], lag=lag, order=n)
    rows["learning.cva (order given)"] = (time.perf_counter() - t0, _errors(mod, ut, yt))
    t0 = time.perf_counter()
    mod = cva.identify([u], [y], lag=lag)
    rows[f"learning.cva (AICc: n={mod.order})"] = (time.perf_counter() - t0,
                                                   _errors(mod, ut, yt))
    for name, r in rows.items():
        print(f"{name:<28} {r[0]:8.2f} {r[1][0]:10.4f} {r[1][1]:11.4f}", flush=True)
    try:
        from sippy_unipi import system_identification
    except ImportError:
        print("sippy-unipi not installed (pip install '.[bench]')")
        system_identification = None
    methods = ["CVA"] if quick else ["CVA", "N4SID", "MOESP"]
    for meth in methods if system_identification else []:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = system_identification(y.T, u.T, meth, SS_f=int(lag), SS_fixed_order=int(n))
        dt = time.perf_counter() - t0
        e = _errors(_raw_model(r.A, r.B, r.C, r.D, r.K), ut, yt)
        rows[f"sippy {meth}"] = (dt, e)
        print(f"{'sippy ' + meth:<28} {dt:8.2f} {e[0]:10.4f} {e[1]:11.4f}", flush=True)
    _nfoursid(u[:5000], y[:5000], ut, yt, n, lag)
    ours = rows["learning.cva (order given)"]
    if "sippy CVA" in rows:
        sp = rows["sippy CVA"]
        print(f"speed-up vs sippy CVA: {sp[0] / ours[0]:.1f}x; NRMSE k=1 {ours[1][0]:.4f} vs "
              f"{sp[1][0]:.4f}, k=10 {ours[1][1]:.4f} vs {sp[1][1]:.4f}")


def _nfoursid(u, y, ut, yt, n, lag) -> None:
    try:
        import pandas as pd
        import scipy.linalg as sla
        from nfoursid.nfoursid import NFourSID
    except ImportError as err:
        print(f"nfoursid not available ({err})")
        return
    cols_u = [f"u{i}" for i in range(u.shape[1])]
    cols_y = [f"y{i}" for i in range(y.shape[1])]
    df = pd.DataFrame(np.hstack([u, y]), columns=cols_u + cols_y)
    t0 = time.perf_counter()
    nf = NFourSID(df, output_columns=cols_y, input_columns=cols_u, num_block_rows=lag)
    nf.subspace_identification()
    ss, cov = nf.system_identification(rank=n)
    a, b, c, d = ss.a, ss.b, ss.c, ss.d
    qn, rn, sn = cov[:n, :n], cov[n:, n:], cov[:n, n:]
    p = sla.solve_discrete_are(a.T, c.T, qn, rn, s=sn)
    k = np.linalg.solve(c @ p @ c.T + rn, (a @ p @ c.T + sn).T).T
    dt = time.perf_counter() - t0
    e = _errors(_raw_model(a, b, c, d, k), ut, yt)
    t1 = time.perf_counter()
    mod = cva.identify([u], [y], lag=lag, order=n)
    dt1 = time.perf_counter() - t1
    e1 = _errors(mod, ut, yt)
    print(f"{'nfoursid (N = 5,000)':<28} {dt:8.2f} {e[0]:10.4f} {e[1]:11.4f}")
    print(f"{'learning.cva (N = 5,000)':<28} {dt1:8.2f} {e1[0]:10.4f} {e1[1]:11.4f}", flush=True)


def memory() -> None:
    print("\n## memory of learning.cva.identify (q = 20, m = 2, l = 10, order given)")
    rng = np.random.default_rng(3)
    sys_ = cs.random_system(10, 2, 20, rng)
    for total in (5000, 10000, 20000, 40000):
        u = cs.random_inputs(total, 2, rng)
        y = cs.simulate(sys_, u, rng)
        data_mb = (u.nbytes + y.nbytes) / 1e6
        tracemalloc.start()
        cva.identify([u], [y], lag=10, order=10)
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        print(f"N = {total:>6}: peak {peak:7.1f} MB (input data {data_mb:5.1f} MB)", flush=True)


def main(argv) -> int:
    quick = "--quick" in argv
    order_selection(4 if quick else 20)
    peers(quick)
    memory()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
