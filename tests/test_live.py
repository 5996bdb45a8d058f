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


def test_busy_port_is_a_clear_error(store: Store) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(LiveSourceError, match=f"127.0.0.1:{port}: cannot listen"):
            LiveHub(store, ("a",), listen=("127.0.0.1", port)).start()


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
