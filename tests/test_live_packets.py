"""The live packet format: validation and counting (app.live.packets, app.live.sources.Ingest)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.live.packets import MAX_BATCH, PacketValidator, Reject, encode_packet
from app.live.sources import Ingest

NAMES = ("a", "b", "c")


class Sink:
    def __init__(self) -> None:
        self.t: list[np.ndarray] = []
        self.q: list[np.ndarray] = []

    def __call__(self, t: np.ndarray, q: np.ndarray) -> None:
        self.t.append(t)
        self.q.append(q)

    @property
    def all_t(self) -> np.ndarray:
        return np.concatenate(self.t) if self.t else np.zeros(0)


def test_single_and_batch_keep_the_robots_time() -> None:
    v = PacketValidator(NAMES)
    s, extra = v.parse(b'{"t": 12.002, "q": [0.1, 0.2, 0.3]}')
    assert s is not None and extra == {}
    np.testing.assert_array_equal(s.t, [12.002])
    np.testing.assert_array_equal(s.q, [[0.1, 0.2, 0.3]])
    s, _ = v.parse(encode_packet([12.004, 12.006], [[1, 2, 3], [4, 5, 6]]))
    np.testing.assert_array_equal(s.t, [12.004, 12.006])
    assert s.q.shape == (2, 3) and s.q[1, 2] == 6.0


def test_names_are_matched_to_the_robot_in_any_order() -> None:
    v = PacketValidator(NAMES)
    s, _ = v.parse(encode_packet(1.0, [3.0, 1.0, 2.0], names=["c", "a", "b"]))
    np.testing.assert_array_equal(s.q, [[1.0, 2.0, 3.0]])
    with pytest.raises(Reject) as e:
        v.parse(encode_packet(2.0, [1.0, 2.0, 3.0], names=["a", "b", "x"]))
    assert e.value.reason == "wrong_joints" and "do not match" in e.value.detail


def test_first_packet_fixes_the_joint_count_without_a_robot() -> None:
    v = PacketValidator()
    v.parse(encode_packet(0.0, [1.0, 2.0]))
    with pytest.raises(Reject, match="3 joint values; expected 2"):
        v.parse(encode_packet(0.1, [1.0, 2.0, 3.0]))


BAD = [
    (b"\x00\xffnot json", "malformed", "not JSON"),
    (b"[1, 2, 3]", "malformed", "expected an object"),
    (b'{"t": 1.0}', "malformed", "no field 'q'"),
    (b'{"q": [1, 2, 3]}', "malformed", "no field 't'"),
    (b'{"t": "now", "q": [1, 2, 3]}', "malformed", "'t' is str"),
    (b'{"t": 1.0, "q": [1, 2]}', "wrong_joints", "2 joint values; expected 3"),
    (b'{"t": 1.0, "q": [1, "x", 3]}', "malformed", "numbers only"),
    (b'{"t": 1.0, "q": [1, NaN, 3]}', "malformed", "NaN or inf"),
    (b'{"t": Infinity, "q": [1, 2, 3]}', "malformed", "NaN or inf"),
    (b'{"t": [1.0, 1.0], "q": [[1, 2, 3], [1, 2, 3]]}', "malformed", "not strictly increasing"),
    (b'{"t": [1.0, 2.0], "q": [[1, 2, 3]]}', "malformed", "shape"),
    (b'{"t": 1.0, "q": [1, 2, 3], "seq": 1.5}', "malformed", "'seq' is float"),
    (b'{"t": 1.0, "q": [1, 2, 3], "names": "abc"}', "malformed", "list of strings"),
    (json.dumps({"t": list(range(MAX_BATCH + 1)), "q": [[0, 0, 0]] * (MAX_BATCH + 1)}).encode(), "malformed",
     "batch of"),
]


@pytest.mark.parametrize(("data", "reason", "detail"), BAD)
def test_malformed_packets_are_refused_with_a_reason(data: bytes, reason: str, detail: str) -> None:
    with pytest.raises(Reject) as e:
        PacketValidator(NAMES).parse(data)
    assert e.value.reason == reason
    assert detail in e.value.detail


def test_time_backwards_and_duplicates() -> None:
    v = PacketValidator(NAMES)
    v.parse(encode_packet(2.0, [0, 0, 0]))
    with pytest.raises(Reject) as e:
        v.parse(encode_packet(2.0, [0, 0, 0]))
    assert e.value.reason == "duplicate"
    with pytest.raises(Reject) as e:
        v.parse(encode_packet(1.0, [0, 0, 0]))
    assert e.value.reason == "out_of_order"
    # an overlapping batch keeps only its new samples and counts the others
    s, extra = v.parse(encode_packet([1.5, 2.0, 2.5, 3.0], np.zeros((4, 3))))
    np.testing.assert_array_equal(s.t, [2.5, 3.0])
    assert extra == {"duplicate": 1, "out_of_order": 1}


def test_sequence_numbers_count_drops_and_reordering() -> None:
    v = PacketValidator(NAMES)
    v.parse(encode_packet(0.0, [0, 0, 0], seq=10))
    _, extra = v.parse(encode_packet([0.1, 0.2], np.zeros((2, 3)), seq=11))
    assert extra == {}
    _, extra = v.parse(encode_packet(0.5, [0, 0, 0], seq=16))  # 13, 14, 15 lost
    assert extra == {"dropped": 3}
    with pytest.raises(Reject) as e:
        v.parse(encode_packet(0.5, [0, 0, 0], seq=16))  # the same packet again
    assert e.value.reason == "duplicate"
    with pytest.raises(Reject) as e:
        v.parse(encode_packet(0.4, [0, 0, 0], seq=14))  # delayed: behind in both
    assert e.value.reason == "out_of_order"


def test_ingest_counts_everything_and_only_good_samples_reach_the_sink() -> None:
    sink = Sink()
    ing = Ingest(sink, NAMES)
    good = [encode_packet(0.002 * k, [k, 0, 0], seq=k) for k in range(10)]
    stream = [good[0], b"garbage", good[1], good[1], good[3], b'{"t": 0.5, "q": [1, 2]}', good[2], good[4]]
    for p in stream:
        ing.feed(p)
    c = ing.counters.snapshot()
    assert c["packets"] == len(stream)
    assert c["samples"] == 4  # 0, 1, 3, 4
    assert c["malformed"] == 2 and c["duplicate"] == 1 and c["out_of_order"] == 1 and c["dropped"] == 1
    np.testing.assert_array_equal(sink.all_t, [0.0, 0.002, 0.006, 0.008])
    assert c["last_error"]


class ExplodingSink:
    def __call__(self, t: np.ndarray, q: np.ndarray) -> None:
        raise RuntimeError("disk full")


def test_a_failing_sink_is_counted_not_raised() -> None:
    ing = Ingest(ExplodingSink(), NAMES)
    assert ing.feed(encode_packet(0.0, [0, 0, 0])) == 0
    assert "disk full" in ing.counters.snapshot()["last_error"]


json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(["t", "q", "names", "seq", "x"]),
                                                                 inner, max_size=4),
    max_leaves=12,
)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.one_of(st.binary(max_size=60), json_values.map(lambda v: json.dumps(v).encode())), max_size=12))
def test_no_packet_can_raise_and_what_enters_is_clean(packets: list[bytes]) -> None:
    sink = Sink()
    ing = Ingest(sink, NAMES)
    for p in packets + [encode_packet(1e9, [0, 0, 0])]:
        ing.feed(p)
    t = sink.all_t
    assert np.isfinite(t).all() and (np.diff(t) > 0).all()
    for q in sink.q:
        assert q.shape[1] == 3 and np.isfinite(q).all()
    assert ing.counters.snapshot()["packets"] == len(packets) + 1


# -- a new stream (issue 24 item 1) and positional names (item 2) -------------------------------------
from app.live.packets import RESTART_GAP_S, positional_names  # noqa: E402


def _stream(v: PacketValidator, sender: object, t0: float, seq0: int | None, n: int, now: float) -> float:
    """Send ``n`` single-sample packets 2 ms apart; returns the receive clock after them."""
    for k in range(n):
        s, _ = v.parse(encode_packet(t0 + 0.002 * k, [k, 0, 0], seq=None if seq0 is None else seq0 + k),
                       sender, now=now)
        assert s is not None
        now += 0.002
    return now


def test_a_second_sender_after_the_first_is_a_new_stream() -> None:
    """`lsdp replay robot_14.txt` then `lsdp replay robot_15.txt`: same times, seq from 0 again."""
    v = PacketValidator(NAMES)
    now = _stream(v, ("127.0.0.1", 5001), 0.0, 0, 501, now=100.0)
    assert v.streams == 1
    # while the first one streams, another sender is refused (one sender at a time)
    with pytest.raises(Reject) as e:
        v.parse(encode_packet(0.0, [0, 0, 0], seq=0), ("127.0.0.1", 5002), now=now)
    assert e.value.reason == "other_sender"
    now = _stream(v, ("127.0.0.1", 5002), 0.0, 0, 500, now=now + RESTART_GAP_S + 1.0)
    assert v.streams == 2 and "new sender 127.0.0.1:5002" in v.last_restart


def test_a_restarted_bridge_seq_back_to_zero_while_the_clock_goes_on() -> None:
    v = PacketValidator(NAMES)
    now = _stream(v, ("10.0.0.2", 7000), 50.0, 0, 501, now=0.0)
    # no gap needed: a delayed packet is behind in both seq and time, this one is ahead in time
    s, extra = v.parse(encode_packet(51.5, [1, 2, 3], seq=0), ("10.0.0.2", 7000), now=now)
    assert s is not None and s.new_stream and extra == {} and v.streams == 2
    assert "seq went back to 0" in v.last_restart
    s, extra = v.parse(encode_packet(51.502, [1, 2, 3], seq=1), ("10.0.0.2", 7000), now=now + 0.002)
    assert s is not None and not s.new_stream and extra == {}


def test_a_restart_on_the_same_address_after_a_gap_but_not_within_it() -> None:
    v = PacketValidator(NAMES)
    now = _stream(v, None, 10.0, None, 100, now=0.0)
    with pytest.raises(Reject) as e:  # behind, right after the last sample: a delayed packet
        v.parse(encode_packet(10.05, [0, 0, 0]), None, now=now + 0.5 * RESTART_GAP_S)
    assert e.value.reason == "out_of_order"
    s, _ = v.parse(encode_packet(0.0, [0, 0, 0]), None, now=now + RESTART_GAP_S)
    assert s is not None and s.new_stream and v.streams == 2 and "restarted sender" in v.last_restart
    np.testing.assert_array_equal(s.t, [0.0])


def test_the_ingest_counts_the_streams() -> None:
    sink = Sink()
    ing = Ingest(sink, NAMES)
    for k in range(5):
        ing.feed(encode_packet(0.002 * k, [k, 0, 0], seq=k), ("h", 1))
    ing.validator._last_taken -= 2 * RESTART_GAP_S  # the first sender went quiet
    for k in range(5):
        ing.feed(encode_packet(0.002 * k, [k, 0, 0], seq=k), ("h", 2))
    c = ing.counters.snapshot()
    assert c["samples"] == 10 and c["streams"] == 2 and c["out_of_order"] == 0 and c["duplicate"] == 0
    assert "new sender h:2" in c["last_restart"]


@pytest.mark.parametrize("names", [["q1", "q2", "q3"], ["j0", "j1", "j2"], ["joint_1", "joint_2", "joint_3"]])
def test_names_that_only_number_the_columns_are_taken_by_position(names: list[str]) -> None:
    v = PacketValidator(NAMES)
    s, _ = v.parse(encode_packet(1.0, [1.0, 2.0, 3.0], names=names))
    np.testing.assert_array_equal(s.q, [[1.0, 2.0, 3.0]])
    s, _ = v.parse(encode_packet(1.1, [4.0, 5.0, 6.0], names=names))
    np.testing.assert_array_equal(s.q, [[4.0, 5.0, 6.0]])


@pytest.mark.parametrize("names", [["q1", "q3", "q2"], ["q2", "q3", "q4"], ["q1", "j2", "q3"], ["q1", "q2"]])
def test_names_that_are_neither_the_robots_nor_numbered_in_order_are_refused(names: list[str]) -> None:
    v = PacketValidator(NAMES)
    with pytest.raises(Reject) as e:
        v.parse(encode_packet(1.0, [1.0] * len(names), names=names))
    assert e.value.reason == "wrong_joints"


def test_positional_names() -> None:
    assert positional_names(["q1", "q2"]) and positional_names(["theta0", "theta1", "theta2"])
    assert not positional_names([]) and not positional_names(["q1", "q1"]) and not positional_names(["a", "b"])
    # robot names that happen to be numbered are still matched by name first
    v = PacketValidator(("j1", "j2", "j3"))
    s, _ = v.parse(encode_packet(1.0, [3.0, 2.0, 1.0], names=["j3", "j2", "j1"]))
    np.testing.assert_array_equal(s.q, [[1.0, 2.0, 3.0]])
