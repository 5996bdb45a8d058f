"""Shared pieces of the ``lsdp`` commands: messages, number parsers, input options, fit helpers.

Every command module of :mod:`app.cli` takes its argument types, its reading of
recording files and its fit plumbing (Ctrl-C handling, progress lines, one BLAS
thread) from here, so that all commands behave and word their errors alike.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import warnings
from collections.abc import Callable, Sequence
from types import FrameType
from typing import Any, TypeVar

import numpy as np

from app.data.formats import RecordingError, RecordingWarning, read_recording
from app.data.recording import Demonstration, Recording

PROG = "lsdp"
_N = TypeVar("_N", int, float)
METHODS = ("lsdp", "clsdp", "dmp", "ridge")
#: What a recording FILE may be, for every command's help (the readers of app.data.formats).
RECORDING_FILES = ("recordings: SL .txt dumps, .csv, .npz, or ROS bags (.bag, .mcap, .db3 or a ROS 2 bag "
                   "folder)")
#: Fewest samples of a demonstration, for every command (train and compare alike).
MIN_DEMO_SAMPLES = 3

class UserError(ValueError):
    """A problem with what the user asked for (exit code 1)."""




def err(msg: str) -> None:
    print(f"{PROG}: error: {' '.join(str(msg).split())}", file=sys.stderr)


def warn(msg: str) -> None:
    print(f"{PROG}: warning: {' '.join(str(msg).split())}", file=sys.stderr)


def parse_number(text: str, cast: Callable[[str], _N], kind: str, ok: Callable[[_N], bool], expected: str) -> _N:
    """``cast(text)`` if it parses and passes ``ok``; else an argparse error "expected <kind|expected>"."""
    try:
        v = cast(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
    if not ok(v):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return v


def positive_float(text: str) -> float:
    return parse_number(text, float, "a number", lambda v: math.isfinite(v) and v > 0, "a positive number")


def nonneg_float(text: str) -> float:
    return parse_number(text, float, "a number", lambda v: math.isfinite(v) and v >= 0, "a number >= 0")


def positive_int(text: str) -> int:
    return parse_number(text, int, "a whole number", lambda v: v >= 1, "a whole number >= 1")


def robot_help(what: str, default: str = "wam7") -> str:
    """``--robot`` help naming the robots found now (robots/ and LSDP_ROBOTS_DIR)."""
    from app.robots import available_robots

    return (f"{what} (default {default}; available: {', '.join(available_robots()) or 'none'}; "
            "lsdp robot add URDF --name NAME adds one)")


def robot_named(name: str | None, mount: str | None = None) -> Any:
    """The robot, or None for ``--robot none``."""
    if name is None or name.lower() == "none":
        return None
    from app.robots import get_robot

    return get_robot(name, mount=mount, load_meshes=False)


def robot_joints(name: str | None) -> tuple[str, ...] | None:
    """Joint names of a robot for the joint-count check of input files (None: no check).

    From ``robots/<name>/robot.json`` (:func:`app.robots.robot_joint_names`, no URDF
    parsing: importing yourdfpy/trimesh costs seconds).
    """
    if name is None or name.lower() == "none":
        return None
    from app.robots import robot_joint_names

    return robot_joint_names(name)


def read_files(paths: Sequence[str], rate: float | None, robot: str | None, *, topic: str | None = None,
               joint_map: str | None = None, time_unit: str = "s") -> list[Recording]:
    """Read every recording file; what was assumed while reading is said once, not once per file.

    A ROS bag's joints are matched by name to the robot's (``--topic``, ``--joint-map``).

    A :class:`~app.data.formats.RecordingWarning` that several files share
    (e.g. "assumed a sample rate of 500 Hz" for five SL dumps) is printed as
    one warning naming the files; the full note of the first of them follows.
    """
    from app.data.formats.bag import is_bag

    joints = robot_joints(robot)
    n = len(joints) if joints is not None else None
    mapping = bag_joint_map(joint_map)
    recs: list[Recording] = []
    said: dict[str, list[tuple[str, str]]] = {}  # note's gist -> [(file, full note)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RecordingWarning)
        for p in paths:
            try:
                recs.append(read_recording(p, rate=rate, n_joints=n, topic=topic, joint_map=mapping,
                                           joint_names=joints if is_bag(p) else None, time_unit=time_unit,
                                           continuous=robot_continuous(robot), robot_joints=joints))
            except RecordingError as exc:
                raise RecordingError(_robot_hint(str(exc), robot, joints)) from None
            for w in caught:
                if issubclass(w.category, RecordingWarning):
                    label, _, note = str(w.message).partition(": ")
                    said.setdefault(note.split(":")[0].split(" (")[0], []).append((label or str(p), note))
                else:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            caught.clear()
    for items in said.values():
        files = [f for f, _ in items]
        if len(files) == 1:
            warn(f"{files[0]}: {items[0][1]}")
        else:
            shown = ", ".join(files[:3]) + (f" and {len(files) - 3} more" if len(files) > 3 else "")
            warn(f"{len(files)} files ({shown}): {items[0][1]}")
    return recs


def _robot_hint(msg: str, robot: str | None, joints: tuple[str, ...] | None) -> str:
    """A joint-count error, completed with the robot's name and joints and the ways out."""
    if joints is None or "for the robot" not in msg:
        return msg
    from app.robots import available_robots

    msg = msg.replace("for the robot", f"for robot {robot} ({', '.join(joints)})", 1)
    return (f"{msg}; give the robot the file was recorded on with --robot NAME "
            f"(available: {', '.join(available_robots())}; lsdp robot add URDF --name NAME adds one), or "
            "--robot none to take the file's joints as they are")


def robot_continuous(name: str | None) -> tuple[str, ...]:
    """The robot's continuous joints (robot.json ``joint_types``), unwrapped when bags are read."""
    if name is None or name.lower() == "none":
        return ()
    from app.robots.meta import read_robot_meta

    _, meta = read_robot_meta(name)
    types = meta.get("joint_types") or {}
    names = list(meta["joint_names"])
    urdf_names = list(meta.get("urdf_joint_names") or names)
    return tuple(n for n, u in zip(names, urdf_names, strict=False) if types.get(u) == "continuous")


def bag_joint_map(spec: str | None) -> dict[str, str] | None:
    """``--joint-map 'bag_a=robot_a,...'`` for bags (UserError when malformed)."""
    if not spec:
        return None
    pairs = [item.split("=", 1) for item in spec.split(",") if item.strip()]
    if not pairs or any(len(x) != 2 or not x[0].strip() or not x[1].strip() for x in pairs):
        raise UserError(f"--joint-map {spec!r}: expected 'bag_name=robot_name,...'")
    return {a.strip(): b.strip() for a, b in pairs}


def demonstrations_of(recs: Sequence[Recording], args: argparse.Namespace) -> list[Demonstration]:
    """The demonstrations of the input files: each file whole, or its ``--segment D`` movements.

    One rule for every command (train, compare, …): a demonstration needs at least
    :data:`MIN_DEMO_SAMPLES` samples (velocities and accelerations need three).
    """
    from app.data.segment import cut, segment

    if args.segment is None:
        for r in recs:
            if r.n_samples < MIN_DEMO_SAMPLES:
                raise UserError(f"{r.source}: {r.n_samples} samples; a demonstration needs at least "
                                f"{MIN_DEMO_SAMPLES} (velocities and accelerations take three)")
            if r.duration > 5.0:
                warn(f"{r.source}: {r.duration:.3g} s long, used whole as one demonstration; "
                      "for a stream of movements use --segment D")
        return [cut(r, 0, r.n_samples) for r in recs]

    out: list[Demonstration] = []
    for r in recs:
        out.extend(segment(r, args.segment, duration=args.duration, min_gap=args.min_gap, min_speed=args.min_speed))
    return out


def one_blas_thread() -> Any:
    """Limit BLAS to one thread for the fits (a context manager).

    Measured on the 2-core CI machine under load: scipy's L-BFGS-B spends
    7 ms per iteration in multi-threaded BLAS calls on tiny vectors, 50x more
    than single-threaded (an LSDP fit of 100 samples: 75 s -> 4 s).
    """
    from threadpoolctl import threadpool_limits  # a declared dependency (pyproject.toml)

    return threadpool_limits(limits=1, user_api="blas")


def provenance(demo: Demonstration) -> dict[str, Any]:
    return {
        "source": demo.source,
        "recording_id": demo.recording_id,
        "start": int(demo.start),
        "stop": int(demo.stop),
        "n_samples": int(demo.n_samples),
    }


def jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def add_input_options(p: argparse.ArgumentParser, *, segment: bool = True) -> None:
    p.add_argument("--rate", type=positive_float, metavar="HZ",
                   help="sample rate for files whose time stamps are unusable (SL dumps; default 500) "
                        "and target rate when irregular samples are resampled")
    p.add_argument("--robot", default="wam7", metavar="NAME",
                   help=robot_help("robot whose joints the files must match; 'none' takes the files' joints as "
                                   "they are"))
    add_time_unit_option(p)
    add_bag_options(p)
    if segment:
        p.add_argument("--segment", type=positive_int, metavar="D",
                       help="cut the D fastest movements out of each file (a continuous stream) "
                            "instead of using every file whole")
        add_movement_options(p, "window length of a segmented demonstration, seconds (default 1.0)")


def add_bag_options(p: argparse.ArgumentParser) -> None:
    """--topic and --joint-map for ROS bag / MCAP inputs (app.data.formats.bag)."""
    p.add_argument("--topic", metavar="TOPIC",
                   help="ROS bags: the sensor_msgs/JointState topic (default: the only one, else /joint_states)")
    p.add_argument("--joint-map", metavar="MAP",
                   help="ROS bags: the bag's joint names -> the robot's joints, e.g. 'wam/j1=j1_base_yaw,...' "
                        "(joints are matched by name; joints the robot lacks are dropped with a note; with "
                        "--robot none the map picks and names the columns)")


def add_movement_options(p: argparse.ArgumentParser, duration_help: str) -> None:
    """--duration, --min-gap and --min-speed of the segmentation (app.data.segment)."""
    p.add_argument("--duration", type=positive_float, default=1.0, metavar="S", help=duration_help)
    p.add_argument("--min-gap", type=nonneg_float, default=None, metavar="S",
                   help="minimum time between two movement peaks, seconds (default: --duration)")
    p.add_argument("--min-speed", type=positive_float, default=0.5, metavar="V",
                   help="minimum peak joint-space speed of a movement, rad/s (default 0.5)")


class Interrupt:
    """SIGINT handling for fits: the first Ctrl-C asks the fit to stop, the second aborts."""

    def __init__(self) -> None:
        self.requested = False
        self._old: Any = None

    def __enter__(self) -> Interrupt:
        try:
            self._old = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread
            self._old = None
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(f"\n{PROG}: stopping after this iteration (Ctrl-C again to abort)", file=sys.stderr, flush=True)

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def progress_printer(quiet: bool, max_iter: int | None) -> Callable[[dict[str, Any]], None]:
    """The fit callback's printer: one progress line per iteration on stderr (rewritten in place on a tty)."""
    tty = sys.stderr.isatty()

    def show(info: dict[str, Any]) -> None:
        if quiet:
            return
        it = info.get("iteration", "?")
        of = f"/{max_iter}" if max_iter else ""
        line = (f"iteration {it}{of}  features {info.get('n_features', '?')}  "
                f"cost {float(info.get('cost', float('nan'))):.5g}  "
                f"residual {float(info.get('residual', float('nan'))):.4g}  "
                f"{float(info.get('seconds', 0.0)):.1f} s")
        if tty:
            print("\r" + line.ljust(78), end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    return show


def add_time_unit_option(p: argparse.ArgumentParser) -> None:
    """``--time-unit s|ms|us|ns``: the unit of the input files' time column (every command that reads them)."""
    p.add_argument("--time-unit", choices=("s", "ms", "us", "ns"), default="s",
                   help="unit of the files' time column (default s); a rate outside 1 Hz-100 kHz, a span "
                        "over a day or |q| beyond four turns is refused as implausible")


def read_model(path: str | Any) -> Any:
    """Load and validate a JSON model file; a :class:`UserError` naming the file otherwise."""
    from pathlib import Path

    from app.core.model.primitive import Primitive

    from app.core.model.primitive import MAX_MODEL_BYTES
    from app.io import FileError, read_regular_text

    p = Path(path)
    try:  # a regular file only (never blocks on a FIFO), bounded in size
        text = read_regular_text(p, what="a JSON model file", max_bytes=MAX_MODEL_BYTES)
    except FileError as exc:
        raise UserError(str(exc)) from None
    try:
        return Primitive.from_json(text)
    except ValueError as exc:
        raise UserError(f"{p}: {exc}") from None
