"""Shared fixtures: the real WAM serves (skipped cleanly when absent), and the
hypothesis profiles.

Hypothesis profiles (``HYPOTHESIS_PROFILE`` picks one; ``--hypothesis-profile``
on the pytest command line overrides it):

``ci`` (the default, ``make test``)
    Derandomized: every run draws the same examples, so a fresh clone passes or
    fails the same way each time; no example database (nothing written to the
    work tree, nothing replayed from an earlier run); the failing example's blob
    is printed so a failure can be reproduced with ``@reproduce_failure``.
``bench`` (``make bench``)
    Random draws and many examples (tests that leave ``max_examples`` unset get
    :data:`BENCH_EXAMPLES`): the long search that finds what the fixed CI draws miss.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

#: Examples per property test under the ``bench`` profile (where a test does not set its own).
BENCH_EXAMPLES = 2000

settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("bench", derandomize=False, database=None, deadline=None, print_blob=True,
                          max_examples=BENCH_EXAMPLES)
#: The profile this session runs under (every module's ``settings(...)`` inherits it:
#: conftest is imported before any test module builds its settings).
HYPOTHESIS_PROFILE = os.environ.get("HYPOTHESIS_PROFILE") or "ci"
settings.load_profile(HYPOTHESIS_PROFILE)

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("LSDP_SHARED", REPO.parent / "shared"))
SERVES_DIR = SHARED / "data" / "wam-serves"
FACTS_DIR = SHARED / "robots-facts"
SERVE_IDS = (14, 15, 16, 17, 18)


def load_serve(i: int) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(t, q)`` of ``robot_<i>.txt`` with t = 0.002 k (500 Hz)."""
    raw = np.loadtxt(SERVES_DIR / f"robot_{i}.txt")
    q = raw[:500, 1:8]
    return 0.002 * np.arange(q.shape[0]), q


@pytest.fixture(scope="session")
def serves_dir() -> Path:
    if not SERVES_DIR.is_dir():
        pytest.skip(f"real WAM serves not found at {SERVES_DIR}")
    return SERVES_DIR


@pytest.fixture(scope="session")
def serves(serves_dir: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The five benchmark serves robot_14 ... robot_18 as (t, q) pairs."""
    return [load_serve(i) for i in SERVE_IDS]


@pytest.fixture(scope="session")
def facts_dir() -> Path:
    if not FACTS_DIR.is_dir():
        pytest.skip(f"robot facts not found at {FACTS_DIR}")
    return FACTS_DIR


@pytest.fixture
def read_only_dir(tmp_path: Path) -> Path:
    """A directory no new file can be created in, even as root (else skip)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    for candidate in (ro, Path("/sys")):
        try:
            fd, probe = tempfile.mkstemp(dir=candidate)
        except OSError:
            return candidate
        os.close(fd)
        os.unlink(probe)
    pytest.skip("no read-only directory available here")
