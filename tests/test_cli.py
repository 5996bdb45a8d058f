"""The ``lsdp`` command line, end to end in subprocesses."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.data.formats import write_npz
from app.data.recording import Demonstration
from app.data.synthetic import SESSION_MOVES, teach_in_session
from test_formats import BAD_CASES

REPO = Path(__file__).resolve().parents[1]
LSDP = [sys.executable, "-m", "app.cli"]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def run(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*LSDP, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout)


def run_here(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``lsdp ARGS`` through ``app.cli.main`` in this process (same code path, no start-up cost)."""
    import contextlib
    import io

    from app.cli import main

    out, err = io.StringIO(), io.StringIO()
    old = Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(args))
    finally:
        os.chdir(old)
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


def assert_user_error(res: subprocess.CompletedProcess[str], *fragments: str) -> None:
    assert res.returncode == 1, (res.returncode, res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("lsdp: error:")]
    assert len(errors) == 1, res.stderr
    assert "Traceback" not in res.stderr
    for frag in fragments:
        assert frag in errors[0], (frag, errors[0])


@pytest.fixture(scope="module")
def short_demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first serve of the built-in session at 100 Hz (100 samples): a fast fit."""
    rec = teach_in_session(0)
    m = SESSION_MOVES[0]
    sl = slice(m.start_index - 25, m.start_index + 475, 5)
    q = rec.q[sl]
    demo = Demonstration(t=0.01 * np.arange(q.shape[0]), q=q, joint_names=rec.joint_names,
                         start=m.start_index - 25, stop=m.start_index + 475, source="synthetic")
    return write_npz(tmp_path_factory.mktemp("demo") / "serve1.npz", demo)


@pytest.fixture(scope="module")
def lsdp_model(short_demo: Path) -> Path:
    out = short_demo.parent / "model.json"
    res = run("train", str(short_demo), "--method", "lsdp", "--max-iter", "2", "-o", str(out), cwd=short_demo.parent)
    assert res.returncode == 0, res.stderr
    assert "iteration 1/2" in res.stderr and "features" in res.stderr and "cost" in res.stderr
    assert f"wrote {out}" in res.stdout
    return out


# --------------------------------------------------------------------------- usage


def run_many(argvs: list[list[str]], cwd: Path) -> list[subprocess.CompletedProcess[str]]:
    """Run several ``lsdp`` processes at once (their start-up dominates)."""
    procs = [subprocess.Popen([*LSDP, *a], cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for a in argvs]
    out = []
    for a, p in zip(argvs, procs, strict=True):
        stdout, stderr = p.communicate(timeout=120)
        out.append(subprocess.CompletedProcess(a, p.returncode, stdout, stderr))
    return out


def test_help_on_every_command(tmp_path: Path) -> None:
    commands = ["train", "compare", "segment", "export", "demo-data", "serve"]
    for command, res in zip(commands, run_many([[c, "--help"] for c in commands], tmp_path), strict=True):
        assert res.returncode == 0, (command, res.stderr)
        assert "usage:" in res.stdout.lower(), command


def test_usage_errors_exit_2(tmp_path: Path) -> None:
    none, choice, zero, top = run_many(
        [[], ["train", "x.txt", "--method", "nope", "-o", "m.json"], ["segment", "x.txt", "-d", "0", "-o", "out"],
         ["--help"]], tmp_path)
    assert none.returncode == 2 and "usage:" in none.stderr
    assert choice.returncode == 2 and "invalid choice" in choice.stderr
    assert zero.returncode == 2 and "expected a whole number >= 1" in zero.stderr
    assert top.returncode == 0
    for command in ("train", "compare", "segment", "export", "demo-data", "serve"):
        assert command in top.stdout


# --------------------------------------------------------------------------- demo-data and segment


@pytest.mark.parametrize("ext", ["npz", "csv", "txt"])
def test_demo_data_then_segment_finds_the_moves(ext: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    argvs = [["demo-data", f"session.{ext}"], ["segment", f"session.{ext}", "-d", str(len(SESSION_MOVES)), "-o", "demos"]]
    if ext == "npz":  # as separate processes
        for argv in argvs:
            res = run(*argv, cwd=tmp_path)
            assert res.returncode == 0, res.stderr
    else:  # the same through main() in this process (faster)
        from app.cli import main

        monkeypatch.chdir(tmp_path)
        for argv in argvs:
            assert main(argv) == 0
    assert (tmp_path / f"session.{ext}").is_file()
    files = sorted((tmp_path / "demos").glob("session_*.npz"))
    assert len(files) == len(SESSION_MOVES)
    for path, put in zip(files, SESSION_MOVES, strict=True):
        with np.load(path) as z:
            assert set(z.files) >= {"t", "q", "joint_names", "start", "stop"}
            start, stop = int(z["start"]), int(z["stop"])
            assert stop - start == 500 and z["q"].shape == (500, 7) and z["t"][0] == 0.0
            assert start <= put.start_index and stop >= put.stop_index - 20
            assert len(z["joint_names"]) == 7


def test_demo_data_bad_extension(tmp_path: Path) -> None:
    assert_user_error(run("demo-data", "session.json", cwd=tmp_path), "session.json", "expected .npz, .csv or .txt")


def test_segment_too_few_movements(tmp_path: Path) -> None:
    assert run_here("demo-data", "s.npz", cwd=tmp_path).returncode == 0
    assert_user_error(run_here("segment", "s.npz", "-d", "30", "-o", "out", cwd=tmp_path), "s.npz", "asked for 30")


# --------------------------------------------------------------------------- train and export


def test_train_lsdp_writes_a_valid_model(lsdp_model: Path) -> None:
    from app.core.model.primitive import Primitive

    prim = Primitive.from_json(lsdp_model.read_text())
    assert prim.method == "lsdp" and prim.n_joints == 7
    assert prim.joint_names[0] == "j1_base_yaw"
    assert prim.demonstrations[0]["n_samples"] == 100
    assert prim.demonstrations[0]["source"].endswith("serve1.npz")


@pytest.mark.parametrize("method", ["dmp", "ridge"])
def test_train_baselines(method: str, short_demo: Path, tmp_path: Path) -> None:
    out = tmp_path / f"{method}.json"
    res = run_here("train", str(short_demo), "--method", method, "-o", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads(out.read_text())["method"] == method


def test_train_needs_one_demo_for_lsdp(short_demo: Path, tmp_path: Path) -> None:
    res = run_here("train", str(short_demo), str(short_demo), "--method", "lsdp", "-o", "m.json", cwd=tmp_path)
    assert_user_error(res, "fits one demonstration, got 2", "--demo K", "clsdp")
    assert not (tmp_path / "m.json").exists()


def test_train_segment_pick_one(tmp_path: Path) -> None:
    assert run_here("demo-data", "s.npz", cwd=tmp_path).returncode == 0
    res = run_here("train", "s.npz", "--segment", "8", "--demo", "3", "--method", "ridge", "-o", "m.json",
                   cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    prov = json.loads((tmp_path / "m.json").read_text())["demonstrations"][0]
    assert prov["n_samples"] == 500 and abs(prov["start"] - SESSION_MOVES[2].start_index) < 50
    res = run_here("train", "s.npz", "--segment", "8", "--demo", "9", "--method", "ridge", "-o", "m.json", cwd=tmp_path)
    assert_user_error(res, "--demo 9", "only 8")


def test_train_ctrl_c_keeps_partial_model(short_demo: Path, tmp_path: Path) -> None:
    out = tmp_path / "partial.json"
    # cLSDP with tol 1e-300 runs all 200 iterations (~1 s); LSDP's feature step converges after 2
    # (~40 ms), so its fit could end before the signal arrives (then it hits the interpreter's exit)
    proc = subprocess.Popen(
        [*LSDP, "train", str(short_demo), "--method", "clsdp", "--max-iter", "200", "--tol", "1e-300",
         "--keep-partial", "-o", str(out)],
        cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert proc.stderr is not None
    line = proc.stderr.readline()  # the first progress line
    assert line.startswith("iteration 1/200"), line
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert "stopping after this iteration" in stderr and "Traceback" not in stderr
    assert "kept partial model" in stdout
    doc = json.loads(out.read_text())
    assert any("interrupted" in n for n in doc["notes"])


@pytest.fixture(scope="module")
def ridge_model(short_demo: Path) -> Path:
    out = short_demo.parent / "ridge.json"
    res = run_here("train", str(short_demo), "--method", "ridge", "-o", str(out), cwd=short_demo.parent)
    assert res.returncode == 0, res.stderr
    return out


@pytest.mark.parametrize("which", ["ridge", "lsdp"])
def test_export_pass(which: str, request: pytest.FixtureRequest, tmp_path: Path) -> None:
    model = request.getfixturevalue(f"{which}_model")
    out = tmp_path / "exported.json"
    res = (run if which == "lsdp" else run_here)("export", str(model), "--robot", "wam7", "-o", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "PASS" in res.stdout and out.is_file()
    assert "position" in res.stdout and "velocity" in res.stdout


def test_export_against_a_urdf(ridge_model: Path, tmp_path: Path) -> None:
    """--urdf checks against any arm: our upright WAM file passes (limits from the URDF);
    an arm of another joint count, or --joint-map without --urdf, is a one-line error."""
    from app.robots.registry import ROBOTS_DIR

    upright = ROBOTS_DIR / "wam7" / "wam7_upright.urdf"
    res = run_here("export", str(ridge_model), "--urdf", str(upright), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "PASS" in res.stdout and "(URDF)" in res.stdout
    arm = tmp_path / "arm2.urdf"
    arm.write_text(
        '<robot name="arm2"><link name="base"/><link name="l1"/><link name="tip"/>'
        '<joint name="a" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>'
        '<limit lower="-3" upper="3" effort="1" velocity="2"/></joint>'
        '<joint name="b" type="revolute"><parent link="l1"/><child link="tip"/><axis xyz="0 1 0"/>'
        '<limit lower="-2" upper="2" effort="1" velocity="2"/></joint></robot>'
    )
    res = run_here("export", str(ridge_model), "--urdf", str(arm), cwd=tmp_path)
    assert res.returncode == 1 and "2 joints" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    res = run_here("export", str(ridge_model), "--joint-map", "a=b", cwd=tmp_path)
    assert res.returncode == 1 and "--joint-map goes with --urdf" in res.stderr


def test_export_violation(ridge_model: Path, tmp_path: Path) -> None:
    lsdp_model = ridge_model
    # shift the elbow by 4 rad: far outside its limits
    doc = json.loads(lsdp_model.read_text())
    doc["intercepts"][3] = [v + 4.0 for v in doc["intercepts"][3]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    res = run_here("export", str(bad), "-o", str(tmp_path / "no.json"), cwd=tmp_path)
    forced = run_here("export", str(bad), "--force", "-o", str(tmp_path / "forced.json"), cwd=tmp_path)
    assert_user_error(res, "bad.json", "limit violation", "--force")
    assert "VIOLATION j4_elbow: position" in res.stdout
    assert not (tmp_path / "no.json").exists()
    assert forced.returncode == 0 and (tmp_path / "forced.json").is_file()
    assert "--force" in json.loads((tmp_path / "forced.json").read_text())["notes"][-1]


def test_export_bad_model_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from app.cli import main

    (tmp_path / "junk.json").write_text("{not json")
    (tmp_path / "empty.json").write_text("{}")
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe\x00")
    for name, frag in [("junk.json", "junk.json"), ("empty.json", "empty.json"),
                       ("missing.json", "no such file"), ("binary.json", "not a text file")]:
        code = main(["export", str(tmp_path / name)])
        err = capsys.readouterr().err
        assert_user_error(subprocess.CompletedProcess([], code, "", err), name, frag)


# --------------------------------------------------------------------------- compare


def test_compare_on_real_serves(serves_dir: Path, tmp_path: Path) -> None:
    """``lsdp compare`` on the five benchmark serves (the baselines and the frontier: seconds)."""
    files = [str(serves_dir / f"robot_{i}.txt") for i in (14, 15, 16, 17, 18)]
    res = run("compare", *files, "--json", "--methods", "dmp,ridge,frontier", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert [r["method"] for r in rows] == ["dmp", "ridge", "frontier"]
    assert all(r["n_demos"] == 5 for r in rows)
    assert rows[0]["parameters"].endswith("× 7")
    # the dumps' degenerate time stamps: said once for all five files, naming them (issue 10, defect 10)
    assert res.stderr.count("lsdp: warning:") == 1 and "Traceback" not in res.stderr
    assert "5 files (" in res.stderr and "robot_14.txt" in res.stderr and "and 2 more" in res.stderr
    assert "assumed a sample rate of 500 Hz" in res.stderr
    table = run_here("compare", files[0], "--methods", "dmp,ridge", cwd=tmp_path)
    assert table.returncode == 0, table.stderr
    assert "DMP" in table.stdout and "res. norm" in table.stdout


def test_compare_all_methods_on_the_five_serves(serves_dir: Path, tmp_path: Path) -> None:
    """Issue 3's acceptance command: ``lsdp compare robot_1{4..8}.txt`` prints Table 1."""
    files = [str(serves_dir / f"robot_{i}.txt") for i in (14, 15, 16, 17, 18)]
    res = run("compare", *files, "--json", cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert [r["method"] for r in rows] == ["lsdp", "clsdp", "dmp", "ridge", "frontier"]
    assert all(r["n_demos"] == 5 for r in rows)
    by = {r["method"]: r for r in rows}
    # LSDP is sparse and close to the frontier; ridge is smooth but fits poorly
    assert by["lsdp"]["residual_norm_mean"] < by["ridge"]["residual_norm_mean"]
    assert by["lsdp"]["frontier_ratio_mean"] < by["dmp"]["frontier_ratio_mean"]
    table = run("compare", *files, "--methods", "lsdp,frontier", cwd=tmp_path, timeout=600)
    assert table.returncode == 0, table.stderr
    assert "LSDP" in table.stdout and "acc. norm" in table.stdout and "vel. norm" in table.stdout


# --------------------------------------------------------------------------- bad files


# one of each kind of problem, as separate processes; all cases in-process below
SUBPROCESS_CASES = ("empty.txt", "text.txt", "nan.npz", "repeated.csv", "six.txt")


def test_bad_files_one_line_exit_1_in_subprocesses(tmp_path: Path) -> None:
    procs = []
    for name, content, n_joints, fragments in BAD_CASES:
        if name not in SUBPROCESS_CASES:
            continue
        folder = tmp_path / name.replace(".", "_")
        folder.mkdir()
        (folder / name).write_bytes(content)
        robot = ["--robot", "wam7"] if n_joints == 7 else ["--robot", "none"]
        procs.append((name, fragments, subprocess.Popen(
            [*LSDP, "train", name, "-o", "m.json", *robot], cwd=folder, env=ENV,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
    assert len(procs) == len(SUBPROCESS_CASES)
    for name, fragments, proc in procs:
        stdout, stderr = proc.communicate(timeout=120)
        assert_user_error(subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), name, *fragments)
    assert_user_error(run("train", "nope.txt", "-o", "m.json", cwd=tmp_path), "nope.txt", "no such file")


@pytest.mark.parametrize("command", ["train", "compare", "segment"])
def test_every_bad_file_is_one_line_exit_1(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Every bad-file case of test_formats through ``main()`` (the code path of the console script)."""
    from app.cli import main

    for name, content, n_joints, fragments in BAD_CASES:
        path = tmp_path / name
        path.write_bytes(content)
        robot = ["--robot", "wam7"] if n_joints == 7 else ["--robot", "none"]
        argv = {"train": ["train", str(path), "-o", str(tmp_path / "m.json")],
                "compare": ["compare", str(path)],
                "segment": ["segment", str(path), "-d", "1", "-o", str(tmp_path / "out")]}[command]
        code = main([*argv, *robot])
        err = capsys.readouterr().err
        assert_user_error(subprocess.CompletedProcess(argv, code, "", err), name, *fragments)
    assert not (tmp_path / "m.json").exists()


def test_serve_without_dashboard_or_with(tmp_path: Path) -> None:
    try:
        import app.ui.server  # noqa: F401
    except ModuleNotFoundError:
        assert_user_error(run("serve", "--port", "0", cwd=tmp_path), "dashboard")
    else:
        res = run("serve", "--help", cwd=tmp_path)
        assert res.returncode == 0


def test_main_in_process_returns_codes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from app.cli import main

    assert main(["demo-data", str(tmp_path / "s.npz")]) == 0
    assert main(["segment", str(tmp_path / "nope.npz"), "-d", "1", "-o", str(tmp_path)]) == 1
    assert "no such file" in capsys.readouterr().err
    assert main(["train"]) == 2
