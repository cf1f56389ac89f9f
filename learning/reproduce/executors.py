"""Where the sweep's tasks run: a local process pool (default) or a Ray cluster.

A task is ``(key, fn, args)`` with ``fn`` a module-level function; a task function that
takes a ``progress`` keyword gets a callable ``progress(run_id, trials_done)`` that reaches
the driver's one progress display. Both executors return the results in task order, so the
sweep gathers them the same way.

* :class:`LocalExecutor`: ``concurrent.futures.ProcessPoolExecutor`` (``spawn`` start
  method: no fork of a process that holds threads) over ``workers`` processes; progress
  travels through a ``multiprocessing.Manager`` queue. ``workers=0`` runs the tasks inline in
  this process (debugging). Its workers exit within a second of the driver's end, however it
  ended (:func:`exit_with_parent`): a killed sweep leaves no run computing for nobody.
* :class:`RayExecutor`: each task a Ray task (``num_cpus=1``); progress travels through a
  ``ray.util.queue.Queue``. ``address=None`` starts a local Ray instance (``num_cpus``);
  with an address (:func:`make_executor`), this checkout's code is shipped to the cluster as
  the job's ``working_dir`` (:func:`code_runtime_env`), so the workers need only the
  dependencies (numpy, scipy, ...), not the project.
"""

from __future__ import annotations

import inspect
import os
import queue as queue_mod
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

Task = tuple[str, Callable, tuple]


class SweepError(RuntimeError):
    """A task of the sweep failed (the message names it and carries the cause)."""


def _takes_progress(fn: Callable) -> bool:
    return "progress" in inspect.signature(fn).parameters


class _QueueProgress:
    """Picklable progress callback that puts ``(run_id, trials)`` on a queue."""

    def __init__(self, q) -> None:
        self.q = q

    def __call__(self, run_id: str, trials: int) -> None:
        try:
            self.q.put_nowait((run_id, trials))
        except Exception:  # a full or closed queue must never kill a training run
            pass


def _call(fn: Callable, args: tuple, q) -> object:
    if q is not None and _takes_progress(fn):
        return fn(*args, progress=_QueueProgress(q))
    return fn(*args)


def exit_with_parent(parent_pid: int, poll_s: float = 1.0) -> None:
    """Pool-worker initializer: exit when ``parent_pid`` is no longer the worker's parent.

    A pool's worker that is running a task does not notice that the process which started it
    was killed (SIGTERM, SIGKILL, a closed terminal); it would compute its task, minutes of
    CPU on a shared machine, for nobody. A daemon thread watches the parent and ends the
    worker (``os._exit``: nothing is left to report to). Use as
    ``ProcessPoolExecutor(..., initializer=exit_with_parent, initargs=(os.getpid(),))``.
    """
    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def default_workers() -> int:
    """Usable cores (the process's CPU affinity where the OS reports it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


class LocalExecutor:
    """Process pool over this machine's cores."""

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and workers < 0:
            raise ValueError(f"--workers must be >= 0, got {workers}")
        self.workers = default_workers() if workers is None else int(workers)

    def run(self, tasks: Sequence[Task], on_progress=None, on_done=None) -> list:
        """Run ``tasks``; ``on_progress(run_id, trials)``, ``on_done(key, result)`` are called
        in this process. Returns the results in task order."""
        if self.workers == 0:
            out = []
            for key, fn, args in tasks:
                r = fn(*args, progress=on_progress) if (
                    on_progress and _takes_progress(fn)) else fn(*args)
                if on_done:
                    on_done(key, r)
                out.append(r)
            return out
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        with ctx.Manager() as manager, ProcessPoolExecutor(
                max_workers=min(self.workers, max(1, len(tasks))), mp_context=ctx,
                initializer=exit_with_parent, initargs=(os.getpid(),)) as pool:
            q = manager.Queue()
            futures = {pool.submit(_call, fn, args, q): (i, key)
                       for i, (key, fn, args) in enumerate(tasks)}
            results: list = [None] * len(tasks)
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
                _drain(q, on_progress)
                for f in done:
                    i, key = futures[f]
                    try:
                        results[i] = f.result()
                    except Exception as err:
                        for p in pending:
                            p.cancel()
                        raise SweepError(f"sweep task {key} failed: {err!r}") from err
                    if on_done:
                        on_done(key, results[i])
            _drain(q, on_progress)
            return results


def _drain(q, on_progress) -> None:
    while True:
        try:
            item = q.get_nowait()
        except (queue_mod.Empty, EOFError, OSError):
            return
        except Exception:  # ray.util.queue.Empty is its own class
            return
        if on_progress:
            on_progress(*item)


class RayExecutor:
    """Each task a Ray task; results gathered in task order.

    Args:
        address: Ray cluster address (``ray://host:10001`` or ``host:6379``); None starts a
            local instance.
        num_cpus: CPUs of a local instance (None = all).
        runtime_env: passed to ``ray.init`` (e.g. ``{"working_dir": "."}`` for a cluster
            without the project installed).
    """

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 runtime_env: dict | None = None) -> None:
        try:
            import ray  # noqa: F401
        except ImportError as err:
            raise SweepError("the Ray executor needs ray: pip install 'soccerbot[ray]' "
                             "(or pip install 'ray>=2.9')") from err
        self.address, self.num_cpus, self.runtime_env = address, num_cpus, runtime_env
        self._started = False

    def _init(self):
        import ray

        if not ray.is_initialized():
            kwargs = {"ignore_reinit_error": True, "log_to_driver": False,
                      "include_dashboard": False}
            if self.runtime_env:
                kwargs["runtime_env"] = self.runtime_env
            try:
                if self.address:
                    ray.init(address=self.address, **kwargs)
                else:
                    ray.init(num_cpus=self.num_cpus, **kwargs)
            except Exception as err:  # ray raises ConnectionError, RuntimeError, ValueError
                where = f"the Ray cluster at {self.address}" if self.address else "local Ray"
                raise SweepError(f"cannot start {where}: {err}; check --address (host:6379 "
                                 "or ray://host:10001) and that the cluster runs") from err
            self._started = True
        return ray

    def shutdown(self) -> None:
        """Stop the Ray instance this executor started (not one it joined)."""
        if self._started:
            import ray

            ray.shutdown()
            self._started = False

    def run(self, tasks: Sequence[Task], on_progress=None, on_done=None) -> list:
        ray = self._init()
        from ray.util.queue import Queue

        q = Queue(maxsize=10_000)
        remote = ray.remote(num_cpus=1, max_retries=1)(_ray_call)
        # Big shared arguments (model files) are put in the object store once.
        shared: dict[int, object] = {}

        def put(a):
            if isinstance(a, dict | bytes):
                if id(a) not in shared:
                    shared[id(a)] = ray.put(a)
                return shared[id(a)]
            return a

        # Top-level ObjectRef arguments are resolved by Ray before the task runs.
        refs = {remote.remote(fn, q, *(put(a) for a in args)): (i, key)
                for i, (key, fn, args) in enumerate(tasks)}
        results: list = [None] * len(tasks)
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=0.25)
                _drain_ray(q, on_progress)
                for ref in done:
                    i, key = refs[ref]
                    try:
                        results[i] = ray.get(ref)
                    except Exception as err:
                        for p in pending:
                            ray.cancel(p)
                        raise SweepError(f"sweep task {key} failed on Ray: {err!r}") from err
                    if on_done:
                        on_done(key, results[i])
            time.sleep(0.05)
            _drain_ray(q, on_progress)
        finally:
            try:
                q.shutdown()
            except Exception:  # the progress queue's shutdown is best effort: results are in
                pass
        return results


def _ray_call(fn: Callable, q, *args) -> object:
    return _call(fn, args, q)


def _drain_ray(q, on_progress) -> None:
    try:
        items = q.get_nowait_batch(q.qsize())
    except Exception:
        return
    if on_progress:
        for item in items:
            on_progress(*item)


def code_runtime_env() -> dict:
    """Ray ``runtime_env`` that ships this checkout (without the venv, results, git, logs)."""
    root = Path(__file__).resolve().parents[2]
    return {"working_dir": str(root),
            "excludes": [".venv", ".git", "results", "demo-output", "*.mcap", "__pycache__",
                         ".pytest_cache", ".ruff_cache", ".hypothesis"]}


def make_executor(name: str, workers: int | None = None, address: str | None = None):
    """``"local"`` or ``"ray"`` by name (a clear error otherwise)."""
    if name == "local":
        if address:
            raise ValueError("--address is for --executor ray")
        return LocalExecutor(workers)
    if name == "ray":
        return RayExecutor(address, num_cpus=None if address else (workers or None),
                           runtime_env=code_runtime_env() if address else None)
    raise ValueError(f"unknown executor {name!r}; valid: local, ray")
