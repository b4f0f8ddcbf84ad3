"""The render and demo commands, and a clear line when no OpenGL can be had."""

import json

import pytest
from blendatten_app import cli
from blendatten_app.images import load_png
from cli_runner import run

from blendatten_core.cli import EXIT_SETUP


def test_render_a_pose(tmp_path):
    (tmp_path / "w.json").write_text(json.dumps({"weights": {"jawOpen": 0.8}}))
    (tmp_path / "sel.json").write_text(json.dumps({"selection": [{"vertex": 10, "axes": "x"}]}))
    out = tmp_path / "pose.png"
    result = run(
        "render",
        "--weights",
        tmp_path / "w.json",
        "--select",
        tmp_path / "sel.json",
        "--view",
        "three-quarter",
        "--size",
        "120x90",
        "--heatmap",
        tmp_path / "w.json",
        "--out",
        out,
    )
    assert result.returncode == 0, result.stderr
    image = load_png(out)
    assert image.shape == (90, 120, 3)
    assert "heat map" in result.stdout


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--size", "10x10"], "size must be between 16 and 8192"),
        (["--size", "big"], "expected WIDTHxHEIGHT"),
        (["--view", "top"], "invalid choice"),
    ],
)
def test_render_bad_options(tmp_path, extra, message):
    (tmp_path / "w.json").write_text(json.dumps({"weights": {}}))
    result = run("render", "--weights", tmp_path / "w.json", "--out", tmp_path / "p.png", *extra)
    assert result.returncode == 2 and message in result.stderr


def test_render_bad_files(tmp_path):
    (tmp_path / "w.json").write_text(json.dumps({"weights": {"jawOpn": 1}}))
    result = run("render", "--weights", tmp_path / "w.json", "--out", tmp_path / "p.png")
    assert result.returncode == 2 and "did you mean jawOpen" in result.stderr
    result = run("render", "--weights", tmp_path / "w.json", "--out", tmp_path / "p.jpg")
    assert result.returncode == 2 and "must be a .png" in result.stderr
    assert not (tmp_path / "p.png").exists()


def test_demo_command(tmp_path):
    result = run("demo", "--out", tmp_path / "demo", "--size", "64x64")
    assert result.returncode == 0, result.stderr
    assert str(tmp_path / "demo" / "figure_eyelid.png") in result.stdout
    assert len(json.loads((tmp_path / "demo" / "metrics.json").read_text())["panels"]) == 18


def test_no_egl_is_one_clear_line(monkeypatch, tmp_path, capsys):
    import moderngl

    def fail(*args, **kwargs):
        raise Exception("libEGL.so.1: cannot open shared object file")

    monkeypatch.setattr(moderngl, "create_standalone_context", fail)
    (tmp_path / "w.json").write_text(json.dumps({"weights": {}}))
    status = cli.main(
        ["render", "--weights", str(tmp_path / "w.json"), "--out", str(tmp_path / "p.png")]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert status == EXIT_SETUP and len(err) == 1
    assert "apt-get install libegl1 libgl1 libgl1-mesa-dri" in err[0]
    assert not (tmp_path / "p.png").exists()
