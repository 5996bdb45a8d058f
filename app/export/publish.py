"""``lsdp publish``: a static review page of runs that any web server can host.

:func:`publish` writes a folder entered at ``DIR/index.html``::

    index.html            the page: Table 1 of all runs, then one section per run
    assets/               style, logo, icons (from the app's static/ folder)
    viewer/index.html     viser's client build (from the installed viser package)
    scenes/<run>.viser    the run's 3D playback, viser's scene recording (app.export.recording)
    img/<run>-*.svg       joint positions and accelerations (demonstration vs primitive), ranking path
    data/<run>.json|.hpp  the model file and its C++ header; table1.csv / table1.tex

Each run's section embeds ``viewer/index.html?playbackPath=../scenes/<run>.viser``
(the client fetches and loops the recording), the run's Table-1 numbers (each
cell carries its exact value in ``data-value``), the limit and collision
check against the robot, the images and the downloads. Nothing needs an
lsdp-studio server. User text (names, sources, notes) is HTML-escaped.
"""

from __future__ import annotations

import html
import json
import math
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.core.model.metrics import parameter_label, table1
from app.core.model.primitive import Primitive
from app.export.assets import asset_path, read_asset

FloatArray = NDArray[np.float64]

__all__ = ["PublishError", "PublishedRun", "publish", "runs_from_store", "run_from_model", "viser_client_build"]

MARKER = ".lsdp-publish"
METHOD_LABELS = {"lsdp": "LSDP", "clsdp": "cLSDP", "dmp": "DMP", "ridge": "l2-regularised RBF"}
#: Table-1 columns: (metric key, header, format).
COLUMNS = (("velocity_norm", "vel. norm", "{:.1f}"), ("acceleration_norm", "acc. norm", "{:.1f}"),
           ("residual_norm", "res. norm", "{:.3f}"))


class PublishError(ValueError):
    """Publishing cannot go on (bad output folder, missing run, no viser client build)."""


@dataclass
class PublishedRun:
    """One run to publish.

    Attributes
    ----------
    key : str
        File-name-safe id (``run-3``, ``model-serve14``).
    title : str
    primitive : Primitive
    demonstrations : list of (t, q)
        The demonstrations it was trained on (t from 0 [s], q (N, n) in the
        primitive's column order); empty for a bare model file.
    source : str
        Where it came from (store path and run id, or the model file).
    lambdas : tuple of float or None
        The run's λ1, λ2 as stored (None for a model file: the model's own).
    """

    key: str
    title: str
    primitive: Primitive
    demonstrations: list[tuple[FloatArray, FloatArray]] = field(default_factory=list)
    source: str = ""
    lambdas: tuple[float, float] | None = None


def viser_client_build() -> Path:
    """viser's built client (``viser/client/build/index.html`` of the installed package)."""
    import viser

    path = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
    if not path.is_file():
        raise PublishError(f"viser's client build is missing ({path}); reinstall viser")
    return path


def runs_from_store(store: Any, run_ids: Sequence[int] | None = None) -> list[PublishedRun]:
    """The finished runs of a store (all done runs when ``run_ids`` is None), with their demonstrations.

    Raises
    ------
    PublishError
        A run id that is not in the store, or one without a primitive.
    """
    if run_ids is None:
        # training runs only: sweeps and ranking checks are analyses, not primitives to hand off
        runs = [r for r in store.list_runs("done", history=False, kind="training") if r.primitive_id is not None]
        if not runs:
            raise PublishError(f"{store.path}: no finished runs to publish")
    else:
        runs = []
        for rid in run_ids:
            try:
                runs.append(store.get_run(int(rid)))
            except KeyError:
                raise PublishError(f"{store.path}: no run {rid}") from None
    out = []
    for run in runs:
        prim = store.primitive_for_run(run.id)
        if prim is None:
            raise PublishError(f"{store.path}: run {run.id} has no primitive (status {run.status})")
        demos = []
        for demo_id in run.demo_ids:
            try:
                d = store.get_demonstration(demo_id)
            except KeyError:
                continue  # deleted since: the page shows the primitive alone
            q = np.asarray(d.q, dtype=np.float64)
            names = tuple(d.joint_names)
            if set(names) == set(prim.joint_names) and names != prim.joint_names:
                q = q[:, [names.index(n) for n in prim.joint_names]]
            demos.append((np.asarray(d.t, dtype=np.float64), q))
        label = METHOD_LABELS.get(prim.method, prim.method)
        out.append(PublishedRun(f"run-{run.id}", f"Run {run.id}: {label}", prim, demos,
                                f"{store.path}, run {run.id}", (float(run.lambda1), float(run.lambda2))))
    return out


def run_from_model(path: str | Path) -> PublishedRun:
    """A model file as a run (no demonstrations)."""
    p = Path(path)
    try:
        prim = Primitive.from_json(p.read_bytes())
    except FileNotFoundError:
        raise PublishError(f"{p}: no such file") from None
    except OSError as err:
        raise PublishError(f"{p}: cannot read ({err.strerror or err})") from None
    except ValueError as err:
        raise PublishError(f"{p}: {err}") from None
    stem = "".join(c if c.isalnum() or c in "-_" else "_" for c in p.stem) or "model"
    return PublishedRun(f"model-{stem}", f"{p.name}: {METHOD_LABELS.get(prim.method, prim.method)}", prim, [],
                        str(p))


# ----------------------------------------------------------------------------- pieces of the page


def _esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _fill(template: str, **values: str) -> str:
    """Replace ``{{name}}`` placeholders (values are HTML already)."""
    for key, value in values.items():
        template = template.replace("{{" + key + "}}", value)
    return template


def _cell(value: Any, fmt: str, metric: str) -> str:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(float(value)):
        return f'<td data-metric="{metric}">–</td>'
    return f'<td data-metric="{metric}" data-value="{float(value)!r}">{_esc(fmt.format(float(value)))}</td>'


def _metrics(run: PublishedRun) -> dict[str, Any]:
    """The run's Table-1 metrics: the primitive's own (as the dashboard's runs table shows them);
    recomputed on the demonstrations when the model file has none."""
    m = dict(run.primitive.metrics or {})
    if run.demonstrations and not all(k in m for k, _, _ in COLUMNS):
        per = [table1(run.primitive, t, q, demo=min(j, run.primitive.n_demos - 1))
               for j, (t, q) in enumerate(run.demonstrations)]
        for key, _, _ in COLUMNS:
            m[key] = float(np.mean([p[key] for p in per]))
    return m


def _table_rows(run: PublishedRun, *, per_demo: bool) -> list[str]:
    prim, m = run.primitive, _metrics(run)
    label = METHOD_LABELS.get(prim.method, prim.method)
    rows = [f'<tr data-run="{_esc(run.key)}"><td>{_esc(run.title if not per_demo else label)}</td>'
            f'<td data-metric="parameters" data-value="{_esc(m.get("n_parameters", ""))}">'
            f'{_esc(parameter_label(prim))}</td>'
            + "".join(_cell(m.get(key), fmt, key) for key, _, fmt in COLUMNS) + "</tr>"]
    if per_demo and isinstance(m.get("residual_norm_per_demo"), list):
        for j in range(len(m["residual_norm_per_demo"])):
            rows.append(f'<tr class="demo" data-demo="{j}"><td>demonstration {j}</td><td></td>'
                        + "".join(_cell((m.get(f"{key}_per_demo") or [None] * (j + 1))[j], fmt, key)
                                  for key, _, fmt in COLUMNS) + "</tr>")
    return rows


def _table(rows: list[str]) -> str:
    head = "<tr><th>method</th><th>parameters</th>" + "".join(f"<th>{_esc(h)}</th>" for _, h, _ in COLUMNS) + "</tr>"
    return f'<table class="table1"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'


def _download(href: str, label: str) -> str:
    return f'<a href="{_esc(href)}" download><img src="assets/download.svg" alt="">{_esc(label)}</a>'


def _meta(run: PublishedRun) -> str:
    prim = run.primitive
    parts = [f"{prim.n_joints} joints", f"{prim.t_end - prim.t_start:g} s"]
    if prim.method != "dmp":
        l1, l2 = run.lambdas if run.lambdas is not None else (prim.lambda1, prim.lambda2)
        parts.append(f"λ1 = {l1:.3g}, λ2 = {l2:.3g}")
    parts.append(f"{len(run.demonstrations) or 'no'} demonstration(s) with data")
    srcs = [str(d.get("source")) for d in prim.demonstrations if d.get("source")]
    if srcs:
        parts.append("trained on " + ", ".join(Path(s).name for s in srcs[:4]) + (" …" if len(srcs) > 4 else ""))
    parts.append(f"from {run.source}")
    return _esc(" · ".join(parts))


def _figures(run: PublishedRun, out: Path) -> tuple[str, list[str]]:
    """Images (SVG) and their CSV next to them; returns the HTML and the download links."""
    from app.export.figures import joint_plot, ranking_path_plot, to_csv, to_image

    prim = run.primitive
    t = np.linspace(prim.t_start, prim.t_end, 400)
    imgs, links = [], []
    for der, what in ((0, "positions"), (2, "accelerations")):
        series: list[tuple[Any, ...]] = []
        if run.demonstrations:
            td, qd = run.demonstrations[0]
            if der == 0:
                series.append(("demonstration", np.stack([np.interp(t, td, c) for c in qd.T], axis=1), "#eb781e"))
            else:
                acc = np.gradient(np.gradient(qd, td, axis=0), td, axis=0)
                series.append(("demonstration (finite differences)",
                               np.stack([np.interp(t, td, c) for c in acc.T], axis=1), "#eb781e"))
        series.append(("primitive", prim.evaluate(t, der, 0), "#2878ff"))
        plot = joint_plot(t, prim.joint_names, series, derivative=der,
                          title=f"{run.title}: joint {what}" + (" (demonstration 0)" if prim.n_demos > 1 else ""))
        name = f"{run.key}-{what}"
        (out / "img" / f"{name}.svg").write_bytes(to_image(plot, "svg"))
        (out / "data" / f"{name}.csv").write_text(to_csv(plot), encoding="utf-8")
        imgs.append(f'<img src="img/{_esc(name)}.svg" alt="{_esc(run.title)}: joint {what}" loading="lazy">')
        links.append(_download(f"data/{name}.csv", f"{what} (CSV)"))
    ranking = prim.ranking or {}
    if ranking.get("curves") and ranking.get("x_norm"):
        try:
            plot = ranking_path_plot(ranking)
        except ValueError:
            plot = None
        if plot is not None:
            name = f"{run.key}-ranking"
            (out / "img" / f"{name}.svg").write_bytes(to_image(plot, "svg"))
            imgs.append(f'<img src="img/{_esc(name)}.svg" alt="{_esc(run.title)}: ranking path" loading="lazy">')
    return '<div class="figures">' + "".join(imgs) + "</div>", links


def _prepare_folder(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise PublishError(f"-o {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not (out / MARKER).is_file() and not overwrite:
            raise PublishError(f"-o {out}: the folder is not empty and was not written by lsdp publish; "
                               "choose an empty or new folder")
        for sub in ("scenes", "img", "data", "assets", "viewer"):
            if (out / sub).is_dir():
                shutil.rmtree(out / sub)
    for sub in ("scenes", "img", "data", "assets", "viewer"):
        (out / sub).mkdir(parents=True, exist_ok=True)


def publish(
    runs: Sequence[PublishedRun],
    out: str | Path,
    robot: Any,
    *,
    scene: Any = None,
    title: str | None = None,
    fps: float = 30.0,
    overwrite: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Write the static review folder (see the module docstring).

    Parameters
    ----------
    runs : sequence of PublishedRun
    out : path
        The folder (created; an existing one must be empty or an earlier
        ``lsdp publish`` output, unless ``overwrite``).
    robot : app.robots.Robot
        With its visual meshes (the 3D view); limits and collisions are
        checked against it.
    scene : CollisionScene, optional
        Obstacles (default: the robot's).
    title : str, optional
    fps : float
        Frame rate of the recordings.
    overwrite : bool
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    Path
        ``out/index.html``.
    """
    from app.export.check import check_export
    from app.export.cpp import cpp_header, namespace_from
    from app.export.figures import runs_table_csv, runs_table_latex
    from app.export.recording import record_run

    import viser

    if not runs:
        raise PublishError("nothing to publish: give run ids or model files")
    keys = [r.key for r in runs]
    if len(set(keys)) != len(keys):
        raise PublishError(f"two runs share the name {sorted({k for k in keys if keys.count(k) > 1})}")
    say = progress or (lambda _line: None)
    out = Path(out)
    _prepare_folder(out, overwrite)
    shutil.copyfile(viser_client_build(), out / "viewer" / "index.html")
    for name, target in (("logo.svg", "logo.svg"), ("icons/favicon.svg", "favicon.svg"),
                         ("icons/download.svg", "download.svg"), ("publish/style.css", "style.css")):
        (out / "assets" / target).write_bytes(read_asset(name))
    run_template = asset_path("publish/run.html").read_text(encoding="utf-8")
    page_template = asset_path("publish/index.html").read_text(encoding="utf-8")

    sections, overview, table_rows = [], [], []
    for run in runs:
        prim = run.primitive
        started = time.perf_counter()
        robot.check_joint_count(prim.n_joints, run.source or run.key)
        names, limits, _ = robot.limits_for(prim.joint_names, run.source or run.key)
        order = robot.column_order(names, run.source or run.key)
        check = check_export(prim, robot, scene)
        rec = record_run(robot, prim, run.demonstrations, joint_order=order, scene=scene, check=check, fps=fps)
        (out / "scenes" / f"{run.key}.viser").write_bytes(rec.data)
        figures, links = _figures(run, out)
        (out / "data" / f"{run.key}.json").write_text(prim.to_json(indent=2) + "\n", encoding="utf-8")
        (out / "data" / f"{run.key}.hpp").write_text(
            cpp_header(prim, namespace=namespace_from(run.key), check=check,
                       limits={k: list(v) for k, v in limits.items()}, source=run.source), encoding="utf-8")
        cam = "&".join([f"initialCameraPosition={','.join(f'{v:.3f}' for v in rec.camera_position)}",
                        f"initialCameraLookAt={','.join(f'{v:.3f}' for v in rec.camera_look_at)}",
                        "initialCameraUp=0,0,1"])
        viewer_src = f"viewer/index.html?playbackPath=../scenes/{run.key}.viser&{cam}"
        downloads = " ".join([_download(f"data/{run.key}.json", "model file (JSON)"),
                              _download(f"data/{run.key}.hpp", "C++ header"), *links])
        sections.append(_fill(
            run_template, key=_esc(run.key), heading=_esc(run.title), meta=_meta(run),
            viewer_src=_esc(viewer_src), table=_table(_table_rows(run, per_demo=True)),
            robot=_esc(robot.name), check=_esc(check.summary()),
            check_class="ok" if check.ok else "bad", downloads=downloads, figures=figures,
        ))
        overview += _table_rows(run, per_demo=False)
        m = _metrics(run)
        table_rows.append({"label": run.title, "method": prim.method, "parameters": parameter_label(prim),
                           **{k: m.get(k) for k in ("n_parameters", "velocity_norm", "acceleration_norm",
                                                    "residual_norm")}})
        say(f"{run.key}: {rec.n_frames} frames, {len(rec.data) / 1024:.0f} KiB scene; "
            f"{check.summary()} ({time.perf_counter() - started:.1f} s)")
    (out / "data" / "table1.csv").write_text(runs_table_csv(table_rows), encoding="utf-8")
    (out / "data" / "table1.tex").write_text(runs_table_latex(table_rows), encoding="utf-8")
    from importlib.metadata import PackageNotFoundError, version

    try:
        ours = version("lsdp-studio")
    except PackageNotFoundError:  # pragma: no cover - running from a plain checkout
        ours = "dev"
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    page = _fill(
        page_template,
        title=_esc(title or "lsdp-studio review"),
        subtitle=_esc(f"{len(runs)} run(s) on robot {robot.name}"
                      + (f" ({robot.mount} mount)" if getattr(robot, "mount", None) else "")),
        table=_table(overview),
        downloads=" ".join([_download("data/table1.csv", "Table 1 (CSV)"),
                            _download("data/table1.tex", "Table 1 (LaTeX)")]),
        runs="\n".join(sections),
        generated=_esc(stamp), version=_esc(ours), viser_version=_esc(viser.__version__),
    )
    index = out / "index.html"
    index.write_text(page, encoding="utf-8")
    (out / MARKER).write_text(json.dumps({"lsdp-studio": ours, "written": stamp,
                                          "runs": keys}) + "\n", encoding="utf-8")
    return index
