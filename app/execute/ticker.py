"""A fixed-rate loop clock: accurate ticks with little CPU (sleep, then a short spin).

``time.sleep`` on Linux wakes within ~0.1 ms when the machine is idle but
later under load; sleeping to ``spin_s`` before the tick and spinning the
rest keeps the tick close to its time at ~``spin_s / period`` of a core.
Ticks are on the absolute grid start + k · period (no drift); a late tick
is not caught up by a burst: the ticks missed are skipped and counted.
"""

from __future__ import annotations

import time

__all__ = ["Ticker", "request_realtime", "REALTIME_SPIN_S"]

#: the spin a ticker needs when it runs at real-time priority (wake-ups within ~0.1 ms), s
REALTIME_SPIN_S = 6e-5


def request_realtime(priority: int = 10) -> bool:
    """Ask for SCHED_FIFO at ``priority`` for this process (what a real robot PC runs its
    streaming loop at); True when granted. Needs the permission (root or CAP_SYS_NICE /
    an rtprio limit); without it nothing changes."""
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (AttributeError, OSError, PermissionError):
        return False
    return True


class Ticker:
    """Wait for the ticks start + k / rate_hz.

    Parameters
    ----------
    rate_hz : float
        Tick rate, Hz.
    spin_s : float
        How long before a tick to stop sleeping and spin, s.

    Attributes
    ----------
    index : int
        The current tick's number k (0 at the first :meth:`wait`).
    skipped : int
        Ticks passed over because the loop came back too late.
    """

    def __init__(self, rate_hz: float = 500.0, *, spin_s: float = 5e-4) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz is {rate_hz}; expected > 0")
        self.period = 1.0 / float(rate_hz)
        self.spin_s = float(spin_s)
        self.start: float | None = None
        self.index = -1
        self.skipped = 0

    def wait(self) -> float:
        """Block until the next tick; returns its nominal time (perf_counter, s)."""
        now = time.perf_counter()
        if self.start is None:
            self.start = now
            self.index = 0
            return now
        k = self.index + 1
        due = self.start + k * self.period
        if now > due + self.period:  # more than a whole tick late: skip to the current one
            late = int((now - due) / self.period)
            self.skipped += late
            k += late
            due = self.start + k * self.period
        rest = due - now - self.spin_s
        if rest > 0:
            time.sleep(rest)
        while time.perf_counter() < due:
            time.sleep(0)  # releases the GIL: a spinning ticker never stalls the process's other threads
        self.index = k
        return due

    def elapsed(self) -> float:
        """Nominal time of the current tick since the first, s."""
        return 0.0 if self.start is None else self.index * self.period
