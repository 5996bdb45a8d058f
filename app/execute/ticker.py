"""A fixed-rate loop clock: accurate ticks with little CPU (sleep, then a short spin).

``time.sleep`` on Linux wakes within ~0.1 ms when the machine is idle but
later under load; sleeping to a spin margin before the tick and spinning the
rest keeps the tick close to its time at ~``margin / period`` of a core. The
margin follows the wake-ups' measured lateness (a decaying maximum with a
half-life of ``SPIN_HALF_LIFE`` ticks, 1.5× plus 50 µs, between
``MIN_SPIN_S`` and the ticker's ``spin_s``): an idle machine spins ~0.1 ms a
tick, a loaded one up to ``spin_s``.
Ticks are on the absolute grid start + k · period (no drift); a late tick
is not caught up by a burst: the ticks missed are skipped and counted.
"""

from __future__ import annotations

import time

__all__ = ["Ticker", "request_realtime", "spin_margin", "REALTIME_SPIN_S", "MIN_SPIN_S", "SPIN_HALF_LIFE"]

#: the spin a ticker needs when it runs at real-time priority (wake-ups within ~0.1 ms), s
REALTIME_SPIN_S = 6e-5
#: the smallest adaptive spin margin, s
MIN_SPIN_S = 6e-5
#: ticks over which a measured wake-up lateness decays to half in the adaptive margin
SPIN_HALF_LIFE = 250
_DECAY = 0.5 ** (1.0 / SPIN_HALF_LIFE)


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


def spin_margin(worst_late: float, late: float, spin_s: float) -> tuple[float, float]:
    """One step of the adaptive spin margin.

    Parameters
    ----------
    worst_late : float
        The decaying worst wake-up lateness so far, s.
    late : float
        How much later than asked this tick's sleep woke, s.
    spin_s : float
        The largest margin, s.

    Returns
    -------
    worst_late : float
        ``max(late, worst_late · decay)`` (half-life ``SPIN_HALF_LIFE`` ticks), s.
    margin : float
        ``1.5 · worst_late + 50 µs`` within [``MIN_SPIN_S``, ``spin_s``], s.
    """
    worst = max(float(late), float(worst_late) * _DECAY)
    return worst, min(float(spin_s), max(MIN_SPIN_S, 1.5 * worst + 5e-5))


class Ticker:
    """Wait for the ticks start + k / rate_hz.

    Parameters
    ----------
    rate_hz : float
        Tick rate, Hz.
    spin_s : float
        The most a tick spins: how long before it the sleep ends at the
        latest, s. The margin used adapts below it (module docstring).

    Attributes
    ----------
    index : int
        The current tick's number k (0 at the first :meth:`wait`).
    skipped : int
        Ticks passed over because the loop came back too late.
    margin : float
        The current spin margin, s.
    """

    def __init__(self, rate_hz: float = 500.0, *, spin_s: float = 5e-4) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz is {rate_hz}; expected > 0")
        self.period = 1.0 / float(rate_hz)
        self.spin_s = float(spin_s)
        self.margin = self.spin_s  # starts cautious; measured wake-ups bring it down
        self._late = self.spin_s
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
            missed = int((now - due) / self.period)
            self.skipped += missed
            k += missed
            due = self.start + k * self.period
        rest = due - now - self.margin
        if rest > 0:
            time.sleep(rest)
            woke_late = time.perf_counter() - (now + rest)  # how much later than asked the sleep woke
            self._late, self.margin = spin_margin(self._late, woke_late, self.spin_s)
        while time.perf_counter() < due:
            time.sleep(0)  # releases the GIL: a spinning ticker never stalls the process's other threads
        self.index = k
        return due

    def elapsed(self) -> float:
        """Nominal time of the current tick since the first, s."""
        return 0.0 if self.start is None else self.index * self.period
