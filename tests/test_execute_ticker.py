"""The 500 Hz loop clock: ticks on the absolute grid, skipped ticks counted, an adaptive spin margin."""

from __future__ import annotations

import time

from app.execute.ticker import MIN_SPIN_S, Ticker


def test_ticks_lie_on_the_grid_and_a_late_loop_skips_instead_of_bursting() -> None:
    tk = Ticker(500.0)
    t0 = tk.wait()
    dues = [tk.wait() for _ in range(20)]
    assert [round((d - t0) / 2e-3) for d in dues] == list(range(1, 21))  # no drift: start + k · period
    assert all(time.perf_counter() >= d for d in dues[-1:])
    time.sleep(0.011)  # the loop comes back ~5 ticks late
    k = tk.index
    tk.wait()
    assert tk.skipped >= 4 and tk.index >= k + 5


def test_the_spin_margin_follows_the_measured_wake_ups_and_stays_in_its_bounds() -> None:
    tk = Ticker(500.0, spin_s=5e-4)
    assert tk.margin == 5e-4  # cautious before anything is measured
    for _ in range(400):
        tk.wait()
        assert MIN_SPIN_S <= tk.margin <= 5e-4
    # the margin is 1.5 × the decaying worst lateness + 50 µs, so it is never below what a wake-up took
    assert tk.margin >= min(5e-4, 1.5 * tk._late + 5e-5) - 1e-12
