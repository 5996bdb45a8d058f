"""``lsdp rank``: the ranked features of a model file; keep the top K; is the order real?"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from app.cli.common import UserError, add_input_options, positive_int, read_files, read_model, warn

EPILOG = """Examples:
  lsdp rank serve.json                                  # ranked features, residual against k
  lsdp rank serve.json --top 3 -o serve-top3.json       # a model file of the 3 best features
  lsdp rank serve.json --order contribution --json      # backward-elimination order, as JSON
  lsdp rank serve.json --data robot_14.txt --stability  # ranking recomputed on 50 resamples
"""


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``rank`` sub-command to ``sub`` (argparse's sub-parsers)."""
    p = sub.add_parser(
        "rank",
        help="ranked features of a model file; keep the top K; ranking stability",
        description="Print the ranked features of a model file (index, entry λ1, centre, width, share "
                    "of the fit explained) and the residual of the top-k re-fit for every k. θ is "
                    "re-fitted on the kept features to the demonstration(s) (--data, else the files "
                    "named in the model's provenance when they are readable), or to the full "
                    "primitive's own trajectory when no demonstration is at hand. With --top K -o OUT "
                    "writes a valid model file of the K best features; -o alone writes the model with "
                    "its ranking provenance (both orders, the stability figures).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", metavar="MODEL", help="model file (JSON) written by lsdp train or the dashboard")
    p.add_argument("--order", choices=("entry", "contribution"), default="entry",
                   help="entry: the paper's, by entry λ1 along the regularisation path (default); "
                        "contribution: backward elimination on the re-fitted residual")
    p.add_argument("--top", type=positive_int, metavar="K", help="keep the K best features (with -o)")
    p.add_argument("-o", "--output", metavar="OUT", help="write the model file (the kept one with --top)")
    p.add_argument("--data", nargs="+", metavar="FILE",
                   help="the demonstration file(s) the model was fitted to (one per demonstration, "
                        "in order), for the re-fits and --stability")
    p.add_argument("--stability", action="store_true",
                   help="recompute the ranking on resampled data (residual block bootstrap for one "
                        "demonstration, demonstrations for cLSDP) and print a verdict")
    p.add_argument("--resamples", type=positive_int, default=50, metavar="N",
                   help="resamples of --stability (default 50)")
    p.add_argument("--mode", choices=("refit", "fixed"), default="refit",
                   help="--stability: re-fit each resample warm-started (default) or keep the features "
                        "fixed and recompute only the path")
    p.add_argument("--stability-top", dest="stability_k", type=positive_int, default=3, metavar="K",
                   help="--stability: the k of 'top k' (default 3, or --top)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the resampling (default 0)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    add_input_options(p, segment=False)
    return p


# --------------------------------------------------------------------------- inputs


def _load_model(path: Path) -> Any:
    prim = read_model(path)
    if prim.method == "dmp" or prim.n_features == 0:
        raise UserError(f"{path}: a {prim.method} model has no ranked RBF features")
    return prim


def _provenance_files(prim: Any, model_path: Path) -> list[Path] | None:
    """The model's demonstration files when every one is readable (relative to cwd, then the model)."""
    out = []
    for d in prim.demonstrations:
        src = d.get("source")
        if not isinstance(src, str) or not src or src == "array":
            return None
        cands = [Path(src), model_path.parent / src]
        hit = next((c for c in cands if c.is_file()), None)
        if hit is None:
            return None
        out.append(hit)
    return out or None


def _demonstrations(prim: Any, args: argparse.Namespace) -> tuple[np.ndarray | None, Any, str]:
    """(t, q or [q…], description) of the demonstrations, or (None, None, why not)."""
    model_path = Path(args.model)
    if args.data:
        paths, given = [Path(s) for s in args.data], True
    else:
        paths, given = _provenance_files(prim, model_path), False  # type: ignore[assignment]
        if paths is None:
            return None, None, "the primitive's own trajectory (no demonstration at hand; pass --data)"
    if len(paths) != prim.n_demos:
        raise UserError(f"--data: the model encodes {prim.n_demos} demonstration(s), got {len(paths)} file(s)")
    recs = read_files([str(p) for p in paths], args.rate, args.robot, time_unit=args.time_unit)
    qs, ts = [], []
    for j, (rec, path) in enumerate(zip(recs, paths)):
        prov = prim.demonstrations[j] if j < len(prim.demonstrations) else {}
        start, stop = prov.get("start"), prov.get("stop")
        t, q = rec.t, rec.q
        if not given and isinstance(start, int) and isinstance(stop, int) and 0 <= start < stop <= q.shape[0]:
            t, q = t[start:stop], q[start:stop]
        if q.shape[1] != prim.n_joints:
            raise UserError(f"{path}: {q.shape[1]} joints, the model has {prim.n_joints}")
        ts.append(t - t[0] + prim.t_start)
        qs.append(q)
    n = {q.shape[0] for q in qs}
    if len(n) != 1:
        raise UserError(f"--data: the demonstrations have different lengths {sorted(n)}; "
                        "give the files the model was fitted to")
    t = ts[0]
    if abs(float(t[-1]) - prim.t_end) > 1e-6 * max(1.0, abs(prim.t_end)) + 0.5 * float(np.median(np.diff(t))):
        raise UserError(f"{paths[0]}: spans {t[0]:g}–{t[-1]:g} s, the model {prim.t_start:g}–{prim.t_end:g} s; "
                        "give the file(s) the model was fitted to (or --rate)")
    names = ", ".join(p.name for p in paths)
    return t, (qs[0] if prim.coupling == "joint" else qs), f"the demonstration(s) {names}"


# --------------------------------------------------------------------------- the report


def _rows(prim: Any, order: list[int], curve: Any) -> list[dict[str, Any]]:
    r = prim.ranking or {}
    stored = [int(i) for i in r.get("order", [])]
    lam = r.get("entry_lambda1", [])
    entry = {f: float(lam[i]) for i, f in enumerate(stored) if i < len(lam)}
    if r.get("source") == "kept":
        entry = {}
    rows = []
    for rank, f in enumerate(order, start=1):
        c, w = prim.centers[:, f], prim.widths[:, f]
        rows.append({
            "rank": rank, "feature": int(f), "entry_lambda1": entry.get(int(f)),
            "center": float(np.mean(c)), "width": float(np.mean(w)),
            "center_per_joint": [float(v) for v in c], "width_per_joint": [float(v) for v in w],
            "share": float(curve.share[rank - 1]), "residual_top_k": float(curve.residual[rank]),
            "acceleration_top_k": float(curve.acceleration[rank]),
        })
    return rows


def _kept_note(prim: Any) -> str:
    kept = (prim.ranking or {}).get("kept")
    if not kept:
        return ""
    return (f" (kept {len(kept['features'])} of {kept['from_n_features']} features, "
            f"{kept.get('order_kind', 'given')} order)")


def _text(path: str, prim: Any, target: str, kind: str, rows: list[dict[str, Any]], report: dict[str, Any],
          stability: Any) -> str:
    per_joint = prim.coupling == "demo" or not np.allclose(prim.centers, prim.centers[:1])
    m = prim.n_joints if prim.coupling == "joint" else 1
    src = (prim.ranking or {}).get("source", "none")
    lines = [f"{path}: {prim.method} primitive, {prim.n_features} features × {m} "
             f"({prim.n_features * m} parameters); ranking path: {src}; order: {kind}" + _kept_note(prim),
             f"re-fits (θ on the kept features, λ2 = {prim.lambda2:g}) against {target}",
             f"{'rank':>4}  {'feature':>7}  {'entry λ1':>10}  {'centre [s]':>10}  {'width σ² [s²]':>13}  "
             f"{'share':>7}  {'residual top-k':>14}"]
    for r in rows:
        lam = "—" if r["entry_lambda1"] is None else f"{r['entry_lambda1']:.4g}"
        lines.append(f"{r['rank']:>4}  {r['feature']:>7}  {lam:>10}  {r['center']:>10.4f}  {r['width']:>13.4g}  "
                     f"{100 * r['share']:>6.1f}%  {r['residual_top_k']:>14.4g}")
    if per_joint:
        lines.append("(centre and width: means over the joints; --json gives them per joint)")
    s = report["size"]
    best = report["best"]
    best_txt = (f"exhaustive best {best['residual_norm']:.4g} (features {' '.join(map(str, best['features']))})"
                if best else "exhaustive best: too many subsets")
    lines.append(f"top {s} residual: entry order {report['entry']['top']['residual_norm']:.4g}, "
                 f"contribution order {report['contribution']['top']['residual_norm']:.4g}, {best_txt}; "
                 f"last {s} (entry order) {report['entry']['last']['residual_norm']:.4g}")
    other = "contribution" if kind == "entry" else "entry"
    lines.append(f"{other} order: {' '.join(map(str, report[other]['order']))}")
    if stability is not None:
        lines.append(f"stability ({stability.n_resamples} resamples, {stability.scheme}, {stability.mode}): "
                     f"{stability.verdict}")
        shown = [f for i, f in enumerate(stability.reference)
                 if i < stability.top_k or stability.top_k_frequency[f] > 0][:12]
        freq = ", ".join(f"#{f} {100 * stability.top_k_frequency[f]:.0f} %" for f in shown)
        rest = len(stability.reference) - len(shown)
        lines.append(f"  share of resamples with the feature in the top {stability.top_k}: {freq}"
                     + (f" (the other {rest}: 0 %)" if rest and all(
                         stability.top_k_frequency[f] == 0 for f in stability.reference if f not in shown)
                        else f" (+{rest} more, see --json)" if rest else ""))
    return "\n".join(lines)


def _write(path: Path, text: str) -> None:
    try:
        from app.io import atomic_write  # harden's atomic writes
    except ImportError:  # pragma: no cover - before app.io lands
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
        return
    atomic_write(path, text)


def run(args: argparse.Namespace) -> int:
    """``lsdp rank``: print the ranking; with --top/-o write a model file; --stability."""
    from app.jobs.ranking import RankOptions, StabilityOptions, rank_primitive

    path = Path(args.model)
    prim = _load_model(path)
    if args.top is not None and not args.output:
        raise UserError("--top K needs -o OUT (the model file of the K best features)")
    if args.top is not None and args.top > prim.n_features:
        raise UserError(f"--top {args.top}: the model has only {prim.n_features} features")
    if args.output and Path(args.output).is_dir():
        raise UserError(f"{args.output}: is a directory, expected a file name for the model")
    t, qs, target = _demonstrations(prim, args)
    if args.stability and qs is None:
        raise UserError(f"{path}: --stability needs the demonstration(s) the model was fitted to: "
                        "pass --data FILE...")
    stability_options = None if not args.stability else StabilityOptions(
        n_resamples=args.resamples, top_k=args.top or args.stability_k, mode=args.mode, order=args.order,
        seed=args.seed)
    options = RankOptions(order=args.order, top=args.top, provenance=bool(args.output), stability=stability_options)

    def progress(done: int, total: int) -> None:
        if args.quiet:
            return
        if sys.stderr.isatty():
            print(f"\rstability: resample {done}/{total}", end="\n" if done == total else "",
                  file=sys.stderr, flush=True)
        elif done == total or done % 10 == 0:
            print(f"stability: resample {done}/{total}", file=sys.stderr, flush=True)

    result = rank_primitive(prim, t, qs, options, progress)
    pr, order, curve, report, stability = result.problem, result.order, result.curve, result.report, result.stability
    rows = _rows(prim, order, curve)
    written = None
    if args.output:
        out = Path(args.output)
        _write(out, result.model.to_json(indent=2) + "\n")
        written = str(out)
    if args.json:
        doc = {"model": str(path), "method": prim.method, "n_features": prim.n_features, "target": pr.target,
               "order_kind": args.order, "features": rows, "curve": curve.to_dict(), "top_vs_last": report,
               "stability": None if stability is None else stability.to_dict(), "written": written}
        print(json.dumps(doc, indent=2, allow_nan=False))
    else:
        print(_text(str(path), prim, target, args.order, rows, report, stability))
        if written:
            what = f"the top {args.top} features" if args.top is not None else "the ranking provenance"
            print(f"wrote {written} ({what})")
    if args.stability and stability is not None and stability.cancelled:
        warn("stability stopped early")
    return 0
