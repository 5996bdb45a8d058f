"""The hypothesis profiles of tests/conftest.py: ``make test`` draws the same
examples on every run (a fresh clone passes or fails the same way each time)."""

from __future__ import annotations

import importlib
import inspect
import os

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

#: The modules whose property tests once drew a fresh seed per run (issue 24, item 12).
PROPERTY_MODULES = ("test_fuzz", "test_sl_fast", "test_selection", "test_live", "test_live_packets")

pytestmark = pytest.mark.skipif(os.environ.get("HYPOTHESIS_PROFILE", "ci") != "ci",
                                reason="checks the ci profile only")


def _draws() -> list[tuple[int, bytes]]:
    seen: list[tuple[int, bytes]] = []

    @settings(max_examples=25)
    @given(st.integers(), st.binary(max_size=20))
    def prop(i: int, b: bytes) -> None:
        seen.append((i, b))

    prop()
    return seen


def test_two_runs_draw_the_same_examples() -> None:
    first = _draws()
    assert len(set(first)) > 5  # (real draws, not one repeated example)
    assert _draws() == first


def test_ci_profile_is_loaded() -> None:
    assert settings.default.derandomize and settings.default.database is None


@pytest.mark.parametrize("module", PROPERTY_MODULES)
def test_every_property_test_is_derandomized(module: str) -> None:
    mod = importlib.import_module(module)
    found = [obj for _, obj in inspect.getmembers(mod, inspect.isfunction)
             if getattr(obj, "is_hypothesis_test", False)]
    assert found, f"{module}: no property test found"
    for fn in found:
        used = fn._hypothesis_internal_use_settings  # the settings @given runs with
        assert used.derandomize, f"{module}.{fn.__name__} draws a random seed"
        assert used.database is None, f"{module}.{fn.__name__} replays an example database"
