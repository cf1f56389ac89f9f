"""Scheduling of the loop's threads on the wall clock: real-time priority and CPU pinning.

The loop thread gets ``[loop] rt_priority`` (SCHED_FIFO) and ``[loop] cpu`` when the process
may (``LimitRTPRIO`` + ``CAP_SYS_NICE`` in ``deploy/soccerbot.service``); its helper threads
(capture, recorder, CAN receive) a real-time priority below it (:func:`apply_helper_priority`).
Nothing here raises for a missing permission: each function says what it did.
"""

from __future__ import annotations

import os


def apply_realtime(priority: int, cpu: int) -> list[str]:
    """Give the calling thread SCHED_FIFO ``priority`` and pin it to ``cpu``, when permitted.

    Returns:
        One line per request saying what was done or why not (never raises for permissions).
    """
    notes = []
    if cpu >= 0:
        try:
            os.sched_setaffinity(0, {cpu})
            notes.append(f"loop thread pinned to CPU {cpu}")
        except (OSError, AttributeError) as err:
            notes.append(f"CPU pinning to {cpu} not applied: {err}")
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            notes.append(f"loop thread runs SCHED_FIFO priority {priority}")
        except (OSError, AttributeError) as err:
            notes.append(f"real-time priority {priority} not applied ({err}); needs "
                         "CAP_SYS_NICE or LimitRTPRIO (see deploy/soccerbot.service)")
    return notes


#: how far below the loop's real-time priority its helper threads run
HELPER_PRIORITY_BELOW = 5


def apply_helper_priority(threads, priority: int) -> list[str]:
    """Give the loop's helper threads (capture, recorder, CAN receive) SCHED_FIFO
    ``priority - HELPER_PRIORITY_BELOW`` (at least 1) when the loop thread runs real-time.

    Why: they take the GIL the loop needs (briefly, and only while the loop sleeps:
    :class:`robot.timing.IdleWindow`). At normal priority a busy machine can preempt one of
    them while it holds the GIL, and the real-time loop then waits for a normal-priority
    thread to be scheduled again: a priority inversion of a whole period (measured: jitter p99
    29-33 ms in 2 of 4 runs, 0.07-0.08 ms in 2 of 2 with this). Below the loop's priority they
    never delay it otherwise.

    Returns:
        One line per thread saying what was done or why not (never raises).
    """
    if priority <= 0:
        return []
    prio = max(1, priority - HELPER_PRIORITY_BELOW)
    notes = []
    for th in threads:
        if th is None or not th.is_alive() or not th.native_id:
            continue
        try:
            os.sched_setscheduler(th.native_id, os.SCHED_FIFO, os.sched_param(prio))
            notes.append(f"helper thread {th.name} runs SCHED_FIFO priority {prio}")
        except (OSError, AttributeError) as err:
            notes.append(f"helper thread {th.name}: real-time priority not applied ({err})")
    return notes


def measure_machine_floor(cfg, clock, log) -> dict | None:
    """On the wall clock: the jitter of an empty loop at the loop's rate, before the devices
    are opened (their threads are not running yet; a simulator child already is), with the
    loop thread's real-time priority and pinning when they are permitted (then restored, so
    that the threads started next do not inherit them)."""
    from robot.timing import is_lockstep, measure_floor

    if is_lockstep(clock) or cfg.run.floor_s <= 0:
        return None
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    notes = apply_realtime(cfg.loop.rt_priority, cfg.loop.cpu)
    try:
        floor = measure_floor(cfg.loop.rate_hz, cfg.run.floor_s)
    finally:
        if cfg.loop.rt_priority > 0 and hasattr(os, "sched_setscheduler"):
            try:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass  # best effort: the measurement is done, the run sets its own priority
        if affinity is not None and cfg.loop.cpu >= 0:
            os.sched_setaffinity(0, affinity)
    how = "; ".join(n for n in notes if "not applied" not in n) or "normal priority"
    log(f"machine floor (an empty {cfg.loop.rate_hz:g} Hz loop, {cfg.run.floor_s:g} s, {how}): "
        f"period jitter median {floor['median']:.3f} / p99 {floor['p99']:.3f} ms")
    floor["scheduling"] = how
    return floor
