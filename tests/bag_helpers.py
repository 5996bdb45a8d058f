"""Writing JointState bags with rosbags' own writers (ROS 1, ROS 2 sqlite3 / MCAP, bare MCAP)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def write_joint_bag(path: Path, t: np.ndarray, q: np.ndarray, names: Sequence[str], *, kind: str = "mcap",
                    topic: str = "/joint_states", extra: dict[str, tuple[np.ndarray, np.ndarray, Sequence[str]]]
                    | None = None, zero_stamps: bool = False, other_topic: bool = False) -> Path:
    """Write ``q`` (N, n) at times ``t`` (N,) s as JointState messages.

    kind: "ros1" (a .bag file), "sqlite3" or "mcap" (ROS 2 bag folders), "bare-mcap" (the .mcap file
    inside the folder, moved out). ``extra`` adds messages on other (topic -> (t, q, names)) or the
    same topic (another publisher). ``other_topic`` adds a std_msgs/String topic.
    """
    from rosbags.typesys import Stores, get_typestore

    ros1 = kind == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    String = ts.types["std_msgs/msg/String"]
    empty = np.zeros(0)

    def msg(tk: float, qk: np.ndarray, nm: Sequence[str], k: int) -> bytes:
        sec = 0 if zero_stamps else int(np.floor(tk))
        nsec = 0 if zero_stamps else int(round((tk - np.floor(tk)) * 1e9))
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        hdr = Header(seq=k, stamp=Time(sec=sec, nanosec=nsec), frame_id="base") if ros1 else \
            Header(stamp=Time(sec=sec, nanosec=nsec), frame_id="base")
        m = JointState(header=hdr, name=list(nm), position=np.asarray(qk, dtype=float), velocity=empty,
                       effort=empty)
        return bytes(ts.serialize_ros1(m, JointState.__msgtype__) if ros1 else
                     ts.serialize_cdr(m, JointState.__msgtype__))

    streams = [(topic, t, q, names)] + [(tp, *v) for tp, v in (extra or {}).items()]
    events = sorted((float(tk), i, k) for i, (_, tt, _, _) in enumerate(streams) for k, tk in enumerate(tt))
    if ros1:
        from rosbags.rosbag1 import Writer

        out = path.with_suffix(".bag")
        writer = Writer(out)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        out = path
        writer = Writer(out, version=8, storage_plugin=StoragePlugin.MCAP if kind in ("mcap", "bare-mcap")
                        else StoragePlugin.SQLITE3)
    with writer:
        conns = {}
        for tp, *_ in streams:
            if tp not in conns:
                conns[tp] = writer.add_connection(tp, JointState.__msgtype__, typestore=ts)
        if other_topic:
            sconn = writer.add_connection("/chatter", String.__msgtype__, typestore=ts)
            data = ts.serialize_ros1(String(data="hi"), String.__msgtype__) if ros1 else \
                ts.serialize_cdr(String(data="hi"), String.__msgtype__)
            writer.write(sconn, 1, bytes(data))
        for tk, i, k in events:
            tp, tt, qq, nm = streams[i]
            writer.write(conns[tp], int(round(tk * 1e9)) + 5_000_000, msg(tk, qq[k], nm, k))
    if kind == "bare-mcap":
        (inner,) = out.glob("*.mcap")
        bare = path.parent / f"{path.name}.mcap"
        inner.rename(bare)
        return bare
    return out
