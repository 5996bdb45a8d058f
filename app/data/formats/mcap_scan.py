"""A lean scan of MCAP files: the raw messages of one topic, without a Python object per record.

``rosbags`` reads MCAP faithfully but spends tens of µs per message; a 10-minute
500 Hz bag has 300 000. This scan walks the records with ``struct.unpack_from``
(chunks decompressed whole with rosbags' own decompressors: none, lz4, zstd)
and returns the message payloads of the wanted topic and their log times,
in log-time order, as rosbags would. Anything it does not expect (another
magic, a truncated record, an unknown compression) returns None, and the
caller uses rosbags' reader instead.
"""

from __future__ import annotations

import struct
from pathlib import Path

__all__ = ["scan_topic"]

MAGIC = b"\x89MCAP0\r\n"
_CHANNEL, _MESSAGE, _CHUNK, _FOOTER, _DATA_END = 0x04, 0x05, 0x06, 0x02, 0x0F
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")


def _string(buf: bytes | memoryview, off: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, off)
    return bytes(buf[off + 4 : off + 4 + n]).decode(), off + 4 + n


def _decompress(kind: str, data: bytes, size: int) -> bytes | None:
    if kind == "":
        return data
    if kind == "lz4":
        from lz4.frame import decompress

        return decompress(data)
    if kind == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]
        except ImportError:
            try:
                from backports import zstd  # type: ignore[import-not-found, no-redef]
            except ImportError:
                return None
        return zstd.decompress(data)
    return None


def _walk(buf: bytes | memoryview, start: int, end: int, topic: str, channels: dict[int, str],
          out: list[tuple[int, int, bytes]], k: int) -> int | None:
    """Records in ``buf[start:end]``; appends (log_time, order, payload) of ``topic``. None on a surprise."""
    off = start
    while off + 9 <= end:
        op, length = _REC.unpack_from(buf, off)
        body = off + 9
        nxt = body + length
        if nxt > end:
            return None
        if op == _MESSAGE:
            cid, _seq, log_time, _pub = _MSG.unpack_from(buf, body)
            if channels.get(cid) == topic:
                out.append((log_time, k, bytes(buf[body + 22 : nxt])))
                k += 1
        elif op == _CHANNEL:
            (cid,) = _U16.unpack_from(buf, body)
            name, _ = _string(buf, body + 4)
            channels[cid] = name
        elif op == _CHUNK:
            size = _U64.unpack_from(buf, body + 16)[0]
            kind, p = _string(buf, body + 28)
            (rlen,) = _U64.unpack_from(buf, p)
            inner = _decompress(kind, bytes(buf[p + 8 : p + 8 + rlen]), size)
            if inner is None:
                return None
            got = _walk(inner, 0, len(inner), topic, channels, out, k)
            if got is None:
                return None
            k = got
        elif op in (_FOOTER, _DATA_END):
            break
        off = nxt
    return k


def scan_topic(files: list[Path], topic: str) -> tuple[list[bytes], list[int]] | None:
    """Payloads and log times (ns) of ``topic``'s messages in MCAP ``files``; None when not scannable."""
    rows: list[tuple[int, int, bytes]] = []
    k = 0
    for f in files:
        try:
            data = f.read_bytes()
        except OSError:
            return None
        if not data.startswith(MAGIC):
            return None
        channels: dict[int, str] = {}
        try:
            got = _walk(memoryview(data), len(MAGIC), len(data), topic, channels, rows, k)
        except (struct.error, UnicodeDecodeError, ValueError):
            return None
        if got is None:
            return None
        k = got
    rows.sort(key=lambda r: (r[0], r[1]))
    return [r[2] for r in rows], [r[0] for r in rows]
