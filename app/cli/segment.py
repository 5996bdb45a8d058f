"""``lsdp segment``: cut the D fastest movements of a stream into NPZ demonstrations."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.common import UserError, add_input_options, add_movement_options, positive_float, positive_int, read_files
from app.data.formats import write_npz


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``segment`` sub-command to ``sub`` (argparse's sub-parsers)."""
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
    p.add_argument("-d", type=positive_int, required=True, metavar="D", dest="d", help="number of movements")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="directory for the NPZ files")
    add_movement_options(p, "window length, seconds (default 1.0, as in the paper)")
    p.add_argument("--threshold", type=positive_float, default=0.03, metavar="F",
                   help="a movement starts/stops where its speed falls below F x its peak (default 0.03)")
    p.add_argument("--force", action="store_true",
                   help="replace files of the same names already in DIR (default: refuse, write nothing)")
    add_input_options(p, segment=False)
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp segment``: write the D fastest movements of a stream as NPZ demonstrations."""
    from app.data.segment import cut, find_movements
    from app.io import check_output

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UserError(f"-o {out}: exists and is not a directory")
    rec = read_files([args.stream], args.rate, args.robot, topic=args.topic, joint_map=args.joint_map,
                     time_unit=args.time_unit)[0]
    moves = find_movements(
        rec, args.d, duration=args.duration, min_gap=args.min_gap, min_speed=args.min_speed, threshold=args.threshold
    )
    out.mkdir(parents=True, exist_ok=True)
    stem = Path(args.stream).stem
    width = max(2, len(str(len(moves))))
    targets = [out / f"{stem}_{k:0{width}d}.npz" for k in range(1, len(moves) + 1)]
    existing = [p for p in targets if p.exists()]
    if existing and not args.force:
        more = f" and {len(existing) - 1} more" if len(existing) > 1 else ""
        raise UserError(f"{existing[0]}{more}: exist(s) already; nothing written (--force to replace)")
    for target in targets:  # every file writable before the first is written
        check_output(target, what="a demonstration")
    for k, (mv, target) in enumerate(zip(moves, targets), start=1):
        path = write_npz(target, cut(rec, mv.start, mv.stop))
        print(f"{k:>{width}}  samples {mv.start}-{mv.stop}  t {rec.t[mv.start]:.3f}-{rec.t[mv.stop - 1]:.3f} s  "
              f"motion {rec.t[mv.onset]:.3f}-{rec.t[mv.offset - 1]:.3f} s  peak {mv.peak_speed:.2f} rad/s  -> {path}")
    return 0
