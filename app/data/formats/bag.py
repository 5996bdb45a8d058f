"""ROS bags and MCAP files with ``sensor_msgs/msg/JointState``, read with ``rosbags`` (no ROS needed).

Accepted: a ROS 1 ``.bag`` file, a ROS 2 bag folder (``metadata.yaml`` with
sqlite3 ``.db3`` or ``.mcap`` storage), a bare ``.mcap`` or ``.db3`` file.

* **Topic**: ``topic``, else the only JointState topic, else
  ``/joint_states``; anything else is an error that lists the topics.
* **Joints** are matched by name: with ``joint_names`` (the robot's joints)
  the columns are those joints, in that order, whatever order or extra
  joints the messages carry; joints the robot lacks (a gripper's fingers)
  are dropped and the notes name them. ``joint_map`` renames the bag's
  joints first (``{"bag_name": "robot_name"}``, the one meaning of
  ``--joint-map``, :mod:`app.robots.joint_map`). Messages on the topic that
  do not carry the joints (another publisher on the same topic, e.g. a
  gripper) are left out and the notes say how many. Without ``joint_names``
  (``--robot none``) the columns are the joints of the first message, or,
  with a ``joint_map``, only the joints it names (in its order; the others
  dropped with a note).
* **Continuous joints** (``continuous``: names, e.g. a URDF's continuous
  joints) are unwrapped (a jump of more than π between messages is a
  wrap-around of ±π, not a movement), and never refused for winding beyond
  four turns.
* **Time** is the header stamp of each message, stored relative to the first
  message (``t[0] = 0``, exact to the nanosecond: an epoch stamp of 1.7e9 s
  as a float would keep only 2.4e-7 s); the first stamp is kept in
  :attr:`Recording.time_origin_ns` and in the notes (ns since the epoch).
  Messages with unset stamps (all zero) fall back to the bag's receive time, noted. Exact
  repeats (same stamp, same positions) are dropped, noted; a stamp going
  backwards is an error naming the message. Jittery stamps are resampled onto
  a uniform grid as for every format (:mod:`app.data.formats.timeaxis`).

Speed: messages of one layout (same length, same joint names: the normal
case) are decoded together with numpy from their bytes, at the offsets of the
stamp and positions found by ``rosbags``' deserializer in one of them and
checked against it on a sample of the others; other messages are deserialised
one by one.
"""

from __future__ import annotations

import os
import struct
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.data.formats.common import FloatArray, RecordingError, unwrap_continuous
from app.data.formats.timeaxis import _uniform
from app.data.recording import Recording

__all__ = ["JOINT_STATE", "BAG_SUFFIXES", "is_bag", "read_bag", "read_bag_bytes", "steady_rate"]

JOINT_STATE = "sensor_msgs/msg/JointState"
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
DEFAULT_TOPIC = "/joint_states"
#: messages of a fast-decoded layout that are checked against the deserializer
_CHECKS = 64


def is_bag(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a bag: a ``.bag``/``.mcap``/``.db3`` file or a folder with ``metadata.yaml``."""
    p = Path(path)
    if p.suffix.lower() in BAG_SUFFIXES:
        return True
    return p.is_dir() and (p / "metadata.yaml").is_file()


def read_bag(
    path: str | os.PathLike[str],
    *,
    topic: str | None = None,
    joint_names: Sequence[str] | None = None,
    joint_map: Mapping[str, str] | None = None,
    n_joints: int | None = None,
    rate: float | None = None,
    label: str | None = None,
    continuous: Sequence[str] = (),
) -> Recording:
    """Read the JointState messages of a bag as a recording.

    Parameters
    ----------
    path : str or path-like
        ``.bag`` file, ROS 2 bag folder, ``.mcap`` or ``.db3`` file.
    topic : str, optional
        The JointState topic (see the module docstring for the default).
    joint_names : sequence of str, optional
        The robot's joints: the columns, matched by name.
    joint_map : mapping, optional
        Bag joint name -> robot joint name, applied before matching.
    n_joints : int, optional
        The robot's joint count (checked when ``joint_names`` is not given).
    rate : float, optional
        Target rate (Hz) of the uniform grid; default the median rate.
    label : str, optional
        Name used in messages and as ``source`` (default: ``path``).
    continuous : sequence of str
        Joints (names after ``joint_map``) without position limits: unwrapped.

    Returns
    -------
    Recording
        ``t`` (N,) s from the first header stamp, ``q`` (N, n) rad
        (``position``), ``time_origin_ns`` the first stamp.

    Raises
    ------
    RecordingError
        Not a readable bag, no such topic, no JointState messages, joints that
        do not match, time going backwards.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError

    p = Path(path)
    where = label or str(path)
    if not p.exists():
        raise RecordingError(f"{where}: no such file or folder")
    try:
        with AnyReader([p]) as reader:
            conns = _topic_connections(where, reader, topic)
            scanned = _scan_mcap(p, conns[0].topic)
            if scanned is not None:
                raw, bag_ns = scanned
            else:
                raw, bag_ns = [], []
                for _conn, ns, data in reader.messages(connections=conns):
                    raw.append(bytes(data))
                    bag_ns.append(ns)
            if not raw:
                raise RecordingError(f"{where}: topic {conns[0].topic!r} has no messages")
            msgtype = conns[0].msgtype

            def deserialize(b: bytes) -> Any:
                return reader.deserialize(b, msgtype)

            t, blocks, notes = _decode(where, raw, np.asarray(bag_ns, dtype=np.int64), deserialize)
    except RecordingError:
        raise
    except (AnyReaderError, OSError, ValueError, KeyError, struct.error, AssertionError, IndexError) as exc:
        raise RecordingError(f"{where}: not a readable ROS bag ({type(exc).__name__}: {exc}); expected a ROS 1 "
                             ".bag, a ROS 2 bag folder or an .mcap/.db3 file with sensor_msgs/msg/JointState") \
            from None
    return _recording(where, p, t, blocks, notes, joint_names=joint_names, joint_map=joint_map,
                      n_joints=n_joints, rate=rate, continuous=continuous)


def _scan_mcap(p: Path, topic: str) -> tuple[list[bytes], list[int]] | None:
    """MCAP storage (a bare file or a ROS 2 folder of them) through the lean scan; None otherwise."""
    from app.data.formats.mcap_scan import scan_topic

    if p.is_dir():
        files = sorted(p.glob("*.mcap"))
        if not files or any(p.glob("*.db3")):
            return None
    elif p.suffix.lower() == ".mcap":
        files = [p]
    else:
        return None
    return scan_topic(files, topic)


def read_bag_bytes(name: str, data: bytes, **kwargs: Any) -> Recording:
    """A single-file bag (``.bag``, ``.mcap``, ``.db3``) from memory (an upload), via a temporary file.

    Keyword arguments are those of :func:`read_bag`.
    """
    suffix = Path(name).suffix.lower()
    if suffix not in BAG_SUFFIXES:
        raise RecordingError(f"{name}: not a bag file name; expected {', '.join(BAG_SUFFIXES)}")
    with tempfile.TemporaryDirectory(prefix="lsdp-bag-") as tmp:
        f = Path(tmp) / f"upload{suffix}"
        f.write_bytes(data)
        return read_bag(f, label=name, **kwargs)


# --------------------------------------------------------------------------- topics


def _topic_connections(where: str, reader: Any, topic: str | None) -> list[Any]:
    conns = reader.connections
    by_topic: dict[str, list[Any]] = {}
    for c in conns:
        by_topic.setdefault(c.topic, []).append(c)
    listing = ", ".join(f"{t} ({cs[0].msgtype})" for t, cs in sorted(by_topic.items())) or "none"
    if topic is None:
        js = sorted(t for t, cs in by_topic.items() if cs[0].msgtype == JOINT_STATE)
        if len(js) == 1:
            topic = js[0]
        elif DEFAULT_TOPIC in js:
            topic = DEFAULT_TOPIC
        elif not js:
            raise RecordingError(f"{where}: no {JOINT_STATE} topic; topics: {listing}")
        else:
            raise RecordingError(f"{where}: several {JOINT_STATE} topics ({', '.join(js)}) and none is "
                                 f"{DEFAULT_TOPIC}; choose one with --topic")
    if topic not in by_topic:
        raise RecordingError(f"{where}: no topic {topic!r}; topics: {listing}")
    chosen = by_topic[topic]
    if chosen[0].msgtype != JOINT_STATE:
        raise RecordingError(f"{where}: topic {topic!r} carries {chosen[0].msgtype}; expected {JOINT_STATE}")
    return chosen


# --------------------------------------------------------------------------- decoding


Block = tuple[np.ndarray, FloatArray, tuple[str, ...]]  # (message indices, positions (k, n), joint names)


def _decode(where: str, raw: list[bytes], bag_ns: np.ndarray, deserialize: Any
            ) -> tuple[np.ndarray, list[Block], list[str]]:
    """Header stamps (M,) ns, the positions as blocks of messages of one layout, and notes.

    Messages of one length are decoded in bulk where the layout allows it,
    the others one by one.
    """
    m = len(raw)
    lengths = np.fromiter((len(b) for b in raw), dtype=np.int64, count=m)
    t = np.zeros(m, dtype=np.int64)  # header stamps, ns
    blocks: list[Block] = []
    for length in np.unique(lengths):
        idx = np.flatnonzero(lengths == length)
        got = _decode_group(raw, idx, deserialize)
        if got is not None:
            t[idx], q, nm = got
            blocks.append((idx, q, nm))
            continue
        for k in idx:
            try:
                msg = deserialize(raw[k])
            except Exception as exc:  # noqa: BLE001 - a corrupt message names itself
                raise RecordingError(f"{where}: message {k + 1} cannot be decoded ({exc})") from None
            t[k] = _stamp(msg)
            pos = np.asarray(msg.position, dtype=float)
            if pos.size != len(msg.name):
                raise RecordingError(f"{where}: message {k + 1} has {pos.size} positions for {len(msg.name)} "
                                     "joint names; expected one position per joint")
            blocks.append((np.array([k]), pos[None, :], tuple(msg.name)))
    notes: list[str] = []
    if not np.any(t):
        t = bag_ns.copy()
        notes.append("header stamps are unset (zero): used the bag's receive times as the time axis")
    return t, blocks, notes


def _stamp(msg: Any) -> int:
    """The header stamp in ns."""
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _decode_group(raw: list[bytes], idx: np.ndarray, deserialize: Any
                  ) -> tuple[np.ndarray, FloatArray, tuple[str, ...]] | None:
    """Decode messages ``idx`` (all of one length) from their bytes: (stamps ns, positions, names),
    or None when the layout does not allow it."""
    layout = None
    for j in np.unique(np.linspace(0, idx.size - 1, min(5, idx.size)).astype(int)):
        layout = _layout(raw[int(idx[j])], deserialize)
        if layout is not None:
            break
    if layout is None:
        return None
    stamp_off, pos_off, name_lo, name_hi, nm = layout
    n = len(nm)
    first = raw[int(idx[0])]
    block = np.frombuffer(b"".join(raw[int(k)] for k in idx), dtype=np.uint8).reshape(idx.size, len(first))
    if not (block[:, name_lo:name_hi] == block[0, name_lo:name_hi]).all():
        return None  # names differ inside the group
    secs = block[:, stamp_off : stamp_off + 4].copy().view("<u4").ravel().astype(np.int64)
    nsecs = block[:, stamp_off + 4 : stamp_off + 8].copy().view("<u4").ravel().astype(np.int64)
    q = block[:, pos_off : pos_off + 8 * n].copy().view("<f8").reshape(idx.size, n)
    times = secs * 1_000_000_000 + nsecs
    # check the layout against the deserializer on a sample of the group
    for j in np.unique(np.linspace(0, idx.size - 1, min(_CHECKS, idx.size)).astype(int)):
        try:
            mj = deserialize(raw[int(idx[j])])
        except Exception:  # noqa: BLE001
            return None
        if tuple(mj.name) != nm or _stamp(mj) != times[j] or not np.array_equal(
                np.asarray(mj.position, dtype=float), q[j], equal_nan=True):
            return None
    return times, q, nm


def steady_rate(t: FloatArray) -> float | None:
    """The sample rate (Hz) of time stamps ``t`` (N,) s that are uniform up to jitter, else None.

    ``(N - 1) / span`` rounded to 6 significant digits: far more precise than
    the median step when stamps are quantised (float seconds since 1970 have
    ~0.2 µs steps; bag stamps are in ns). None when a step is more than 1 % off
    the median (gaps, irregular sampling): the median rule applies then.
    """
    dt = np.diff(t)
    med = float(np.median(dt))
    if med <= 0 or np.max(np.abs(dt - med)) > 0.01 * med:
        return None
    r = (t.size - 1) / float(t[-1] - t[0])
    return float(f"{r:.6g}")


def _layout(data: bytes, deserialize: Any) -> tuple[int, int, int, int, tuple[str, ...]] | None:
    """Byte offsets (stamp, positions, names span) in one message, or None when they are not unambiguous."""
    try:
        msg = deserialize(data)
    except Exception:  # noqa: BLE001 - the slow path reports it
        return None
    p0 = np.asarray(msg.position, dtype="<f8")
    nm = tuple(msg.name)
    st = msg.header.stamp
    if p0.size == 0 or len(nm) != p0.size or st.sec < 0:
        return None
    stamp = struct.pack("<II", int(st.sec), int(st.nanosec))
    stamp_off = data.find(stamp)
    if stamp_off < 0 or data.find(stamp, stamp_off + 1) >= 0:
        return None
    pos_off = _find_array(data, p0)
    name_lo, name_hi = _names_span(data, nm)
    if pos_off < 0 or name_lo < 0:
        return None
    return stamp_off, pos_off, name_lo, name_hi, nm


def _find_array(data: bytes, values: np.ndarray) -> int:
    """Byte offset of ``values`` (float64 LE) in ``data``, -1 when not found or ambiguous."""
    pattern = values.astype("<f8").tobytes()
    off = data.find(pattern)
    if off < 0 or data.find(pattern, off + 1) >= 0:
        return -1
    return off


def _names_span(data: bytes, nm: tuple[str, ...]) -> tuple[int, int]:
    """[lo, hi) of the bytes holding the joint names (from the first name to the end of the last)."""
    first = data.find(nm[0].encode())
    if first < 0:
        return -1, -1
    last = data.find(nm[-1].encode(), first)
    if last < 0:
        return -1, -1
    return max(0, first - 4), last + len(nm[-1].encode())


# --------------------------------------------------------------------------- columns and time


def _recording(where: str, p: Path, t_ns: np.ndarray, blocks: list[Block], notes: list[str], *,
               joint_names: Sequence[str] | None, joint_map: Mapping[str, str] | None,
               n_joints: int | None, rate: float | None, continuous: Sequence[str] = ()) -> Recording:
    mapping = dict(joint_map or {})
    m = t_ns.size
    groups: dict[tuple[str, ...], list[Block]] = {}
    for blk in blocks:
        groups.setdefault(blk[2], []).append(blk)
    wanted = tuple(joint_names) if joint_names is not None else None
    first_names = min(blocks, key=lambda b: int(b[0][0]))[2]
    if wanted is None and mapping:  # --robot none with a joint map: the map picks and names the columns
        wanted = tuple(mapping[x] for x in first_names if x in mapping)
        if not wanted:
            raise RecordingError(f"{where}: the joint map names none of the bag's joints {list(first_names)}; "
                                 "expected --joint-map 'bag_name=new_name,...' with names from the bag")
    if wanted is None:
        wanted = tuple(first_names)
        if n_joints is not None and len(wanted) != n_joints:
            raise RecordingError(f"{where}: the messages carry {len(wanted)} joints {list(first_names)}; "
                                 f"expected {n_joints} for the robot")
    dropped = [x for x in first_names if mapping.get(x, x) not in wanted]
    if dropped:
        notes.append(f"dropped joint(s) {', '.join(dropped)}: not joints of "
                     + ("the robot" if joint_names is not None else "the joint map"))
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    skipped = 0
    for nm, blks in groups.items():
        renamed = [mapping.get(x, x) for x in nm]
        if not set(wanted) <= set(renamed):
            skipped += sum(b[0].size for b in blks)
            continue
        order = [renamed.index(x) for x in wanted]
        rows.extend(b[0] for b in blks)
        cols.extend(b[1][:, order] for b in blks)
    if not rows:
        have = sorted({x for nm in groups for x in nm})
        renamed_all = {mapping.get(x, x) for nm in groups for x in nm}
        missing = [x for x in wanted if x not in renamed_all]
        raise RecordingError(f"{where}: no message carries the joints {list(wanted)} (missing: "
                             f"{', '.join(missing) or 'none, but never all in one message'}); the bag has {have}; "
                             "match them with --joint-map 'bag_name=robot_joint,...', or take the bag's "
                             "joints as they are with --robot none")
    if skipped:
        notes.append(f"left out {skipped} message(s) on the topic without the joints {list(wanted)}")
    idx = np.concatenate(rows)
    q = np.empty((m, len(wanted)))
    q[idx] = np.concatenate(cols)
    keep = np.zeros(m, dtype=bool)
    keep[idx] = True
    ns, q = t_ns[keep], q[keep]
    msg_no = np.flatnonzero(keep) + 1
    if not np.isfinite(q).all():
        k = int(np.flatnonzero(~np.isfinite(q).all(axis=1))[0])
        raise RecordingError(f"{where}: message {msg_no[k]}: NaN or inf in the positions; expected finite numbers")
    t0 = int(ns[0])
    t = (ns - t0).astype(float) * 1e-9  # relative: exact to the ns, whatever the epoch
    q, note = unwrap_continuous(q, wanted, continuous)
    if note:
        notes.append(note)
    dt = np.diff(t)
    same = np.flatnonzero((dt == 0) & (q[1:] == q[:-1]).all(axis=1))
    if same.size:
        t, q, msg_no = (np.delete(a, same + 1, axis=0) for a in (t, q, msg_no))
        notes.append(f"dropped {same.size} repeated message(s) (same stamp and positions)")
        dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise RecordingError(f"{where}: message {msg_no[k]}: stamp {t0 * 1e-9 + t[k]:.9f} s is not after the "
                             f"previous message's {t0 * 1e-9 + t[k - 1]:.9f} s; expected increasing header stamps")
    if t.size < 2:
        raise RecordingError(f"{where}: only {t.size} JointState message with the joints; need at least 2")
    tt, qq, grid_notes, r = _uniform(where, t, q, rate if rate is not None else steady_rate(t))
    notes.extend(grid_notes)
    if t0 != 0:
        notes.append(f"epoch of t = 0 (the first message's stamp): {t0 // 10**9}.{t0 % 10**9:09d} s "
                     f"(time_origin_ns {t0}); times are relative to it")
    return Recording(t=tt, q=np.ascontiguousarray(qq, dtype=float), joint_names=tuple(wanted),
                     sample_rate=float(r), source=where, name=p.stem if p.suffix else p.name, notes=tuple(notes),
                     time_origin_ns=t0)
