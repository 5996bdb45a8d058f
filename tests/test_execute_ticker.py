"""The 500 Hz loop clock: ticks on the absolute grid, skipped ticks counted, an adaptive spin margin."""

from __future__ import annotations

import time

from app.execute.ticker import MIN_SPIN_S, SPIN_HALF_LIFE, Ticker, spin_margin


def test_ticks_lie_on_the_grid_never_early_and_a_late_loop_skips_instead_of_bursting() -> None:
    tk = Ticker(500.0)
    t0 = tk.wait()
    dues, returned = [], []
    for _ in range(20):
        dues.append(tk.wait())
        returned.append(time.perf_counter())
    assert [round((d - t0) / 2e-3) for d in dues] == list(range(1, 21))  # no drift: start + k · period
    assert all(r >= d for r, d in zip(returned, dues))  # a tick never returns before its time
    time.sleep(0.011)  # the loop comes back ~5 ticks late
    k = tk.index
    tk.wait()
    assert tk.skipped >= 4 and tk.index >= k + 5


def test_the_spin_margin_rises_at_once_with_a_late_wake_up_and_decays_with_accurate_ones() -> None:
    spin = 5e-4
    worst, margin = spin_margin(0.0, 1e-3, spin)  # a wake-up 1 ms late: the full margin at once
    assert worst == 1e-3 and margin == spin
    for _ in range(SPIN_HALF_LIFE):  # accurate wake-ups: the worst lateness halves in a half-life
        worst, margin = spin_margin(worst, 1e-6, spin)
    assert abs(worst - 5e-4) < 1e-6 and margin == spin  # 1.5 × 0.5 ms + 50 µs is still above spin_s
    for _ in range(10 * SPIN_HALF_LIFE):
        worst, margin = spin_margin(worst, 1e-6, spin)
    assert margin == MIN_SPIN_S  # an idle machine spins the least
    worst, margin = spin_margin(worst, 1e-4, spin)  # a 0.1 ms wake-up: 1.5 × 0.1 ms + 50 µs
    assert abs(margin - 2e-4) < 1e-12


def test_a_ticker_adapts_its_margin_within_its_bounds() -> None:
    tk = Ticker(500.0, spin_s=5e-4)
    assert tk.margin == 5e-4  # cautious before anything is measured
    for _ in range(200):
        tk.wait()
        assert MIN_SPIN_S <= tk.margin <= 5e-4
