"""Live joint-state sources: UDP datagrams and a ZeroMQ SUB socket, one JSON packet each.

Both run a daemon thread that hands every packet to an :class:`Ingest`, which
validates it (:mod:`app.live.packets`), counts it (:mod:`app.live.counters`)
and passes the samples taken to a sink. Nothing a sender does can raise out
of a source thread or stop it; only :meth:`Source.stop` does.
"""

from __future__ import annotations

import errno
import logging
import select
import socket
import threading
from collections.abc import Callable, Hashable, Sequence

import numpy as np
from numpy.typing import NDArray

from app.live.counters import Counters
from app.live.packets import PacketValidator, Reject

__all__ = ["Ingest", "Source", "UdpSource", "ZmqSource", "parse_hostport", "LiveSourceError"]

log = logging.getLogger(__name__)

Sink = Callable[[NDArray[np.float64], NDArray[np.float64]], None]

#: how often (s) a source thread looks whether it should stop
POLL_S = 0.2
#: receive buffer asked of the OS for the UDP socket (bytes): ~8 s of 500 Hz packets
UDP_RCVBUF = 4 * 1024 * 1024
#: after a packet, wait this long (s) and take everything that arrived meanwhile in one go: one wake-up
#: per 10 ms instead of one per packet (a fifth of the CPU at 500 Hz), at most 10 ms added latency
COALESCE_S = 0.01
#: most packets taken in one go
BATCH = 1000


class LiveSourceError(ValueError):
    """A source that cannot start (bad address, port in use); the message says which."""


class Ingest:
    """Validates packets from any number of sources into one stream of samples.

    Parameters
    ----------
    sink : callable
        ``sink(t, q)`` with ``t`` (m,) s and ``q`` (m, n) rad, called from a
        source thread for each packet's accepted samples; it must be quick.
    joint_names : sequence of str, optional
        The robot's joint names (see :class:`~app.live.packets.PacketValidator`).
    """

    def __init__(self, sink: Sink, joint_names: Sequence[str] | None = None) -> None:
        self.sink = sink
        self.validator = PacketValidator(joint_names)
        self.counters = Counters()
        self._lock = threading.Lock()

    def feed(self, data: bytes, sender: Hashable | None = None) -> int:
        """Take one packet from ``sender`` (a UDP address, or None); returns the number of samples
        accepted. Never raises."""
        self.counters.packet()
        try:
            with self._lock:
                samples, extra = self.validator.parse(data, sender)
                if samples is not None:
                    if samples.new_stream:
                        self.counters.new_stream(self.validator.streams, self.validator.last_restart)
                    self.sink(samples.t, samples.q)
        except Reject as exc:
            self.counters.refused(exc.reason, exc.detail)
            return 0
        except Exception as exc:  # noqa: BLE001 - a sender must never stop the server
            log.exception("live packet handling failed")
            self.counters.refused("malformed", f"{type(exc).__name__}: {exc}")
            return 0
        n = 0 if samples is None else int(samples.t.size)
        self.counters.took(n, extra)
        return n


class Source:
    """A receiving thread; subclasses open the socket and receive one packet."""

    kind = "source"

    def __init__(self, ingest: Ingest) -> None:
        self.ingest = ingest
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.state = "off"
        self.error = ""

    @property
    def address(self) -> str:  # pragma: no cover - overridden
        return ""

    def start(self) -> Source:
        """Open the socket (raises :class:`LiveSourceError`) and start receiving."""
        self._open()
        self.state = "listening"
        self._thread = threading.Thread(target=self._loop, name=f"lsdp-live-{self.kind}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop receiving and close the socket (waits for the thread)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._close()
        self.state = "off"

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                packets = self._receive()
            except Exception as exc:  # noqa: BLE001 - keep the source alive
                if self._stop.is_set():
                    break
                self.error = f"{type(exc).__name__}: {exc}"
                log.warning("live %s: %s", self.kind, self.error)
                self._stop.wait(POLL_S)
                continue
            for data, sender in packets:
                self.ingest.feed(data, sender)
            if packets:
                self._stop.wait(COALESCE_S)

    def _open(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def _receive(self) -> list[tuple[bytes, Hashable | None]]:  # pragma: no cover - overridden
        """Wait up to POLL_S for packets; return all that are there (at most BATCH), with their senders."""
        raise NotImplementedError

    def _close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError


def parse_hostport(text: str, *, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``HOST:PORT`` (or ``udp://HOST:PORT``, or ``:PORT``) as (host, port).

    Raises
    ------
    LiveSourceError
        When it is not of that form or the port is outside 0..65535.
    """
    s = text.strip()
    if s.startswith("udp://"):
        s = s[len("udp://"):]
    host, sep, port = s.rpartition(":")
    if not sep:
        raise LiveSourceError(f"{text!r}: expected HOST:PORT, e.g. 127.0.0.1:9870")
    host = host.strip("[]") or default_host
    try:
        p = int(port)
    except ValueError:
        raise LiveSourceError(f"{text!r}: port {port!r} is not a number; expected HOST:PORT") from None
    if not 0 <= p <= 65535:
        raise LiveSourceError(f"{text!r}: port {p} outside 0-65535")
    return host, p


class UdpSource(Source):
    """Receives one JSON packet per UDP datagram on ``host:port``.

    Parameters
    ----------
    ingest : Ingest
    host : str, default "127.0.0.1"
    port : int, default 9870 (0: a free port, see :attr:`port`)
    """

    kind = "udp"

    def __init__(self, ingest: Ingest, host: str = "127.0.0.1", port: int = 9870) -> None:
        super().__init__(ingest)
        self.host = host
        self.port = int(port)
        self._sock: socket.socket | None = None

    @property
    def address(self) -> str:
        return f"udp://{self.host}:{self.port}"

    def _open(self) -> None:
        try:
            infos = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise LiveSourceError(f"--listen {self.host}:{self.port}: unknown host ({exc.strerror})") from None
        family, _, _, _, addr = infos[0]
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF)
            sock.bind(addr)
        except OSError as exc:
            sock.close()
            taken = exc.errno in (errno.EADDRINUSE, errno.EACCES)
            raise LiveSourceError(
                f"--listen {self.host}:{self.port}: cannot listen ({exc.strerror or exc})"
                + ("; the port is taken, maybe by another lsdp serve" if taken else "")
                + f"; live capture is off: start with --listen {self.host}:PORT (another port, e.g. "
                  f"{self.host}:{self.port + 1 if 0 < self.port < 65535 else 9871}; point the sender there) or "
                  "--listen none") from None
        sock.setblocking(False)
        self.port = int(sock.getsockname()[1])
        self._sock = sock

    def _receive(self) -> list[tuple[bytes, Hashable | None]]:
        sock = self._sock
        assert sock is not None
        ready, _, _ = select.select([sock], [], [], POLL_S)
        out: list[tuple[bytes, Hashable | None]] = []
        while ready and len(out) < BATCH:
            try:
                data, addr = sock.recvfrom(65536)
            except BlockingIOError:
                break
            out.append((data, addr[:2]))
        return out

    def _close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class ZmqSource(Source):
    """Subscribes to a ZeroMQ PUB socket at ``url`` (``tcp://HOST:PORT``); one JSON packet a message.

    A multipart message (topic, payload) is read by its last frame, so
    publishers that prefix a topic work unchanged.
    """

    kind = "zmq"

    def __init__(self, ingest: Ingest, url: str) -> None:
        super().__init__(ingest)
        if not url.startswith(("tcp://", "ipc://", "inproc://")):  # a typo, not a busy port: refused at once
            raise LiveSourceError(f"--zmq {url}: expected tcp://HOST:PORT")
        self.url = url
        self._sock: object | None = None
        self._poller: object | None = None

    @property
    def address(self) -> str:
        return self.url

    def _open(self) -> None:
        import zmq

        sock = zmq.Context.instance().socket(zmq.SUB)
        sock.setsockopt(zmq.SUBSCRIBE, b"")
        sock.setsockopt(zmq.RCVHWM, 100_000)
        sock.setsockopt(zmq.LINGER, 0)
        try:
            sock.connect(self.url)
        except zmq.ZMQError as exc:
            sock.close()
            raise LiveSourceError(f"--zmq {self.url}: cannot connect ({exc})") from None
        poller = zmq.Poller()
        poller.register(sock, zmq.POLLIN)
        self._sock, self._poller = sock, poller

    def _receive(self) -> list[tuple[bytes, Hashable | None]]:
        import zmq

        assert self._sock is not None and self._poller is not None
        if not dict(self._poller.poll(int(POLL_S * 1000))):  # type: ignore[attr-defined]
            return []
        out: list[tuple[bytes, Hashable | None]] = []
        while len(out) < BATCH:
            try:
                frames = self._sock.recv_multipart(zmq.NOBLOCK)  # type: ignore[attr-defined]
            except zmq.Again:
                break
            if frames:
                out.append((frames[-1], None))  # a SUB socket does not say which publisher sent it
        return out

    def _close(self) -> None:
        if self._sock is not None:
            self._sock.close(linger=0)  # type: ignore[attr-defined]
            self._sock = None
