"""``lsdp publish``: a static folder served by ``python -m http.server`` on 127.0.0.1 and opened in
headless Chromium plays its 3D recording (the canvas changes over time) and shows the runs' Table-1
numbers; no lsdp-studio server runs. Bad inputs are one-line errors; a foreign folder is not overwritten."""

from __future__ import annotations

import dataclasses
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.core import DMP, LSDP
from app.core.model.metrics import parameter_label
from app.data.synthetic import SESSION_MOVES, teach_in_session
from app.store import Store

from ui_helpers import CHROMIUM, CHROMIUM_ARGS, require_chromium


@pytest.fixture(scope="module")
def published(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A store with one LSDP run, a DMP model file, both published into one folder."""
    base = tmp_path_factory.mktemp("publish")
    store = Store(base / "session.sqlite")
    rec = teach_in_session()
    rec_id = store.add_recording(rec, "session")
    starts = [m.start_index for m in SESSION_MOVES[:2]]
    demo_ids = store.add_demonstrations(rec_id, [(s, s + 300) for s in starts])
    demo = store.get_demonstration(demo_ids[0])
    prim = dataclasses.replace(LSDP().fit(demo.t, demo.q).primitive_, joint_names=demo.joint_names)
    run_id = store.create_run("lsdp", prim.lambda1, prim.lambda2, [demo_ids[0]])
    store.save_primitive(run_id, prim)
    store.update_run(run_id, status="done")
    store.close()
    d2 = rec.q[starts[1]:starts[1] + 300]
    dmp = DMP(joint_names=rec.joint_names).fit(rec.t[:300] - rec.t[0], d2).primitive_
    model = base / "dmp <serve>.json"
    model.write_text(dmp.to_json())
    out = base / "site"
    assert main(["publish", "--store", str(base / "session.sqlite"), str(run_id), str(model), "-o", str(out),
                 "--title", "Serves & <tests>", "--fps", "20"]) == 0
    return {"out": out, "run_id": run_id, "prim": prim, "dmp": dmp, "model": model, "store": base / "session.sqlite"}


def test_folder_layout(published: dict) -> None:
    out = published["out"]
    key = f"run-{published['run_id']}"
    for rel in ("index.html", "viewer/index.html", f"scenes/{key}.viser", "scenes/model-dmp__serve_.viser",
                "assets/style.css", "assets/logo.svg", f"img/{key}-positions.svg", f"img/{key}-ranking.svg",
                f"data/{key}.json", f"data/{key}.hpp", "data/table1.csv", "data/table1.tex", ".lsdp-publish"):
        assert (out / rel).is_file(), rel
    page = (out / "index.html").read_text()
    assert "Serves &amp; &lt;tests&gt;" in page and "<tests>" not in page  # escaped
    assert f"viewer/index.html?playbackPath=../scenes/{key}.viser" in page
    # the published model file is the run's primitive
    from app.core.model.primitive import Primitive

    assert Primitive.from_json((out / "data" / f"{key}.json").read_text()) == published["prim"]


def test_publish_refuses_bad_input(published: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("keep me")
    cases = [
        (["publish", str(published["model"]), "-o", str(foreign)], "not empty"),
        (["publish", "--store", str(published["store"]), "99", "-o", str(tmp_path / "x")], "no run 99"),
        (["publish", str(tmp_path / "missing.json"), "-o", str(tmp_path / "x")], "no such file"),
        (["publish", "--store", str(tmp_path / "none.sqlite"), "1", "-o", str(tmp_path / "x")], "no such store"),
    ]
    for argv, fragment in cases:
        assert main(argv) == 1, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and fragment in err[0], (argv, err)
    assert (foreign / "thesis.tex").read_text() == "keep me"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.browser
def test_published_page_plays_in_chromium(published: dict) -> None:
    require_chromium()
    from PIL import Image
    from playwright.sync_api import sync_playwright

    port = _free_port()
    server = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1",
                               "--directory", str(published["out"])],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
            page = browser.new_context(viewport={"width": 1400, "height": 1000}).new_page()
            deadline = time.time() + 30
            while True:
                try:
                    page.goto(f"http://127.0.0.1:{port}/index.html")
                    break
                except Exception:
                    if time.time() > deadline:
                        raise
                    time.sleep(0.3)
            # Table 1: the numbers are the run's
            prim, key = published["prim"], f"run-{published['run_id']}"
            row = page.locator(f'section.overview tr[data-run="{key}"]')
            for metric in ("velocity_norm", "acceleration_norm", "residual_norm"):
                cell = row.locator(f'td[data-metric="{metric}"]')
                assert float(cell.get_attribute("data-value")) == prim.metrics[metric]
                digits = 3 if metric == "residual_norm" else 1
                assert cell.inner_text().strip() == f"{prim.metrics[metric]:.{digits}f}"
            assert row.locator('td[data-metric="parameters"]').inner_text().strip() == parameter_label(prim)
            assert page.locator("img.logo").evaluate("img => img.naturalWidth") > 0
            # the 3D view plays: the run's viewer canvas changes over time
            page.locator(f'section[data-run="{key}"] iframe').scroll_into_view_if_needed()
            frame = page.frame_locator(f'section[data-run="{key}"] iframe')
            canvas = frame.locator("canvas").first
            canvas.wait_for(timeout=60_000)

            def shot() -> np.ndarray:
                import io

                img = np.asarray(Image.open(io.BytesIO(canvas.screenshot())).convert("L"), dtype=np.int16)
                h, w = img.shape
                img[: int(0.4 * h), : int(0.45 * w)] = 0  # the "software WebGL" notice's corner
                return img

            deadline = time.time() + 60
            first = shot()
            while first.std() <= 5 and time.time() < deadline:  # until the recording is loaded and drawn
                time.sleep(0.5)
                first = shot()
            assert first.std() > 5  # the robot and the table, not a blank canvas
            changed, deadline = 0, time.time() + 40
            while changed <= 300 and time.time() < deadline:
                time.sleep(0.5)
                changed = int(np.count_nonzero(np.abs(shot() - first) > 8))
            assert changed > 300, changed  # pixels that changed: the arm moved between two pictures
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_published_table_csv_matches(published: dict) -> None:
    text = (published["out"] / "data" / "table1.csv").read_text().splitlines()
    header, first = text[0].split(","), text[1].split(",")
    row = dict(zip(header, first, strict=True))
    assert float(row["residual_norm"]) == pytest.approx(published["prim"].metrics["residual_norm"], rel=1e-6)
    marker = json.loads((published["out"] / ".lsdp-publish").read_text())
    assert marker["runs"][0] == f"run-{published['run_id']}"


def test_static_assets_and_titlebar_brand() -> None:
    import base64

    from app.export.assets import asset_path, read_asset, titlebar_config

    conf = titlebar_config()
    light = conf["image"]["image_url_light"]
    assert light.startswith("data:image/svg+xml;base64,")
    assert base64.b64decode(light.split(",", 1)[1]) == read_asset("logo.svg")
    assert b"lsdp" in read_asset("logo-dark.svg")
    for name in ("publish/index.html", "publish/run.html", "publish/style.css", "icons/favicon.svg"):
        assert asset_path(name).is_file()
    with pytest.raises(FileNotFoundError):
        asset_path("../pyproject.toml")
