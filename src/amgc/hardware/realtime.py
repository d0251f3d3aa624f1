"""Process set-up for a periodic real-time loop, as far as the OS allows.

:func:`setup_realtime` tries, in order, and reports each outcome (never raises):

- ``SCHED_FIFO`` at ``priority`` (``os.sched_setscheduler``; needs root or ``CAP_SYS_NICE``
  / an ``rtprio`` limit): the loop preempts every normal process when its datagram arrives.
  The loop sleeps in ``recv``/``sleep`` between ticks, never spins, so it cannot starve the
  machine (and Linux's RT throttling keeps 5 % for others anyway);
- CPU affinity (``os.sched_setaffinity``) to ``cpu``: no migrations between cores;
- ``mlockall(MCL_CURRENT | MCL_FUTURE)`` (libc): no page faults in the loop;
- the timer slack to 1 µs (``prctl(PR_SET_TIMERSLACK)``): sleeps end on time;
- the garbage collector: ``gc.collect()``, ``gc.freeze()`` and ``gc.disable()`` for the loop
  (the loop allocates almost nothing, so nothing piles up).

:func:`restore` undoes what was set (the scheduler, affinity, memory lock, gc).
"""

from __future__ import annotations

import ctypes
import gc
import os

_MCL_CURRENT, _MCL_FUTURE = 1, 2
_PR_SET_TIMERSLACK = 29


def _libc():
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:  # pragma: no cover - non-POSIX
        return None


def setup_realtime(priority: int | None = 50, cpu: int | None = None, lock_memory: bool = True) -> dict:
    """Set this process up for the loop; a report ``{"set": {...}, "not_set": {...}, "saved": ...}``.

    ``priority`` the SCHED_FIFO priority (1-99; ``None`` or 0: keep the normal scheduler);
    ``cpu`` the core to pin to (``None``: keep the affinity); ``lock_memory`` mlockall.
    """
    done: dict[str, object] = {}
    failed: dict[str, str] = {}
    saved: dict[str, object] = {}
    if priority:
        try:
            saved["policy"] = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
            done["sched_fifo"] = int(priority)
        except (OSError, AttributeError, ValueError) as exc:
            saved.pop("policy", None)
            failed["sched_fifo"] = f"{type(exc).__name__}: {exc}"
    else:
        failed["sched_fifo"] = "not requested"
    if cpu is not None:
        try:
            saved["affinity"] = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {int(cpu)})
            done["cpu_affinity"] = int(cpu)
        except (OSError, AttributeError, ValueError) as exc:
            saved.pop("affinity", None)
            failed["cpu_affinity"] = f"{type(exc).__name__}: {exc}"
    else:
        failed["cpu_affinity"] = "not requested"
    libc = _libc()
    if lock_memory:
        if libc is not None and libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            done["mlockall"] = True
            saved["mlockall"] = True
        else:
            err = ctypes.get_errno() if libc is not None else 0
            failed["mlockall"] = os.strerror(err) if err else "no libc"
    else:
        failed["mlockall"] = "not requested"
    if libc is not None and libc.prctl(_PR_SET_TIMERSLACK, 1000, 0, 0, 0) == 0:
        done["timer_slack_ns"] = 1000
    else:
        failed["timer_slack_ns"] = "prctl(PR_SET_TIMERSLACK) failed"
    gc.collect()
    gc.freeze()
    saved["gc_enabled"] = gc.isenabled()
    gc.disable()
    done["gc"] = "collected, frozen, disabled in the loop"
    return {"set": done, "not_set": failed, "saved": saved}


def restore(report: dict) -> None:
    """Undo :func:`setup_realtime` (from its report)."""
    saved = report.get("saved", {})
    if saved.get("gc_enabled", True):
        gc.enable()
    gc.unfreeze()
    if saved.get("mlockall"):
        libc = _libc()
        if libc is not None:
            libc.munlockall()
    if "affinity" in saved:
        try:
            os.sched_setaffinity(0, saved["affinity"])
        except OSError:
            pass
    if "policy" in saved:
        policy, prio = saved["policy"]
        try:
            os.sched_setscheduler(0, policy, os.sched_param(prio))
        except OSError:
            pass


def public(report: dict) -> dict:
    """The report without the saved values (for results)."""
    return {"set": dict(report.get("set", {})), "not_set": dict(report.get("not_set", {}))}


def sleep_jitter(seconds: float = 10.0, period: float = 1e-3, priority: int | None = 50) -> dict:
    """The machine's floor for a periodic loop: ``time.sleep(period)`` repeated for ``seconds``
    under :func:`setup_realtime` (``priority``); how much each sleep overran [µs] and how often
    by more than 0.9 periods (the runner's deadline). Nothing but the scheduler and the timer is
    measured, so a deadline miss of this loop is one no code of ours could avoid."""
    import time

    import numpy as np

    n = max(1, round(seconds / period))
    over = np.empty(n)
    report = setup_realtime(priority, None, lock_memory=False)
    try:
        for i in range(n):
            t0 = time.monotonic_ns()
            time.sleep(period)
            over[i] = (time.monotonic_ns() - t0) * 1e-3 - period * 1e6
    finally:
        restore(report)
    late = int((over > 0.9 * period * 1e6).sum())
    return {"sleeps": n, "oversleep_p50_us": float(np.percentile(over, 50)),
            "oversleep_p99_us": float(np.percentile(over, 99)), "oversleep_max_us": float(over.max()),
            "over_900us": late, "over_900us_per_1e5": late / n * 1e5, "realtime": public(report)}
