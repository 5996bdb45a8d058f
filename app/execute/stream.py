"""Streaming a primitive to a robot over UDP: checks, approach, 500 Hz setpoints, hold, stop.

:func:`prepare_run` does everything that can refuse before any motion (the
limit and collision check, the speed, the record path, the robot's first
state within 2 s, its joint names, the approach within the limits) and
returns a :class:`Run`; :meth:`Run.execute` streams. ``lsdp run`` and the
dashboard's Execute tab both call these two.

While streaming, each 2 ms tick reads the robot's states, sends one setpoint
(:mod:`app.execute.protocol`) and records one row. A stop request (Ctrl-C,
Stop, the browser tab closing) or a robot that stops answering for
``lost_timeout_s`` switches to a jerk-limited stop to rest from the last
command (ruckig), after which the run ends.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.execute.motion import MotionLimits, Segment, motion_limits, plan_stop
from app.execute.plan import PHASES, ExecutionPlan, check_speed, plan_execution
from app.execute.protocol import State, StateParser, encode_setpoint
from app.execute.record import RecordWriter
from app.execute.ticker import REALTIME_SPIN_S, Ticker, request_realtime

__all__ = ["RunOptions", "RunRefused", "RunResult", "Run", "prepare_run", "HELLO"]

FloatArray = NDArray[np.float64]

#: the packet that asks a robot bridge for states without commanding anything
HELLO = b'{"hello":true}'


class RunRefused(ValueError):
    """The run was refused before any motion; the message names the check and what failed."""


@dataclass(frozen=True)
class RunOptions:
    """How to run a primitive.

    Attributes
    ----------
    speed : float
        Time scaling S in (0, 1].
    demo : int
        Which demonstration of a cLSDP primitive.
    record : Path or None
        CSV to write (``t,phase,<joint>_cmd…,<joint>…``).
    rate_hz : float
        Setpoint rate, Hz.
    first_state_s : float
        How long to wait for the robot's first state, s.
    lost_timeout_s : float
        No state for this long while moving → stop, s.
    hold_s : float
        How long to hold the end pose before the run ends, s.
    check : bool
        Make the limit and collision check (off only for tests of the protocol).
    collisions : bool
        Include the collision check.
    realtime : bool
        Ask for SCHED_FIFO for the streaming thread (:func:`~app.execute.ticker.request_realtime`);
        when granted the ticker spins only the last 0.06 ms of each tick.
    """

    speed: float = 1.0
    demo: int = 0
    record: Path | None = None
    rate_hz: float = 500.0
    first_state_s: float = 2.0
    lost_timeout_s: float = 0.1
    hold_s: float = 0.3
    check: bool = True
    collisions: bool = True
    realtime: bool = False


@dataclass
class RunResult:
    """What happened: ``status`` ∈ done, stopped, lost; rows per tick (robot joint order).

    Attributes
    ----------
    status : str
    message : str
    t : (K,) s from the first setpoint
    phase : (K,) int, index into PHASES
    q_cmd, qd_cmd : (K, n) rad, rad/s
    q : (K, n) measured rad (NaN before the first state)
    effort : (K, n) N·m as the robot reports it (NaN when it does not)
    send_times : (K,) perf_counter of each setpoint's send, s
    refused : dict of str to int
        State packets refused by reason.
    skipped_ticks : int
    cpu_s, wall_s : float
        Process CPU time and wall time of the streaming loop, s.
    joint_names : tuple of str
    """

    status: str
    message: str
    t: FloatArray
    phase: NDArray[np.int8]
    q_cmd: FloatArray
    qd_cmd: FloatArray
    q: FloatArray
    effort: FloatArray
    send_times: FloatArray
    refused: dict[str, int] = field(default_factory=dict)
    skipped_ticks: int = 0
    cpu_s: float = 0.0
    wall_s: float = 0.0
    joint_names: tuple[str, ...] = ()
    realtime: bool = False

    @property
    def exit_code(self) -> int:
        """0 done, 130 stopped on request, 1 robot lost."""
        return {"done": 0, "stopped": 130}.get(self.status, 1)


class _Link:
    """The UDP socket to one robot, and its latest state."""

    def __init__(self, host: str, port: int, names: tuple[str, ...]) -> None:
        try:
            info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as exc:
            raise RunRefused(f"udp://{host}:{port}: unknown host ({exc.strerror})") from None
        self.where = f"udp://{host}:{port}"
        self.sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self.sock.connect(info[4])
        self.sock.setblocking(False)
        self.parser = StateParser(names)
        self.latest: State | None = None
        self.received_at: float | None = None

    def poll(self) -> bool:
        """Read every waiting state; True when a new one came."""
        got = False
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return got
            except OSError:  # ICMP port unreachable on loopback: nobody there (yet)
                return got
            state = self.parser.parse(data)
            if state is not None:
                self.latest, self.received_at, got = state, time.perf_counter(), True

    def send(self, data: bytes) -> None:
        try:
            self.sock.send(data)
        except OSError:  # the robot's port closed: counted as silence by the caller
            pass

    def close(self) -> None:
        self.sock.close()


@dataclass
class Run:
    """A prepared run: checks passed, robot answering, plan made. Call :meth:`execute` once."""

    primitive: Any
    robot: Any
    options: RunOptions
    plan: ExecutionPlan
    limits: MotionLimits
    order: NDArray[np.intp]
    link: _Link
    start_pose: FloatArray
    writer: RecordWriter | None = None

    def execute(self, stop: threading.Event | None = None,
                on_tick: Callable[[int, RunResult], None] | None = None) -> RunResult:
        """Stream the plan; returns when done, stopped or lost (the record is written in every case).

        Parameters
        ----------
        stop : threading.Event, optional
            Set it to stop (jerk-limited). Ctrl-C (KeyboardInterrupt) does the same.
        on_tick : callable (rows_done, partial result), optional
            Called every 20 ticks from the streaming thread (live plots).
        """
        opts, plan, link = self.options, self.plan, self.link
        names = tuple(self.robot.joint_names)
        n = len(names)
        inv = np.argsort(self.order)  # primitive columns → robot order
        cap = plan.t.size + int(opts.rate_hz * (opts.hold_s + 2.0)) + 10
        res = _allocate(cap, n, names)
        realtime = request_realtime() if opts.realtime else False
        ticker = Ticker(opts.rate_hz, spin_s=REALTIME_SPIN_S) if realtime else Ticker(opts.rate_hz)
        stopping: Segment | None = None
        stop_k = 0
        status, message = "done", "done"
        k_plan = 0
        hold_left = int(round(opts.hold_s * opts.rate_hz))
        rows = 0
        seq = 0
        cpu0, wall0 = time.process_time(), time.perf_counter()
        cmd = (plan.q[0], plan.qd[0], plan.qdd[0])
        last_index = 0
        try:
            while rows < cap:
                try:
                    now = ticker.wait()
                    adv = 0 if rows == 0 else ticker.index - last_index  # 1, or more after skipped ticks
                    last_index = ticker.index
                    link.poll()
                    silent = link.received_at is None or now - link.received_at > opts.lost_timeout_s
                    requested = stop is not None and stop.is_set()
                    if stopping is None and (requested or silent):
                        where = PHASES[int(plan.phase[min(k_plan, plan.t.size - 1)])]
                        if silent:
                            status = "lost"
                            message = (f"the robot at {link.where} stopped answering at t = "
                                       f"{ticker.elapsed():.3f} s ({where}); stopped")
                        else:
                            status, message = "stopped", f"stopped on request at t = {ticker.elapsed():.3f} s ({where})"
                        stopping, stop_k, adv = plan_stop(*cmd, self._limits_prim(), rate_hz=opts.rate_hz), 0, 0
                    if stopping is not None:
                        stop_k += adv
                        k = min(stop_k, stopping.t.size - 1)
                        cmd, phase = (stopping.q[k], stopping.qd[k], stopping.qdd[k]), 3
                        done = stop_k >= stopping.t.size - 1
                    elif k_plan + adv < plan.t.size:
                        k_plan += adv
                        cmd, phase = (plan.q[k_plan], plan.qd[k_plan], plan.qdd[k_plan]), int(plan.phase[k_plan])
                        done = False
                    else:
                        k_plan = plan.t.size
                        cmd, phase = (plan.q[-1], np.zeros(n), np.zeros(n)), 2
                        hold_left -= max(adv, 1)
                        done = hold_left <= 0
                    q_r, qd_r, qdd_r = cmd[0][inv], cmd[1][inv], cmd[2][inv]
                    link.send(encode_setpoint(ticker.elapsed(), q_r, qd_r, qdd_r, names=names, seq=seq))
                    res.send_times[rows] = time.perf_counter()
                    seq += 1
                    self._row(res, rows, ticker.elapsed(), phase, q_r, qd_r, link.latest)
                    rows += 1
                    if on_tick is not None and rows % 20 == 0:
                        on_tick(rows, _trim(res, rows))
                    if done:
                        break
                except KeyboardInterrupt:
                    if stop is None:
                        stop = threading.Event()
                    stop.set()
        finally:
            res = _trim(res, rows)
            res.status, res.message = status, message
            res.refused = dict(link.parser.counts)
            res.skipped_ticks = ticker.skipped
            res.cpu_s, res.wall_s = time.process_time() - cpu0, time.perf_counter() - wall0
            res.realtime = realtime
            if self.writer is not None:
                self.writer.close()
            link.close()
        return res

    def _limits_prim(self) -> MotionLimits:
        return self.limits.take(self.order)

    def _row(self, res: RunResult, i: int, t: float, phase: int, q_cmd: FloatArray, qd_cmd: FloatArray,
             state: State | None) -> None:
        res.t[i], res.phase[i], res.q_cmd[i], res.qd_cmd[i] = t, phase, q_cmd, qd_cmd
        if state is not None:
            res.q[i] = state.q
            if state.effort is not None:
                res.effort[i] = state.effort
        if self.writer is not None:
            self.writer.row(t, PHASES[phase], q_cmd, res.q[i])


def _allocate(cap: int, n: int, names: tuple[str, ...]) -> RunResult:
    nan = np.full((cap, n), np.nan)
    return RunResult("done", "", np.zeros(cap), np.zeros(cap, dtype=np.int8), np.zeros((cap, n)),
                     np.zeros((cap, n)), nan.copy(), nan.copy(), np.zeros(cap), joint_names=names)


def _trim(res: RunResult, rows: int) -> RunResult:
    return RunResult(res.status, res.message, res.t[:rows], res.phase[:rows], res.q_cmd[:rows],
                     res.qd_cmd[:rows], res.q[:rows], res.effort[:rows], res.send_times[:rows],
                     dict(res.refused), res.skipped_ticks, res.cpu_s, res.wall_s, res.joint_names)


def _check(primitive: Any, robot: Any, opts: RunOptions) -> None:
    """The export's limit and collision check; RunRefused naming the check and the first violation."""
    from app.export.check import check_export

    result = check_export(primitive, robot, collisions=opts.collisions)
    for lim in result.limits:
        if not lim.ok:
            raise RunRefused(f"limit check failed ({len(lim.violations)} violation(s)), first: "
                             f"{lim.violations[0]}; not run")
    for col in result.collisions:
        if not col.ok:
            raise RunRefused(f"collision check failed: {col.summary()}; not run")


def prepare_run(primitive: Any, robot: Any, host: str, port: int, opts: RunOptions) -> Run:
    """Everything before motion; raises :class:`RunRefused` with a clear reason.

    Order: speed, joint names (the model's against the robot's), the limit and
    collision check, the record path, the robot's first state (within
    ``first_state_s``; its joint names), the approach from the measured pose.
    """
    try:
        check_speed(opts.speed)
    except ValueError as exc:
        raise RunRefused(str(exc)) from None
    names = tuple(robot.joint_names)
    if robot.n_joints != primitive.n_joints:
        raise RunRefused(f"the model has {primitive.n_joints} joints {list(primitive.joint_names)}; robot "
                         f"{robot.name} has {robot.n_joints} {list(names)}")
    try:
        order = np.array([robot.joint_index(str(j)) for j in primitive.joint_names], dtype=np.intp)
    except ValueError:
        order = np.array([], dtype=np.intp)
    if order.size != robot.n_joints or len(set(order.tolist())) != order.size:
        raise RunRefused(f"the model's joints {list(primitive.joint_names)} are not robot {robot.name}'s "
                         f"{list(names)}: a model for another robot; not run")
    if not 0 <= opts.demo < max(1, primitive.n_demos):
        raise RunRefused(f"--demo {opts.demo}: the model has {max(1, primitive.n_demos)} demonstration(s)")
    if opts.check:
        _check(primitive, robot, opts)
    writer = None
    if opts.record is not None:
        try:
            writer = RecordWriter(Path(opts.record), names)
        except OSError as exc:
            raise RunRefused(f"--record {opts.record}: cannot write there ({exc.strerror or exc}); not run") from None
    link = _Link(host, port, names)
    try:
        state = _first_state(link, opts.first_state_s)
        start = state.q[order]
        limits = motion_limits(robot)
        try:
            plan = plan_execution(primitive, start, limits, speed=opts.speed, rate_hz=opts.rate_hz,
                                  demo=opts.demo, order=order)
        except ValueError as exc:
            raise RunRefused(f"{exc}; not run") from None
    except BaseException:
        link.close()
        if writer is not None:
            writer.discard()
        raise
    return Run(primitive, robot, opts, plan, limits, order, link, state.q.copy(), writer)


def _first_state(link: _Link, timeout: float) -> State:
    """Say hello until a state comes; RunRefused after ``timeout`` s."""
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline:
        link.send(HELLO)
        end = min(deadline, time.perf_counter() + 0.05)
        while time.perf_counter() < end:
            if link.poll() and link.latest is not None:
                return link.latest
            time.sleep(0.002)
    seen = link.parser.last_reject
    if link.parser.counts.get("wrong_joints"):
        raise RunRefused(f"the robot at {link.where} is another robot: {seen}; not run")
    raise RunRefused(f"no robot at {link.where}: no state within {timeout:g} s"
                     + (f" (packets refused, last: {seen})" if seen else "") + "; not run")
