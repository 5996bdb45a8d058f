"""The long damaged-store fuzz (issue 24, item 11): the property of tests/store_fuzz.py
over many random copies of a small store with 1-12 bytes flipped (or a file of junk).

Under ``make bench`` (``HYPOTHESIS_PROFILE=bench``: random draws) each property runs
``BENCH_EXAMPLES`` examples (tests/conftest.py, 2000; ``LSDP_STORE_FUZZ=N`` overrides);
``make test`` runs the same property bounded and derandomized (tests/test_fuzz.py).

Run: ``HYPOTHESIS_PROFILE=bench .venv/bin/python -m pytest -s -q tests/benchmarks/bench_store_fuzz.py``
"""

from __future__ import annotations

import os
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from store_fuzz import check_damaged_copy, store_bytes

STORE = store_bytes()
EXAMPLES = int(os.environ.get("LSDP_STORE_FUZZ", "0")) or settings.default.max_examples
_seen = {"n": 0, "t0": 0.0}


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                       HealthCheck.function_scoped_fixture])
@given(flips=st.lists(st.tuples(st.integers(0, len(STORE) - 1), st.integers(0, 255)), min_size=1, max_size=12),
       junk=st.one_of(st.none(), st.binary(max_size=4096)))
def test_damaged_store_copies(tmp_path_factory: pytest.TempPathFactory, flips: list[tuple[int, int]],
                              junk: bytes | None) -> None:
    if not _seen["n"]:
        _seen["t0"] = time.perf_counter()
    _seen["n"] += 1
    data = bytearray(STORE if junk is None else junk)
    for at, byte in flips:
        if data:
            data[at % len(data)] = byte
    path = tmp_path_factory.mktemp("storefuzz") / "s.sqlite"
    path.write_bytes(bytes(data))
    check_damaged_copy(path)


def test_report() -> None:
    if _seen["n"]:
        print(f"\nstore fuzz: {_seen['n']} damaged copies, every one handled "
              f"({time.perf_counter() - _seen['t0']:.0f} s)")
