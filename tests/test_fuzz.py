"""Property tests (hypothesis): any input to a reader, the model file or the store
gives a valid result or the project's own error type with a message; never
anything else, and within a memory bound (time is bounded by the suite's
timeout and measured by tests/benchmarks/bench_adversarial.py, never asserted)."""

from __future__ import annotations

import io
import json
import tracemalloc
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from app.core.baselines import DMP, RidgeRBF
from app.core.model.primitive import Primitive, PrimitiveError
from app.data.formats import RecordingError, read_bytes
from app.store import Store, StoreError
from app.store.doctor import examine
from app.ui.export.panel import load_model
from store_fuzz import check_damaged_copy, store_bytes

#: Peak memory one example may take [bytes] (the issue's figure is 512 MB for the worst file).
MEMORY_BOUND = 256e6

FUZZ = settings(max_examples=80, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow,
                                                                       HealthCheck.function_scoped_fixture])

JSON_SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-(10**30), 10**30),
                         st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20))
JSON = st.recursive(JSON_SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=6),
                                                          st.dictionaries(st.text(max_size=8), inner, max_size=6)),
                    max_leaves=30)


def _bounded(call: Callable[[], Any]) -> Any:
    """Run ``call`` and check its peak traced memory; returns its result."""
    tracemalloc.start()
    try:
        return call()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < MEMORY_BOUND, f"peak memory {peak / 1e6:.0f} MB"


def _one_of_ours(call: Callable[[], Any], errors: tuple[type[BaseException], ...]) -> Any:
    """The result of ``call``, or None when it raised one of ``errors`` with a message."""
    try:
        return _bounded(call)
    except errors as exc:
        assert str(exc).strip(), f"{type(exc).__name__} without a message"
        return None


# --------------------------------------------------------------------------- the model file


def _docs() -> list[dict]:
    t = np.linspace(0, 1, 60)
    q = np.column_stack([np.sin(2 * t), np.cos(3 * t), t**2])
    return [json.loads(DMP(n_basis=5).fit(t, q).primitive_.to_json()),
            json.loads(RidgeRBF(n_features=5).fit(t, q).primitive_.to_json())]


DOCS = _docs()


def _check_primitive(prim: Primitive | None) -> None:
    if prim is None:
        return
    assert prim.evaluation_cost().within_budget()
    t = np.linspace(prim.t_start, prim.t_end, 50)
    with np.errstate(all="ignore"):
        out = prim.evaluate(t, 2)
    assert out.shape == (50, prim.n_joints)
    assert Primitive.from_json(prim.to_json()) == prim  # what loads, round-trips


@FUZZ
@given(st.binary(max_size=2000))
def test_any_bytes_as_a_model_file(data: bytes) -> None:
    _check_primitive(_one_of_ours(lambda: Primitive.from_json(data), (PrimitiveError,)))


@settings(FUZZ, max_examples=50)
@given(doc=st.sampled_from(DOCS), path=st.lists(st.text(max_size=12), min_size=1, max_size=2), value=JSON)
def test_any_value_in_any_field_of_a_model(doc: dict, path: list[str], value: Any) -> None:
    mutated = json.loads(json.dumps(doc))
    target = mutated
    keys = list(mutated)
    key = keys[hash(path[0]) % len(keys)] if path[0] not in mutated else path[0]
    if len(path) > 1 and isinstance(mutated.get(key), dict) and mutated[key]:
        target = mutated[key]
        sub = list(target)
        key = sub[hash(path[1]) % len(sub)]
    target[key] = value
    text = json.dumps(mutated, allow_nan=True)
    _check_primitive(_one_of_ours(lambda: Primitive.from_json(text), (PrimitiveError,)))


@settings(FUZZ, max_examples=50)
@given(doc=st.sampled_from(DOCS), scale=st.sampled_from(["substeps", "dt", "tau", "t_end", "n"]),
       exponent=st.integers(-12, 12))
def test_numbers_that_set_work_never_escape_the_budget(doc: dict, scale: str, exponent: int) -> None:
    mutated = json.loads(json.dumps(doc))
    factor = 10.0**exponent
    if scale == "t_end":
        mutated["t_end"] = mutated["t_start"] + factor
    elif scale == "n":
        k = max(1, min(int(factor), 20_000))
        n = len(mutated["joint_names"])
        mutated.update(method="ridge", dmp=None, centers=[[0.5] * k] * n, widths=[[0.01] * k] * n,
                       theta=[[0.0] * n] * k, ranking=None)
    elif mutated["dmp"] is not None:
        mutated["dmp"][scale] = mutated["dmp"][scale] * factor if scale != "substeps" else \
            max(1, int(factor))
    text = json.dumps(mutated)
    _check_primitive(_one_of_ours(lambda: Primitive.from_json(text), (PrimitiveError,)))


@FUZZ
@given(st.binary(max_size=1500))
def test_any_upload_as_a_model(data: bytes) -> None:
    _check_primitive(_one_of_ours(lambda: load_model("upload.json", data), (ValueError,)))


# --------------------------------------------------------------------------- readers


def _npz(**arrays: Any) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


T = np.linspace(0.0, 0.2, 50)
VALID = {
    "rec.npz": _npz(t=T, q=np.column_stack([np.sin(T), T])),
    "rec.csv": ("t,a,b\n" + "".join(f"{t:.4f},{np.sin(t):.5f},{t:.3f}\n" for t in T)).encode(),
    "rec.txt": "".join(f"{t:.4f} {np.sin(t):.5f} {t:.3f}\n" for t in T).encode(),
}


def _check_recording(rec: Any) -> None:
    if rec is None:
        return
    assert rec.q.ndim == 2 and rec.q.shape[0] == rec.t.shape[0] >= 2
    assert np.all(np.isfinite(rec.q)) and np.all(np.diff(rec.t) > 0)
    assert 1.0 <= rec.sample_rate <= 100_000.0


@FUZZ
@given(name=st.sampled_from(["x.npz", "x.csv", "x.txt", "x.bin"]), data=st.binary(max_size=3000))
def test_any_bytes_as_a_recording(name: str, data: bytes) -> None:
    _check_recording(_one_of_ours(lambda: read_bytes(name, data), (RecordingError,)))


@FUZZ
@given(name=st.sampled_from(sorted(VALID)), flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)),
                                                          min_size=1, max_size=8),
       cut=st.integers(0, 10**6), unit=st.sampled_from(["s", "ms", "us", "ns"]))
@example(name="rec.npz", flips=[(20162, 64)], cut=1, unit="s")   # zip "version 6.4" (a past failure)
def test_damaged_valid_recordings(name: str, flips: list[tuple[int, int]], cut: int, unit: str) -> None:
    data = bytearray(VALID[name])
    for at, byte in flips:
        data[at % len(data)] = byte
    data = data[: max(1, cut % (len(data) + 1))] if cut % 3 == 0 else data
    _check_recording(_one_of_ours(lambda: read_bytes(name, bytes(data), time_unit=unit), (RecordingError,)))


@FUZZ
@given(members=st.dictionaries(st.sampled_from(["t.npy", "q.npy", "joint_names.npy", "balls.npy", "x", "q"]),
                               st.binary(max_size=300), min_size=1, max_size=4))
def test_any_zip_members_as_an_npz(members: dict[str, bytes]) -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for member, payload in members.items():
            zf.writestr(member, payload)
    _check_recording(_one_of_ours(lambda: read_bytes("z.npz", buf.getvalue()), (RecordingError,)))


# --------------------------------------------------------------------------- the store


STORE = store_bytes()
#: Where the write counter's value (meta.data_version) sits in STORE.
_DATA_VERSION_AT = STORE.find(b"data_version") + len(b"data_version")


@settings(FUZZ, max_examples=30)
@given(flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=12),
       raw=st.booleans(), junk=st.binary(max_size=600))
@example(flips=[(_DATA_VERSION_AT, 0)], raw=False, junk=b"")   # a NUL in meta.data_version (a past failure)
def test_any_store_file(tmp_path_factory: pytest.TempPathFactory, flips: list[tuple[int, int]], raw: bool,
                        junk: bytes) -> None:
    """Any damage: the store's own errors only, every row listed or reported, the doctor naming each
    reported row (tests/store_fuzz.py; the long random run is tests/benchmarks/bench_store_fuzz.py)."""
    data = bytearray(junk if raw else STORE)
    assume(raw or flips)
    for at, byte in flips:
        if data:
            data[at % len(data)] = byte
    path = tmp_path_factory.mktemp("fuzz") / "s.sqlite"
    path.write_bytes(bytes(data))
    _bounded(lambda: check_damaged_copy(path))
