"""Figures out: plots as CSV/SVG/PNG, the runs table as CSV/LaTeX (app.export.figures)."""

from __future__ import annotations

import csv
import io
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from app.core import LSDP
from app.core.evaluate import frontier
from app.core.evaluate.compare import compare
from app.export import figures as F


def _wave(n: int = 200, joints: int = 3) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 1.0, n)
    q = np.column_stack([np.sin(2 * np.pi * (k + 1) * t) * (k + 1) for k in range(joints)])
    return t, q


def test_joint_plot_csv_is_wide_and_round_trips_every_value() -> None:
    t, q = _wave()
    fit = q + 0.01
    plot = F.joint_plot(t, ["a", "b", "c"], [("demonstration", q), ("run 3", fit, "#ff0000", "dashed")])
    rows = list(csv.reader(io.StringIO(F.to_csv(plot))))
    assert rows[0][0] == "t [s]"
    assert rows[0][1:] == [f"{j} | {s}" for j in "abc" for s in ("demonstration", "run 3")]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (t.size, 1 + 6)
    np.testing.assert_array_equal(data[:, 0], t)  # repr() keeps every digit
    np.testing.assert_array_equal(data[:, 1::2], q)
    np.testing.assert_array_equal(data[:, 2::2], fit)


def test_csv_is_long_when_curves_have_different_x_and_nan_is_empty() -> None:
    a = F.Curve("a", [0.0, 1.0], [1.0, float("nan")])
    b = F.Curve("b", [0.0, 0.5, 1.0], [2.0, 3.0, 4.0])
    rows = list(csv.reader(io.StringIO(F.to_csv(F.Plot("p", [F.Panel("one", "x", "y", [a, b])], notes=["hi"])))))
    assert rows[0] == ["# hi"]
    assert rows[1] == ["panel", "curve", "x", "y"]
    assert rows[2:] == [["one", "a", "0.0", "1.0"], ["one", "a", "1.0", ""], ["one", "b", "0.0", "2.0"],
                        ["one", "b", "0.5", "3.0"], ["one", "b", "1.0", "4.0"]]


def test_svg_is_an_svg_document_with_the_title_and_labels() -> None:
    t, q = _wave(joints=2)
    svg = F.to_image(F.joint_plot(t, ["shoulder", "elbow"], [("demonstration", q)], derivative=2), "svg")
    root = ET.fromstring(svg)
    assert root.tag.endswith("svg")
    texts = ["".join(e.itertext()) for e in root.iter() if e.tag.endswith("text")]
    assert "Joint accelerations" in texts and "shoulder" in texts and "elbow" in texts
    assert "acceleration [rad/s²]" in texts
    again = F.to_image(F.joint_plot(t, ["shoulder", "elbow"], [("demonstration", q)], derivative=2), "svg")
    assert again == svg  # reproducible: no date, fixed hash salt


def test_png_has_the_png_signature_and_grows_with_panels() -> None:
    t, q = _wave(joints=4)
    one = F.to_image(F.joint_plot(t, ["a"], [("d", q[:, :1])]), "png")
    four = F.to_image(F.joint_plot(t, list("abcd"), [("d", q)]), "png")
    assert one[:8] == b"\x89PNG\r\n\x1a\n" and four[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(four) > len(one)


def test_bad_inputs_are_named() -> None:
    t, q = _wave()
    with pytest.raises(ValueError, match="series 'fit': shape"):
        F.joint_plot(t, ["a", "b"], [("fit", q)])
    with pytest.raises(ValueError, match="image format 'gif'"):
        F.to_image(F.joint_plot(t, list("abc"), [("d", q)]), "gif")
    with pytest.raises(ValueError, match="x has 2 values but y has 3"):
        F.Curve("c", [0, 1], [0, 1, 2])


def test_ranking_path_plot_follows_the_rank_order() -> None:
    t, q = _wave(n=120, joints=2)
    model = LSDP().fit(t, q)
    ranking = model.primitive_.ranking
    assert ranking is not None
    plot = F.ranking_path_plot(ranking, top=3)
    curves = plot.panels[0].curves
    order = ranking["order"]
    assert [c.label for c in curves] == [f"#{r + 1} feature {j}" for r, j in enumerate(order[:3])]
    np.testing.assert_allclose(curves[0].y, np.asarray(ranking["curves"])[order[0]])
    assert F.to_image(plot, "svg").startswith(b"<?xml")


def test_tradeoff_plot_draws_runs_over_the_frontier() -> None:
    t, q = _wave(n=150, joints=2)
    fc = frontier.frontier_curve(t, q, n_lams=15)
    runs = [{"label": "LSDP", "residual_norm": 0.5, "acceleration_norm": 300.0},
            {"label": "LSDP", "residual_norm": 0.2, "acceleration_norm": 400.0},
            {"label": "DMP", "residual_norm": 0.3, "acceleration_norm": 500.0}]
    plot = F.tradeoff_plot(runs, fc)
    assert plot.title == "Trade-off and frontier"
    labels = [c.label for c in plot.panels[0].curves]
    assert labels == ["frontier (least acceleration)", "LSDP", "DMP"]
    lsdp = plot.panels[0].curves[1]
    assert lsdp.kind == "points" and list(lsdp.x) == [0.5, 0.2]
    rows = list(csv.reader(io.StringIO(F.to_csv(plot))))
    assert rows[0] == ["panel", "curve", "x", "y"] and ["Trade-off and frontier", "DMP", "0.3", "500.0"] in rows


def test_runs_table_csv_and_latex_from_compare_rows() -> None:
    demos = [_wave(n=150, joints=2), _wave(n=150, joints=2)]
    demos[1] = (demos[1][0], demos[1][1] * 0.9)
    rows = compare(demos, methods=["lsdp", "dmp"])
    text = F.runs_table_csv(rows)
    table = list(csv.DictReader(io.StringIO(text)))
    assert [r["method"] for r in table] == ["lsdp", "dmp"]
    assert float(table[0]["residual_norm"]) == pytest.approx(rows[0]["residual_norm_mean"])
    assert float(table[1]["acceleration_norm_std"]) == pytest.approx(rows[1]["acceleration_norm_std"])
    tex = F.runs_table_latex(rows, caption="Serves 14_18 & co")
    assert tex.startswith(r"\begin{table}") and r"\toprule" in tex and tex.rstrip().endswith(r"\end{table}")
    body = [ln for ln in tex.splitlines() if ln.endswith(r"\\") and "Method" not in ln]
    assert len(body) == 2
    assert body[0].count("&") == 3 and r"$\pm$" in body[0]
    assert r"Serves 14\_18 \& co" in tex  # escaped


def test_runs_table_latex_of_single_runs_has_no_pm() -> None:
    tex = F.runs_table_latex([{"label": "run #4 (λ1=0.1)", "n_parameters": 63, "acceleration_norm": 480.25,
                               "residual_norm": 0.4567}])
    row = [ln for ln in tex.splitlines() if ln.startswith("run")][0]
    assert row == r"run \#4 ($\lambda$1=0.1) & 63.0 & 480.25 & 0.457 \\"
