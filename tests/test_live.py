"""Live capture over real sockets: UDP and ZeroMQ sources, recording into the store, recovery."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.data.segment import find_movements
from app.live.hub import LiveHub
from app.live.online import OnlineSegmenter
from app.live.packets import RESTART_GAP_S, encode_packet
from app.live.sources import LiveSourceError
from app.store import live as store_live
from app.store.store import Store
from tests.live_helpers import moves_with_rests

REPO = Path(__file__).resolve().parents[1]


def wait_for(cond: Callable[[], bool], timeout: float = 20.0) -> None:
    """Wait until ``cond()`` holds (a wait, not a timing assertion)."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("condition not reached in time")
        time.sleep(0.02)


def send_udp(port: int, packets: list[bytes], *, pace: int = 50) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for k, p in enumerate(packets):
            s.sendto(p, ("127.0.0.1", port))
            if k % pace == pace - 1:
                time.sleep(0.002)


@pytest.fixture
def store(tmp_path: Path) -> Store:
    with Store(tmp_path / "s.sqlite") as s:
        yield s


def test_udp_takes_good_packets_in_order_and_survives_bad_ones(store: Store) -> None:
    names = ("x", "y", "z", "w")
    hub = LiveHub(store, names, listen=("127.0.0.1", 0)).start()
    try:
        port = hub.sources[0].port
        assert hub.status()["state"] == "listening"
        good = [encode_packet(500.0 + 0.002 * k, [k, -k, 0.5, 1.0], seq=k) for k in range(300)]
        bad = [b"{", b'{"t": 1, "q": [1, 2]}', b'{"t": 1, "q": [NaN, 0, 0, 0]}', b"\xff" * 3000]
        packets: list[bytes] = []
        for k, g in enumerate(good):
            packets.append(g)
            if k % 30 == 0:
                packets.append(bad[(k // 30) % len(bad)])
        hub.start_recording("udp")
        send_udp(port, packets)
        wait_for(lambda: hub.status()["samples"] == 300 and hub.status()["malformed"] == 10)
        st = hub.status()
        assert st["state"] == "receiving" and st["dropped"] == 0 and st["packets"] == len(packets)
        version, t_last, q_last = hub.latest_pose()
        assert t_last == pytest.approx(500.0 + 0.002 * 299) and q_last[0] == 299
        rec_id, _ = hub.stop_recording()
        rec = store.get_recording(rec_id)
        np.testing.assert_array_equal(rec.q[:, 0], np.arange(300))
        assert rec.t[0] == pytest.approx(500.0) and rec.sample_rate == 500.0 and rec.joint_names == names
        # the source is still alive after all of that (another sender, after a pause)
        time.sleep(RESTART_GAP_S)
        send_udp(port, [encode_packet(600.0, [0, 0, 0, 0])])
        wait_for(lambda: hub.status()["samples"] == 301)
    finally:
        hub.close()


def test_busy_port_is_a_clear_message_not_the_end(store: Store) -> None:
    """Item 3: a port another server holds leaves live capture off, says why and how to choose another."""
    from app.ui.live.panel import _fmt_state

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(LiveSourceError, match=f"127.0.0.1:{port}: cannot listen"):
            LiveHub(store, ("a",), listen=("127.0.0.1", port)).start(strict=True)
        hub = LiveHub(store, ("a",), listen=("127.0.0.1", port)).start()
        try:
            st = hub.status()
            assert st["state"] == "unavailable" and st["addresses"] == []
            (msg,) = st["unavailable"]
            assert f"127.0.0.1:{port}" in msg and "taken" in msg and "--listen 127.0.0.1:PORT" in msg
            text = _fmt_state(st)
            assert "live capture is off" in text and "another port" in text and "--listen none" in text
            hub.start_recording("nothing")  # the rest works: nothing arrives, nothing is stored
            assert hub.stop_recording() == (None, 0)
        finally:
            hub.close()


def test_zeromq_subscriber_with_a_real_publisher(store: Store) -> None:
    import zmq

    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)
    port = pub.bind_to_random_port("tcp://127.0.0.1")
    hub = LiveHub(store, ("a", "b"), listen=None, zmq=f"tcp://127.0.0.1:{port}").start()
    try:
        # the subscription takes a moment to reach the publisher: send until one sample is in
        k = 0
        while hub.status()["samples"] == 0:
            pub.send(encode_packet(0.01 * k, [0.0, 0.0]))
            k += 1
            time.sleep(0.01)
            assert k < 2000
        base = 0.01 * k + 1.0
        pub.send_multipart([b"joints", encode_packet([base, base + 0.01], [[1.0, 2.0], [3.0, 4.0]], names=["b", "a"])])
        pub.send(b"not json")
        wait_for(lambda: hub.status()["samples"] >= 3 and hub.status()["malformed"] == 1)
        _, t_last, q_last = hub.latest_pose()
        assert t_last == pytest.approx(base + 0.01)
        np.testing.assert_array_equal(q_last, [4.0, 3.0])  # reordered by name
        assert hub.status()["addresses"] == [f"tcp://127.0.0.1:{port}"]
    finally:
        hub.close()
        pub.close(linger=0)


def test_recording_stores_every_sample_and_the_movements(store: Store) -> None:
    rec, where = moves_with_rests(5, n_joints=5, rate=250.0, seed=3)
    hub = LiveHub(store, rec.joint_names, listen=("127.0.0.1", 0)).start()
    try:
        hub.start_recording("session")
        # batches of 5 samples, as some bridges send them
        packets = [encode_packet(rec.t[k : k + 5], rec.q[k : k + 5], seq=k) for k in range(0, rec.n_samples, 5)]
        send_udp(hub.sources[0].port, packets, pace=20)
        wait_for(lambda: hub.status()["samples"] == rec.n_samples)
        wait_for(lambda: hub.status()["recording"]["candidates"] == len(where))
        rec_id, n_demos = hub.stop_recording()
    finally:
        hub.close()
    got = store.get_recording(rec_id)
    np.testing.assert_array_equal(got.q, rec.q)
    np.testing.assert_allclose(got.t, rec.t)
    demos = [(d.start, d.stop) for d in store.list_demonstrations(rec_id)]
    assert n_demos == len(where) == len(demos)
    assert demos == [(m.start, m.stop) for m in find_movements(got, len(where))]
    for (a, b), (s, e) in zip(where, demos, strict=True):
        assert s <= a and e >= b  # each demonstration holds its whole movement
    assert store_live.pending(store) == []


def test_discarded_candidates_are_not_stored(store: Store) -> None:
    rec, where = moves_with_rests(3, n_joints=2, rate=200.0, seed=5)
    hub = LiveHub(store, rec.joint_names, listen=None)
    r = hub.start_recording("with a discard")
    r.add(rec.t[:1000], rec.q[:1000])
    r.add(rec.t[1000:], rec.q[1000:])
    cands = r.candidates()
    assert len(cands) == 3
    r.discard(cands[1].id)
    rec_id, n = hub.stop_recording()
    demos = [(d.start, d.stop) for d in store.list_demonstrations(rec_id)]
    assert n == 2 and demos == [(cands[0].start, cands[0].stop), (cands[2].start, cands[2].stop)]


@settings(max_examples=15, deadline=None)
@given(st.lists(st.integers(1, 700), min_size=1, max_size=40), st.sampled_from([0.0, 0.02, 0.05]))
def test_online_detection_equals_offline_segmentation_for_any_chunking(sizes: list[int], smooth: float) -> None:
    rec, where = moves_with_rests(4, n_joints=3, rate=500.0, seed=11)
    seg = OnlineSegmenter(rec.sample_rate, smooth=smooth)
    k, i = 0, 0
    while k < rec.n_samples:
        n = sizes[i % len(sizes)]
        seg.push(rec.q[k : k + n])
        k, i = k + n, i + 1
    seg.finish()
    online = seg.kept_windows(rec.n_samples)
    offline = [(m.start, m.stop) for m in find_movements(rec, len(online), smooth=smooth)]
    assert online == offline and len(online) == len(where)


RECORDER_CHILD = """
import sys, time
from app.store.store import Store
from app.live.hub import LiveHub
store = Store(sys.argv[1])
hub = LiveHub(store, ("a", "b", "c"), listen=("127.0.0.1", 0)).start()
hub.start_recording("crashed")
print(hub.sources[0].port, flush=True)
while True:
    time.sleep(1)
"""


def test_kill_9_while_recording_loses_at_most_a_second(tmp_path: Path) -> None:
    path = tmp_path / "crash.sqlite"
    proc = subprocess.Popen([sys.executable, "-c", RECORDER_CHILD, str(path)], stdout=subprocess.PIPE,
                            cwd=REPO, text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        port = int(proc.stdout.readline())  # type: ignore[union-attr]
        n = 1500  # 3 s at 500 Hz
        t = 0.002 * np.arange(n)
        q = np.column_stack([np.sin(t), np.cos(t), t])
        send_udp(port, [encode_packet(t[k], q[k], seq=k) for k in range(n)], pace=5)
        time.sleep(1.2)  # more than one flush period after the last packet
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    with Store(path) as store:
        left = store_live.pending(store)
        assert len(left) == 1 and left[0].n_samples >= n - 500  # at most 1 s at 500 Hz lost
        from app.live.recorder import recover

        (rec_id,) = recover(store)
        rec = store.get_recording(rec_id)
        np.testing.assert_array_equal(rec.q, q[: rec.n_samples])
        assert "recovered" in " ".join(rec.notes) and store_live.pending(store) == []


# -- issue 24: new streams (item 1), online = offline (item 4), bounded memory (item 14) ---------------


def test_a_second_replay_and_a_restarted_bridge_are_taken_not_refused(store: Store) -> None:
    """Item 1: one replay, then another from a new sender with its own clock from the start: both recorded
    (the second clock starts again: a second part); then the bridge restarts with seq 0, clock going on."""
    names = ("a", "b")
    hub = LiveHub(store, names, listen=("127.0.0.1", 0)).start()
    try:
        port = hub.sources[0].port
        hub.start_recording("two replays")
        first = [encode_packet(10.0 + 0.002 * k, [k, 0.0], seq=k) for k in range(501)]
        send_udp(port, first)
        wait_for(lambda: hub.status()["samples"] == 501)
        time.sleep(RESTART_GAP_S)
        second = [encode_packet(10.0 + 0.002 * k, [-k, 1.0], seq=k) for k in range(500)]
        send_udp(port, second)  # another socket: another sender
        wait_for(lambda: hub.status()["samples"] == 1001)
        st = hub.status()
        assert st["streams"] == 2 and st["out_of_order"] == 0 and st["duplicate"] == 0 and st["state"] == "receiving"
        assert "new sender" in st["last_restart"]
        time.sleep(RESTART_GAP_S)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # a bridge whose numbering restarts
            for k in range(300):
                s.sendto(encode_packet(12.0 + 0.002 * k, [k, 2.0], seq=k % 150), ("127.0.0.1", port))
                if k % 50 == 49:
                    time.sleep(0.002)
        wait_for(lambda: hub.status()["samples"] == 1301)
        assert hub.status()["streams"] == 4 and hub.status()["out_of_order"] == 0
        rec_id, _ = hub.stop_recording()
        parts = hub.last_parts
    finally:
        hub.close()
    assert len(parts) == 2 and parts[-1][0] == rec_id
    a, b = (store.get_recording(r) for r, _ in parts)
    np.testing.assert_array_equal(a.q[:, 0], np.arange(501))
    assert b.t[0] == pytest.approx(10.0) and b.q[0, 1] == 1.0 and b.q[-1, 1] == 2.0 and b.name == "two replays (2)"


def test_packets_arriving_and_all_refused_is_not_no_data(store: Store) -> None:
    hub = LiveHub(store, ("a", "b"), listen=("127.0.0.1", 0)).start()
    try:
        port = hub.sources[0].port
        send_udp(port, [encode_packet(0.002 * k, [0.0, 0.0]) for k in range(10)])
        wait_for(lambda: hub.status()["samples"] == 10)
        wait_for(lambda: hub.status()["state"] == "silent", timeout=5.0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            def refused_stream() -> bool:
                s.sendto(encode_packet(100.0, [0.0, 0.0, 0.0]), ("127.0.0.1", port))  # 3 joints for 2
                time.sleep(0.02)
                return hub.status()["state"] == "refusing"
            wait_for(refused_stream, timeout=10.0)
        st = hub.status()
        assert st["by_reason"]["wrong_joints"] > 0 and "expected 2" in st["last_error"]
    finally:
        hub.close()


def _stroke(kind: str, m: int, rng: np.random.Generator, n_joints: int) -> np.ndarray:
    """A movement of ``m`` samples (displacement from its start pose, rad), of a given kind."""
    s = np.linspace(0.0, 1.0, m)
    amp = rng.uniform(0.3, 1.0, n_joints) * rng.choice([-1, 1], n_joints)
    if kind == "point":  # min-jerk point to point
        return (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None] * amp
    if kind == "out_and_back":  # away and back again: the speed touches 0 at the turn
        return (np.sin(np.pi * s) ** 2)[:, None] * amp
    # a backswing then a swing the other way: two stops inside
    return (np.sin(2 * np.pi * s) * np.sin(np.pi * s) ** 2)[:, None] * amp


@st.composite
def movements(draw: st.DrawFn) -> tuple[np.ndarray, float, list[tuple[int, int]], tuple[int, int] | None]:
    """A stream of arbitrary movements between rests, scaled to 3-5 rad/s peaks, maybe with a slow
    repositioning (peak 0.6 rad/s, over 0.5 rad/s min_speed) between two of them."""
    rate = draw(st.sampled_from([200.0, 250.0, 500.0]))
    n_joints = draw(st.integers(1, 7))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kinds = draw(st.lists(st.sampled_from(["point", "out_and_back", "backswing"]), min_size=1, max_size=4))
    slow_after = draw(st.integers(0, len(kinds) - 1)) if draw(st.booleans()) and len(kinds) > 1 else None
    pose = rng.uniform(-1, 1, n_joints)
    parts, where, slow, k = [np.tile(pose, (int(rng.uniform(1.2, 2.0) * rate), 1))], [], None, 0
    k = parts[0].shape[0]

    def add_rest(seconds: float) -> None:
        nonlocal k
        parts.append(np.tile(pose, (int(seconds * rate), 1)))
        k += parts[-1].shape[0]

    for i, kind in enumerate(kinds):
        m = int(draw(st.floats(0.3, 0.85)) * rate)
        d = _stroke(kind, m, rng, n_joints)
        speed = np.linalg.norm(np.gradient(d, 1.0 / rate, axis=0), axis=1).max()
        d *= draw(st.floats(3.0, 5.0)) / speed
        parts.append(pose + d)
        pose = pose + d[-1]
        where.append((k, k + m))
        k += m
        add_rest(rng.uniform(1.2, 2.0))
        if i == slow_after:
            m = int(2.0 * rate)
            d = _stroke("point", m, rng, n_joints)
            d *= 0.6 / np.linalg.norm(np.gradient(d, 1.0 / rate, axis=0), axis=1).max()
            parts.append(pose + d)
            pose = pose + d[-1]
            slow = (k, k + m)
            k += m
            add_rest(rng.uniform(1.2, 2.0))
    q = np.vstack(parts) + rng.normal(0.0, 3e-5, size=(k, n_joints))
    return q, rate, where, slow


@settings(max_examples=10, deadline=None)
@given(movements(), st.lists(st.integers(5, 400), min_size=1, max_size=10))
def test_online_equals_offline_and_every_window_holds_its_whole_movement(
        case: tuple[np.ndarray, float, list[tuple[int, int]], tuple[int, int] | None], sizes: list[int]) -> None:
    """Item 4: on identical samples online detection and `lsdp segment` give the same windows; each holds
    its whole movement (out-and-backs, backswings too), and a slow repositioning is not kept."""
    from app.data.recording import Recording

    q, rate, where, slow = case
    rec = Recording(t=np.arange(q.shape[0]) / rate, q=q, joint_names=tuple(f"j{i}" for i in range(q.shape[1])),
                    sample_rate=rate, source="arbitrary")
    seg = OnlineSegmenter(rate)
    k, i = 0, 0
    while k < q.shape[0]:
        seg.push(q[k : k + sizes[i % len(sizes)]])
        k, i = k + sizes[i % len(sizes)], i + 1
    seg.finish()
    online = seg.kept_windows(q.shape[0])
    assert online == [(m.start, m.stop) for m in find_movements(rec, len(online))]
    assert len(online) == len(where)
    for (a, b), (s, e) in zip(where, online, strict=True):
        assert s <= a and e >= b, ((a, b), (s, e))
    if slow is not None:
        assert not any(s <= slow[0] + 1 and e >= slow[1] - 1 for s, e in online)


def test_the_issues_out_and_back_is_kept_whole_live_and_offline(store: Store) -> None:
    """Item 4's example: a 1 s out-and-back at 2.000-2.998 s, sent without seq."""
    rate = 500.0
    t = np.arange(0, 5.0, 1 / rate)
    s = np.clip(t - 2.0, 0, 1)
    q = np.column_stack([0.8 * np.sin(np.pi * s) ** 2 * (j + 1) / 3 for j in range(3)])
    hub = LiveHub(store, ("a", "b", "c"), listen=None)
    r = hub.start_recording("out and back")
    for k in range(0, t.size, 7):
        r.add(t[k : k + 7], q[k : k + 7])
    rec_id, n = hub.stop_recording()
    (demo,) = store.list_demonstrations(rec_id)
    (m,) = find_movements(store.get_recording(rec_id), 1)
    assert (demo.start, demo.stop) == (m.start, m.stop) == (1000, 1500)


def test_memory_while_recording_stays_bounded(store: Store) -> None:
    """Item 14: over a long stream (3 × the detector's look-back), what the recorder holds does not grow:
    samples committed to the store leave memory (counted, and the traced allocations stay flat)."""
    import tracemalloc

    from app.data.movements import LOOKBACK_S
    from app.live.strip import STRIP_S

    rate, n_joints, chunk = 100.0, 7, 100
    rec, _ = moves_with_rests(6, n_joints=n_joints, rate=rate, seed=9, rest=4.0)
    period = rec.n_samples / rate
    laps = int(np.ceil(3 * LOOKBACK_S / period))
    hub = LiveHub(store, rec.joint_names, listen=None)
    r = hub.start_recording("long")
    held, traced = [], []
    tracemalloc.start()
    try:
        for lap in range(laps):
            t = rec.t + lap * period
            q = rec.q if lap % 2 == 0 else rec.q[::-1]  # back and forth: no jump between laps
            for k in range(0, rec.n_samples, chunk):
                hub._on_samples(t[k : k + chunk], q[k : k + chunk])  # noqa: SLF001 - what a source does
                hub._drain()  # noqa: SLF001 - what the processing thread does every 50 ms
                r.flush(force=k % (10 * chunk) == 0)
            det = r.segmenter._stream.detector  # noqa: SLF001
            held.append((r.retained_samples, det.kept_samples, hub.strip.size, len(r.candidates())))
            traced.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    total = laps * rec.n_samples
    later = (total - total // 3) * 8 * (n_joints + 1)  # bytes of the samples of the later laps
    assert r.n_samples == total and later > 5e5
    retained, kept, strip, _ = np.array(held).max(axis=0)
    assert retained <= 11 * chunk  # what was not flushed yet
    assert kept <= (LOOKBACK_S + 2 * period) * rate + 4096  # the detector's look-back, not the stream
    assert strip <= STRIP_S * rate + chunk
    assert held[-1][3] == 6 * laps  # every movement found (candidates are small and few)
    grown = traced[-1] - traced[len(traced) // 3]
    assert grown < 0.25 * later, (grown, later)  # flat: far less than the samples themselves
    rec_id, n = hub.stop_recording()
    assert store.get_recording(rec_id).n_samples == total and n == 6 * laps
