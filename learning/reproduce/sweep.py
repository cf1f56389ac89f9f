"""The reproduction sweep: identification per seed, then every run, then figures and report.

:func:`run_sweep` is what ``soccerbot reproduce`` calls. Stage 1 identifies one model per
seed (exploration at full keeper speed, :func:`learning.reproduce.adapter.identify_seed`);
stage 2 runs every :class:`learning.reproduce.plan.RunSpec` on its seed's model
(:func:`learning.reproduce.adapter.train_run`). Both stages go through the same executor
(local process pool or Ray), and the driver alone writes files, so workers need no shared
file system. Stage 2 also evaluates, per seed, the controllers that learn nothing
(:func:`learning.reproduce.adapter.baseline_run`). One :class:`Progress` line covers the
whole sweep.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from learning.reproduce.adapter import baseline_run, identify_seed, load_model_files, train_run
from learning.reproduce.plan import RunSpec, SweepPlan


class Progress:
    """One progress display for the whole sweep (a ``\\r`` line on a terminal, a line every
    ``log_every_s`` otherwise).

    Args:
        total_trials: training trials of all runs.
        total_runs: training runs.
        stream: where to write (None = silent).
    """

    def __init__(self, total_trials: int, total_runs: int, stream=sys.stderr,
                 min_interval_s: float = 0.5, log_every_s: float = 15.0) -> None:
        self.total_trials, self.total_runs = int(total_trials), int(total_runs)
        self.stream = stream
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self.min_interval_s = min_interval_s if self.tty else log_every_s
        self.trials: dict[str, int] = {}
        self.runs_done = 0
        self.stage = ""
        self.t0 = time.perf_counter()
        self._last = 0.0

    @property
    def done_trials(self) -> int:
        return sum(self.trials.values())

    def update(self, run_id: str, trials: int) -> None:
        self.trials[run_id] = max(self.trials.get(run_id, 0), int(trials))
        self.show()

    def run_done(self, run_id: str, trials: int) -> None:
        self.trials[run_id] = int(trials)
        self.runs_done += 1
        self.show(force=True)

    def set_stage(self, text: str) -> None:
        self.stage = text
        self.show(force=True)

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        frac = self.done_trials / self.total_trials if self.total_trials else 0.0
        eta = f"eta {int(el / frac * (1 - frac)) // 60}:{int(el / frac * (1 - frac)) % 60:02d}" \
            if 0.02 < frac < 1 else "eta --:--"
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        return (f"[{bar}] {self.stage:<16} trials {self.done_trials:>9,}/{self.total_trials:,} "
                f"runs {self.runs_done}/{self.total_runs} {int(el) // 60}:{int(el) % 60:02d} "
                f"{eta}")

    def show(self, force: bool = False) -> None:
        if self.stream is None:
            return
        now = time.perf_counter()
        if not force and now - self._last < self.min_interval_s:
            return
        self._last = now
        if self.tty:
            self.stream.write("\r" + self.line())
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _write_json(path: Path, obj) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    tmp.replace(path)
    return path


def _existing(out: Path, spec: RunSpec) -> bool:
    p = out / "runs" / f"{spec.run_id}.json"
    if not p.is_file():
        return False
    try:
        # compared as JSON: the record's tuples came back as lists
        return json.loads(p.read_text()).get("spec") == json.loads(json.dumps(spec.to_dict()))
    except (OSError, json.JSONDecodeError):
        return False


def run_sweep(plan: SweepPlan, out, executor, stream=sys.stderr, resume: bool = False,
              report: bool = True) -> dict:
    """Run the sweep into ``out`` (layout: :mod:`learning.reproduce.results`).

    Args:
        plan: what to run. executor: :mod:`learning.reproduce.executors`.
        resume: keep run records already in ``out`` that match their spec.
        report: write figures and ``REPORT.md`` at the end.

    Returns:
        The sweep summary written to ``OUT/sweep.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    earlier = _earlier_passes(out) if resume else []
    _write_json(out / "plan.json", plan.to_dict())
    t0 = time.perf_counter()
    specs = [s for s in plan.runs() if not (resume and _existing(out, s))]
    prog = Progress(sum(s.trials for s in specs), len(specs), stream)

    base_seeds = [s for s in plan.seeds if plan.baselines and not (
        resume and (out / "baselines" / f"baselines-s{s}.json").is_file())]

    # Stage 1: one model per seed (the seed's folder is reused when resuming); the runs and
    # the expert's tables among the baselines are built on it.
    models: dict[int, dict] = {}
    need = sorted({s.seed for s in specs} | set(base_seeds))
    for seed in list(need):
        folder = out / "models" / f"seed{seed}"
        if resume and folder.is_dir():
            try:
                files = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
                load_model_files(files)
                models[seed] = files
                need.remove(seed)
            except ValueError:  # an unreadable saved model: identify this seed again
                pass
    ident_wall = 0.0
    if need:
        prog.set_stage(f"identify x{len(need)}")

        def on_model(key, res):
            models[res["seed"]] = res["files"]
            folder = out / "models" / f"seed{res['seed']}"
            folder.mkdir(parents=True, exist_ok=True)
            for name, data in res["files"].items():
                (folder / name).write_bytes(data)
            prog.set_stage(f"identified {len(models)}/{len(plan.seeds)}")

        t1 = time.perf_counter()
        executor.run([(f"identify-s{s}", identify_seed, (s, plan.profile)) for s in need],
                     on_done=on_model)
        ident_wall = time.perf_counter() - t1

    # Stage 2: every run.
    prog.set_stage("training")
    spec_of = {s.run_id: s for s in specs}

    def on_run(key, res):
        rec = res["record"]
        _write_json(out / "runs" / f"{key}.json", rec)
        if res.get("policy"):
            (out / "policies").mkdir(parents=True, exist_ok=True)
            (out / "policies" / f"{key}.npz").write_bytes(res["policy"])
        prog.run_done(key, spec_of[key].trials)

    def on_baselines(key, rec):
        _write_json(out / "baselines" / f"{key}.json", rec)

    t2 = time.perf_counter()
    executor.run([(s.run_id, train_run, (s, models[s.seed])) for s in specs] +
                 [(f"baselines-s{s}", baseline_run, (s, plan.profile, plan.evaluation,
                                                     plan.baselines, models.get(s)))
                  for s in base_seeds],
                 on_progress=prog.update,
                 on_done=lambda k, r: on_baselines(k, r) if k.startswith("baselines-")
                 else on_run(k, r))
    prog.set_stage("done")
    prog.close()
    summary = {"executor": getattr(executor, "name", type(executor).__name__),
               "workers": getattr(executor, "workers", getattr(executor, "num_cpus", None)),
               "wall_s": time.perf_counter() - t0, "identify_wall_s": ident_wall,
               "train_wall_s": time.perf_counter() - t2, "runs": len(specs),
               "seeds": list(plan.seeds), "quick": plan.quick}
    if earlier:  # a resumed sweep keeps the wall times of the passes before it
        summary["earlier"] = earlier
    _write_json(out / "sweep.json", summary)
    if report:
        finish(out)
    return summary


def _earlier_passes(out: Path) -> list[dict]:
    """The summaries of the passes an earlier ``sweep.json`` in ``out`` records (none if it
    is missing or unreadable)."""
    try:
        prev = json.loads((out / "sweep.json").read_text())
    except (OSError, ValueError):
        return []
    if not isinstance(prev, dict):
        return []
    return list(prev.pop("earlier", [])) + [prev]


def finish(out) -> Path:
    """Figures, ``REPORT.md`` and ``summary.json`` from the result files in ``out``; returns
    the report."""
    from learning.reproduce.figures import make_figures
    from learning.reproduce.report import write_report
    from learning.reproduce.results import load_baselines, load_runs

    make_figures(load_runs(out), out, load_baselines(out))
    return write_report(out)
