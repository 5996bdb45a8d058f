"""``lsdp export`` with the collision check: a colliding model is refused (one line on stderr naming the
bodies' count), --force writes it with a note, --scene configures obstacles, --no-collision skips."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.core import RidgeRBF
from app.data.synthetic import SESSION_MOVES, teach_in_session
from app.robots import get_robot


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rec = teach_in_session()
    i = SESSION_MOVES[2].start_index
    prim = RidgeRBF().fit(rec.t[i:i + 500] - rec.t[i], rec.q[i:i + 500]).primitive_
    prim = dataclasses.replace(prim, joint_names=rec.joint_names)
    path = tmp_path_factory.mktemp("export") / "serve.json"
    path.write_text(prim.to_json())
    return path


def _lamp_scene(model: Path, tmp_path: Path) -> Path:
    """A scene file with a box where the racket passes lowest."""
    from app.core.model.primitive import Primitive

    prim = Primitive.from_json(model.read_text())
    robot = get_robot("wam7", "lab", load_meshes=False)
    path = robot.fk_path(prim.evaluate(np.linspace(prim.t_start, prim.t_end, 101)))
    low = path[np.argmin(path[:, 2])]
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"obstacles": [{"name": "mount", "shape": "box", "size": [0.5, 0.4, 0.03],
                                                "xyz": [0, 0, 0.015]},
                                               {"name": "lamp", "size": [0.3, 0.3, 0.05], "xyz": list(low)}]}))
    return scene


def test_export_reports_collision_and_refuses(model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(model)]) == 0
    out = capsys.readouterr().out
    assert "collisions PASS" in out and "minimum clearance" in out
    scene = _lamp_scene(model, tmp_path)
    target = tmp_path / "out.json"
    assert main(["export", str(model), "--scene", str(scene), "-o", str(target)]) == 1
    captured = capsys.readouterr()
    assert "COLLISION racket hits lamp" in captured.out or "COLLISION holder hits lamp" in captured.out
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "collision(s)" in err[0] and "--force" in err[0] and "limit" not in err[0]
    assert not target.exists()
    assert main(["export", str(model), "--scene", str(scene), "--force", "-o", str(target)]) == 0
    notes = json.loads(target.read_text())["notes"]
    assert "--force" in notes[-1] and "lamp" in notes[-1]
    capsys.readouterr()
    assert main(["export", str(model), "--scene", str(scene), "--no-collision"]) == 0
    out = capsys.readouterr().out
    assert "collisions NOT CHECKED: switched off" in out and "COLLISION" not in out


@pytest.mark.parametrize("content, fragment", [
    ("{broken", "not valid JSON"),
    ('{"obstacles": [{"name": "x", "shape": "cone"}]}', "shape 'cone' unknown"),
    ('{"margins": 1}', "unknown key"),
])
def test_export_bad_scene_is_one_line(model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      content: str, fragment: str) -> None:
    scene = tmp_path / "bad.json"
    scene.write_text(content)
    assert main(["export", str(model), "--scene", str(scene)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.json" in err[0] and fragment in err[0]
    assert main(["export", str(model), "--scene", str(tmp_path / "missing.json")]) == 1
    assert "no such file" in capsys.readouterr().err
