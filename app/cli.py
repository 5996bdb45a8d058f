"""``lsdp``: the command line of lsdp-studio.

Commands (``lsdp COMMAND --help`` for each)::

    lsdp train FILES... --method lsdp|clsdp|dmp|ridge [--lambda1 L1] [--lambda2 L2]
               [--segment D] [--demo K] [--rate HZ] [--keep-partial] -o model.json
    lsdp compare FILES... [--segment D] [--json]
    lsdp segment STREAM -d D -o DIR [--duration S] [--min-gap S] [--min-speed V]
    lsdp export MODEL [--robot wam7 | --urdf PATH [--joint-map MAP]] [--mount lab] [-o OUT] [--force]
    lsdp demo-data OUT [--seed N]            # .npz, .csv or SL .txt by extension
    lsdp serve [--host H] [--port P] [--store PATH] [--urdf PATH] ...

Exit codes: 0 success; 1 a user error (bad file, bad value, limit violation),
reported as one line on stderr without a traceback; 2 bad usage (argparse);
130 interrupted (Ctrl-C) without a model kept.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import Any, TypeVar

import numpy as np

from app.data.formats import RecordingError, read_recording, write_npz, write_recording
from app.data.recording import Demonstration, Recording

__all__ = ["main", "build_parser"]

PROG = "lsdp"
_N = TypeVar("_N", int, float)
METHODS = ("lsdp", "clsdp", "dmp", "ridge")


class UserError(ValueError):
    """A problem with what the user asked for (exit code 1)."""


# --------------------------------------------------------------------------- helpers


def _err(msg: str) -> None:
    print(f"{PROG}: error: {' '.join(str(msg).split())}", file=sys.stderr)


def _warn(msg: str) -> None:
    print(f"{PROG}: warning: {' '.join(str(msg).split())}", file=sys.stderr)


def _parse_number(text: str, cast: Callable[[str], _N], kind: str, ok: Callable[[_N], bool], expected: str) -> _N:
    """``cast(text)`` if it parses and passes ``ok``; else an argparse error "expected <kind|expected>"."""
    try:
        v = cast(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
    if not ok(v):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return v


def _positive_float(text: str) -> float:
    return _parse_number(text, float, "a number", lambda v: math.isfinite(v) and v > 0, "a positive number")


def _nonneg_float(text: str) -> float:
    return _parse_number(text, float, "a number", lambda v: math.isfinite(v) and v >= 0, "a number >= 0")


def _positive_int(text: str) -> int:
    return _parse_number(text, int, "a whole number", lambda v: v >= 1, "a whole number >= 1")


def _robot(name: str | None, mount: str = "lab") -> Any:
    """The robot, or None for ``--robot none``."""
    if name is None or name.lower() == "none":
        return None
    from app.robots import get_robot

    return get_robot(name, mount=mount, load_meshes=False)


def _robot_joints(name: str | None) -> tuple[str, ...] | None:
    """Joint names of a robot for the joint-count check of input files (None: no check).

    From ``robots/<name>/robot.json`` (:func:`app.robots.robot_joint_names`, no URDF
    parsing: importing yourdfpy/trimesh costs seconds).
    """
    if name is None or name.lower() == "none":
        return None
    from app.robots import robot_joint_names

    return robot_joint_names(name)


def _read(paths: Sequence[str], rate: float | None, robot: str | None) -> list[Recording]:
    joints = _robot_joints(robot)
    n = len(joints) if joints is not None else None
    return [read_recording(p, rate=rate, n_joints=n) for p in paths]


def _demos(recs: Sequence[Recording], args: argparse.Namespace) -> list[Demonstration]:
    """The demonstrations of the input files: each file whole, or its ``--segment D`` movements."""
    from app.data.segment import cut, segment

    if args.segment is None:
        for r in recs:
            if r.duration > 5.0:
                _warn(f"{r.source}: {r.duration:.3g} s long, used whole as one demonstration; "
                      "for a stream of movements use --segment D")
        return [cut(r, 0, r.n_samples) for r in recs]

    out: list[Demonstration] = []
    for r in recs:
        out.extend(segment(r, args.segment, duration=args.duration, min_gap=args.min_gap, min_speed=args.min_speed))
    return out


def _one_blas_thread() -> Any:
    """Limit BLAS to one thread for the fits (a context manager).

    Measured on the 2-core CI machine under load: scipy's L-BFGS-B spends
    7 ms per iteration in multi-threaded BLAS calls on tiny vectors, 50x more
    than single-threaded (an LSDP fit of 100 samples: 75 s -> 4 s).
    """
    from threadpoolctl import threadpool_limits  # a declared dependency (pyproject.toml)

    return threadpool_limits(limits=1, user_api="blas")


def _provenance(demo: Demonstration) -> dict[str, Any]:
    return {
        "source": demo.source,
        "recording_id": demo.recording_id,
        "start": int(demo.start),
        "stop": int(demo.stop),
        "n_samples": int(demo.n_samples),
    }


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _add_input_options(p: argparse.ArgumentParser, *, segment: bool = True) -> None:
    p.add_argument("--rate", type=_positive_float, metavar="HZ",
                   help="sample rate for files whose time stamps are unusable (SL dumps; default 500) "
                        "and target rate when irregular samples are resampled")
    p.add_argument("--robot", default="wam7", metavar="NAME",
                   help="robot whose joint count the files must match (default wam7; 'none' skips the check)")
    if segment:
        p.add_argument("--segment", type=_positive_int, metavar="D",
                       help="cut the D fastest movements out of each file (a continuous stream) "
                            "instead of using every file whole")
        _add_movement_options(p, "window length of a segmented demonstration, seconds (default 1.0)")


def _add_movement_options(p: argparse.ArgumentParser, duration_help: str) -> None:
    """--duration, --min-gap and --min-speed of the segmentation (app.data.segment)."""
    p.add_argument("--duration", type=_positive_float, default=1.0, metavar="S", help=duration_help)
    p.add_argument("--min-gap", type=_nonneg_float, default=None, metavar="S",
                   help="minimum time between two movement peaks, seconds (default: --duration)")
    p.add_argument("--min-speed", type=_positive_float, default=0.5, metavar="V",
                   help="minimum peak joint-space speed of a movement, rad/s (default 0.5)")


# --------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``lsdp`` (without ``serve``'s own options)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Learn sparse, ranked movement primitives (LSDP / cLSDP) from joint-space "
                    "demonstrations, compare them with DMPs and ridge regression, and check them "
                    "against a robot's limits.",
        epilog="Exit codes: 0 ok, 1 user error (one line on stderr), 2 usage, 130 interrupted.",
    )
    try:
        from importlib.metadata import version as _dist_version

        version = _dist_version("lsdp-studio")
    except Exception:  # noqa: BLE001 - not installed (running from a source tree)
        version = "unknown"
    parser.add_argument("--version", action="version", version=f"%(prog)s {version}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    # train -------------------------------------------------------------------------------
    p = sub.add_parser(
        "train",
        help="fit a primitive and write it as a JSON model file",
        description="Fit a movement primitive to demonstrations and write the model file (JSON). "
                    "Each FILE is one demonstration, unless --segment D cuts D movements out of it. "
                    "Methods lsdp, dmp and ridge fit ONE demonstration: give one file, or pick one "
                    "with --demo K; clsdp fits all demonstrations jointly (one shared model). "
                    "Progress (iteration, features left, cost) goes to stderr. Ctrl-C stops after "
                    "the current iteration; with --keep-partial the model reached so far is "
                    "written (exit 0), otherwise nothing is written (exit 130).",
        epilog="Example: lsdp train robot_14.txt --method lsdp --lambda1 0.3 -o serve14.json",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="recordings: SL .txt dumps, .csv or .npz")
    p.add_argument("--method", choices=METHODS, default="lsdp", help="estimator (default lsdp)")
    p.add_argument("--lambda1", type=_nonneg_float, metavar="L1",
                   help="group-sparsity penalty of eq. (1) (lsdp, clsdp; default: the estimator's)")
    p.add_argument("--lambda2", type=_nonneg_float, metavar="L2",
                   help="acceleration penalty of eq. (1) (lsdp, clsdp, ridge; default: the estimator's)")
    p.add_argument("--max-iter", type=_positive_int, metavar="N", help="outer iterations (lsdp, clsdp)")
    p.add_argument("--tol", type=_positive_float, metavar="EPS", help="stop when the cost changes less (lsdp, clsdp)")
    p.add_argument("--n-basis", type=_positive_int, default=10, metavar="K",
                   help="basis functions per joint (dmp) / features (ridge); default 10")
    p.add_argument("--demo", type=_positive_int, metavar="K",
                   help="use only the K-th demonstration (1-based, in file and time order)")
    p.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (.json)")
    p.add_argument("--keep-partial", action="store_true",
                   help="on Ctrl-C, write the best model reached so far")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    _add_input_options(p)

    # compare -----------------------------------------------------------------------------
    p = sub.add_parser(
        "compare",
        help="the paper's Table 1 (LSDP, cLSDP, DMP, ridge, frontier) on demonstrations",
        description="Fit LSDP (per demonstration), cLSDP (jointly), DMPs and l2-regularised RBF "
                    "regression on the demonstrations and print the paper's Table 1 (parameters, "
                    "velocity, acceleration and residual norms), plus the smoothing-spline "
                    "frontier. Each FILE is one demonstration unless --segment D is given.",
        epilog="Example: lsdp compare ../shared/data/wam-serves/robot_1{4,5,6,7,8}.txt",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="recordings: SL .txt dumps, .csv or .npz")
    p.add_argument("--json", action="store_true", help="print the rows as JSON instead of a table")
    p.add_argument("--lambda1", type=_nonneg_float, metavar="L1", help="LSDP λ1 (default: the estimator's)")
    p.add_argument("--lambda2", type=_nonneg_float, metavar="L2", help="LSDP λ2 (default: the estimator's)")
    p.add_argument("--clsdp-lambda1", type=_nonneg_float, metavar="L1", help="cLSDP λ1")
    p.add_argument("--clsdp-lambda2", type=_nonneg_float, metavar="L2", help="cLSDP λ2")
    p.add_argument("--max-iter", type=_positive_int, metavar="N",
                   help="outer iterations of LSDP and cLSDP (default: the estimator's)")
    p.add_argument("--methods", default="lsdp,clsdp,dmp,ridge,frontier", metavar="LIST",
                   help="comma-separated rows (default lsdp,clsdp,dmp,ridge,frontier)")
    _add_input_options(p)

    # segment -----------------------------------------------------------------------------
    p = sub.add_parser(
        "segment",
        help="cut the D fastest movements of a stream into NPZ demonstrations",
        description="Find the D fastest movements of a continuous recording (peaks of the "
                    "joint-space speed at least --min-gap apart) and write each, windowed to "
                    "--duration seconds around where it starts and stops, as DIR/<stem>_NN.npz "
                    "with arrays t (from 0, s), q (rad), joint_names, start and stop (sample "
                    "indices of the window in the recording, stop exclusive).",
        epilog="Example: lsdp demo-data session.npz && lsdp segment session.npz -d 8 -o demos/",
    )
    p.add_argument("stream", metavar="STREAM", help="a recording: SL .txt dump, .csv or .npz")
    p.add_argument("-d", type=_positive_int, required=True, metavar="D", dest="d", help="number of movements")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="directory for the NPZ files")
    _add_movement_options(p, "window length, seconds (default 1.0, as in the paper)")
    p.add_argument("--threshold", type=_positive_float, default=0.03, metavar="F",
                   help="a movement starts/stops where its speed falls below F x its peak (default 0.03)")
    _add_input_options(p, segment=False)

    # export ------------------------------------------------------------------------------
    p = sub.add_parser(
        "export",
        help="check a model file against a robot's limits (and write it for the controller)",
        description="Load a model file, evaluate the primitive (positions, velocities, "
                    "accelerations, analytically) over its time domain and check it against the "
                    "robot's joint position, velocity and acceleration limits. Prints PASS or the "
                    "violations; exits 1 on a violation unless --force. With -o, writes the "
                    "validated model there (not on a violation, unless --force).",
        epilog="Example: lsdp export serve14.json --robot wam7 -o serve14.export.json",
    )
    p.add_argument("model", metavar="MODEL", help="model file (JSON) written by lsdp train or the dashboard")
    p.add_argument("--robot", default="wam7", metavar="NAME", help="robot to check against (default wam7)")
    p.add_argument("--mount", default="lab", choices=("lab", "upright"), help="robot mount (default lab)")
    p.add_argument("--urdf", metavar="PATH",
                   help="check against this URDF's arm instead of --robot (position and velocity "
                        "limits from the URDF; no acceleration limit)")
    p.add_argument("--joint-map", metavar="MAP",
                   help="with --urdf: model joint names -> URDF joints, e.g. 'J1=shoulder,J2=elbow' "
                        "(or a list 'shoulder,elbow', or a JSON file)")
    p.add_argument("-o", "--output", metavar="OUT", help="write the checked model file here")
    p.add_argument("--force", action="store_true", help="export even when limits are violated (exit 0)")
    p.add_argument("--samples", type=_positive_int, default=1001, metavar="N",
                   help="time samples of the check (default 1001)")

    # demo-data ---------------------------------------------------------------------------
    p = sub.add_parser(
        "demo-data",
        help="write the built-in teach-in session (60 s, 500 Hz, 8 serves) to a file",
        description="Write the built-in synthetic teach-in session of the 7-DoF WAM (60 s at "
                    "500 Hz with 8 serve-like movements) to OUT; the format follows the "
                    "extension: .npz, .csv (header t,<joint names>) or .txt (SL dump, %%.4e).",
        epilog="Example: lsdp demo-data session.npz",
    )
    p.add_argument("out", metavar="OUT", help="output file: .npz, .csv or .txt")
    p.add_argument("--seed", type=int, default=0, help="seed of the session (default 0)")

    # serve -------------------------------------------------------------------------------
    sub.add_parser(
        "serve",
        help="start the dashboard (all options are the dashboard's: lsdp serve --help)",
        description="Start the teach-in dashboard (viser). Options such as --host, --port, "
                    "--store and --urdf are passed to app.ui.server.",
        add_help=False,
    )
    return parser


# --------------------------------------------------------------------------- commands


class _Interrupt:
    """SIGINT handling for fits: the first Ctrl-C asks the fit to stop, the second aborts."""

    def __init__(self) -> None:
        self.requested = False
        self._old: Any = None

    def __enter__(self) -> _Interrupt:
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


def _progress_printer(quiet: bool, max_iter: int | None) -> Callable[[dict[str, Any]], None]:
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


def cmd_train(args: argparse.Namespace) -> int:
    """``lsdp train``: fit one primitive and write its model file."""
    recs = _read(args.files, args.rate, args.robot)
    demos = _demos(recs, args)
    if args.demo is not None:
        if args.demo > len(demos):
            raise UserError(f"--demo {args.demo}: there are only {len(demos)} demonstration(s)")
        demos = [demos[args.demo - 1]]
    method = args.method
    if method != "clsdp" and len(demos) != 1:
        raise UserError(
            f"--method {method} fits one demonstration, got {len(demos)}; give one file, pick one with "
            f"--demo K, or use --method clsdp to fit them jointly"
        )
    names = demos[0].joint_names
    if any(d.joint_names != names for d in demos):
        raise UserError("the demonstrations have different joint names: " +
                        "; ".join(f"{d.source}: {list(d.joint_names)}" for d in demos[:2]))

    kwargs: dict[str, Any] = {}
    if method in ("lsdp", "clsdp"):
        for key in ("lambda1", "lambda2", "max_iter", "tol"):
            if getattr(args, key) is not None:
                kwargs[key] = getattr(args, key)
        kwargs["joint_names"] = names
    else:
        if args.lambda1 is not None:
            _warn(f"--lambda1 does not apply to --method {method}; ignored")
        if args.max_iter is not None or args.tol is not None:
            _warn(f"--max-iter/--tol do not apply to --method {method}; ignored")
    from app.core.baselines import DMP, RidgeRBF
    from app.core.lsdp import LSDP, CoupledLSDP

    est: Any
    if method == "lsdp":
        est = LSDP(**kwargs)
    elif method == "clsdp":
        est = CoupledLSDP(**kwargs)
    elif method == "dmp":
        if args.lambda2 is not None:
            _warn("--lambda2 does not apply to --method dmp; ignored")
        est = DMP(n_basis=args.n_basis, joint_names=names)
    else:
        ridge: dict[str, Any] = {"n_features": args.n_basis, "joint_names": names}
        if args.lambda2 is not None:
            ridge["lambda2"] = args.lambda2
        est = RidgeRBF(**ridge)

    out = Path(args.output)
    if out.is_dir():
        raise UserError(f"-o {out}: is a directory; expected a model file name")
    if not out.parent.exists():
        raise UserError(f"-o {out}: directory {out.parent} does not exist")

    show = _progress_printer(args.quiet, getattr(est, "max_iter", None) if method in ("lsdp", "clsdp") else None)
    started = time.perf_counter()
    with _Interrupt() as stop, _one_blas_thread():
        def callback(info: dict[str, Any]) -> bool:
            show(info)
            return not stop.requested

        if method == "clsdp":
            est.fit([d.t for d in demos], [d.q for d in demos], callback=callback)
        else:
            est.fit(demos[0].t, demos[0].q, callback=callback)
    seconds = time.perf_counter() - started
    if not args.quiet and sys.stderr.isatty():
        print(file=sys.stderr)
    prim = est.primitive_
    prim.demonstrations = [_provenance(d) for d in demos]
    if stop.requested:
        done = len(getattr(est, "history_", []) or [])
        if not args.keep_partial:
            _err(f"interrupted after {done} iteration(s); no model written (use --keep-partial to keep it)")
            return 130
        prim.notes = [*prim.notes, f"training interrupted after {done} iteration(s); best model so far"]
    out.write_text(prim.to_json(indent=2) + "\n", encoding="utf-8")
    m = prim.metrics or {}
    parts = [f"{method}: {prim.n_features} features"]
    parts.append(f"x {prim.n_joints} joints" if method != "clsdp" else f"shared by {prim.n_joints} joints, "
                 f"{prim.n_demos} demos")
    if "residual_norm" in m:
        parts.append(f"residual {float(m['residual_norm']):.4g}")
    if "acceleration_norm" in m:
        parts.append(f"acc. norm {float(m['acceleration_norm']):.4g}")
    parts.append(f"{seconds:.1f} s")
    verb = "kept partial model in" if stop.requested else "wrote"
    print(f"{', '.join(parts)}; {verb} {out}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """``lsdp compare``: print the paper's Table 1 on the demonstrations."""
    from app.core.compare import compare, format_table

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    recs = _read(args.files, args.rate, args.robot)
    demos = _demos(recs, args)
    if "clsdp" in methods and len(demos) < 2:
        _warn("cLSDP on a single demonstration is the same problem as LSDP with shared features")
    opts = {"max_iter": args.max_iter} if args.max_iter is not None else None
    with _one_blas_thread():
        rows = compare(
            [(d.t, d.q) for d in demos],
            lambda1=args.lambda1,
            lambda2=args.lambda2,
            clsdp_lambda1=args.clsdp_lambda1,
            clsdp_lambda2=args.clsdp_lambda2,
            methods=methods,
            joint_names=demos[0].joint_names,
            lsdp_options=opts,
            clsdp_options=opts,
        )
    if args.json:
        print(json.dumps(_jsonable(rows), indent=2))
    else:
        print(format_table(rows))
    return 0


def cmd_segment(args: argparse.Namespace) -> int:
    """``lsdp segment``: write the D fastest movements of a stream as NPZ demonstrations."""
    from app.data.segment import cut, find_movements

    rec = _read([args.stream], args.rate, args.robot)[0]
    moves = find_movements(
        rec, args.d, duration=args.duration, min_gap=args.min_gap, min_speed=args.min_speed, threshold=args.threshold
    )
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UserError(f"-o {out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    stem = Path(args.stream).stem
    width = max(2, len(str(len(moves))))
    for k, mv in enumerate(moves, start=1):
        path = write_npz(out / f"{stem}_{k:0{width}d}.npz", cut(rec, mv.start, mv.stop))
        print(f"{k:>{width}}  samples {mv.start}-{mv.stop}  t {rec.t[mv.start]:.3f}-{rec.t[mv.stop - 1]:.3f} s  "
              f"motion {rec.t[mv.onset]:.3f}-{rec.t[mv.offset - 1]:.3f} s  peak {mv.peak_speed:.2f} rad/s  -> {path}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """``lsdp export``: check a model file against a robot's limits, optionally write it."""
    from app.core.metrics import check_limits
    from app.core.primitive import Primitive

    path = Path(args.model)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file; expected a JSON model file") from None
    try:
        prim = Primitive.from_json(text)
    except ValueError as exc:
        raise UserError(f"{path}: {exc}") from None
    if args.urdf:
        from app.robots import load_robot, parse_joint_map

        robot = load_robot(args.urdf, parse_joint_map(args.joint_map), load_meshes=False)
    elif args.joint_map:
        raise UserError("--joint-map goes with --urdf")
    else:
        robot = _robot(args.robot, args.mount)
    if robot is None:
        raise UserError("--robot none: export needs a robot to check against")
    robot.check_joint_count(prim.n_joints, str(path))
    names, limits, by_name = robot.limits_for(prim.joint_names, str(path))
    if not by_name:
        _warn(f"{path}: joint names {list(prim.joint_names)} are not {robot.name}'s; assuming the robot's order")
    reports = [check_limits(prim, None, **limits, joint_names=names, demo=j, n_samples=args.samples)
               for j in range(max(1, prim.n_demos))]
    ok = all(r.ok for r in reports)
    checked = ", ".join(reports[0].checked) if reports[0].checked else "no limits"
    print(f"{path}: {prim.method} primitive, {prim.n_joints} joints, {prim.t_start:g}-{prim.t_end:g} s; "
          f"robot {robot.name} ({robot.mount or ('URDF' if args.urdf else args.mount)}): checked {checked} at {args.samples} samples")
    for j, r in enumerate(reports):
        tag = f"demo {j}: " if len(reports) > 1 else ""
        if r.ok:
            print(f"  {tag}PASS")
        else:
            for v in r.violations:
                print(f"  {tag}VIOLATION {v}")
    if not ok and not args.force:
        n_v = sum(len(r.violations) for r in reports)
        raise UserError(f"{path}: {n_v} limit violation(s) for robot {robot.name}; not exported "
                        "(--force to export anyway)")
    if args.output:
        out = Path(args.output)
        if not ok:
            prim.notes = [*prim.notes, f"exported with --force despite limit violations on {robot.name}"]
        out.write_text(prim.to_json(indent=2) + "\n", encoding="utf-8")
        print(f"wrote {out}")
    return 0


def cmd_demo_data(args: argparse.Namespace) -> int:
    """``lsdp demo-data``: write the built-in teach-in session to a file."""
    from app.data.synthetic import SESSION_MOVES, teach_in_session

    out = Path(args.out)
    if out.suffix.lower() not in (".npz", ".csv", ".txt", ".dat"):
        raise UserError(f"{out}: unknown output format {out.suffix or '(no extension)'!r}; "
                        "expected .npz, .csv or .txt")
    rec = teach_in_session(seed=args.seed)
    write_recording(out, rec)
    starts = ", ".join(f"{m.start:g}" for m in SESSION_MOVES)
    print(f"wrote {rec.n_samples} samples x {rec.n_joints} joints ({rec.duration + 1 / rec.sample_rate:g} s at "
          f"{rec.sample_rate:g} Hz, {len(SESSION_MOVES)} serves starting at {starts} s) to {out}")
    return 0


def cmd_serve(argv: list[str]) -> int:
    """``lsdp serve``: hand the remaining arguments to the dashboard (app.ui.server.main)."""
    try:
        from app.ui import server
    except ModuleNotFoundError as exc:
        if exc.name not in ("app.ui.server", "app.ui"):
            raise
        if any(a in ("-h", "--help") for a in argv):
            print(f"usage: {PROG} serve [--host HOST] [--port PORT] [--store PATH] [--urdf PATH] ...\n\n"
                  "Start the teach-in dashboard (not installed in this build yet).")
            return 0
        _err("the dashboard (app.ui.server) is not available in this build yet")
        return 1
    rc = server.main(argv)
    return int(rc or 0)


COMMANDS = {
    "train": cmd_train,
    "compare": cmd_compare,
    "segment": cmd_segment,
    "export": cmd_export,
    "demo-data": cmd_demo_data,
}


# --------------------------------------------------------------------------- entry point


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    _warn(str(message))


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``lsdp``; returns the exit code (0 ok, 1 user error, 2 usage, 130 interrupted)."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    old_show = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        if args_list and args_list[0] == "serve":
            return cmd_serve(args_list[1:])
        parser = build_parser()
        try:
            args = parser.parse_args(args_list)
        except SystemExit as exc:
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
        return COMMANDS[args.command](args)
    except KeyboardInterrupt:
        print(file=sys.stderr)
        _err("interrupted")
        return 130
    except (RecordingError, ValueError, OSError) as exc:  # PrimitiveError is a ValueError
        msg = str(exc)
        if isinstance(exc, OSError) and exc.filename is not None and str(exc.filename) not in msg:
            msg = f"{exc.filename}: {msg}"
        elif isinstance(exc, OSError) and exc.strerror:
            msg = f"{exc.filename}: {exc.strerror}" if exc.filename else exc.strerror
        _err(msg or type(exc).__name__)
        return 1
    except Exception as exc:  # noqa: BLE001 - never a traceback for the user
        if os.environ.get("LSDP_DEBUG"):
            raise
        _err(f"internal error: {type(exc).__name__}: {exc} (set LSDP_DEBUG=1 for a traceback)")
        return 1
    finally:
        warnings.showwarning = old_show


if __name__ == "__main__":
    sys.exit(main())
