"""Packaging: the core stays free of GL/UI, and a wheel built from the repo works on its own."""

import json
import os
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GL_AND_UI = ("moderngl", "glfw", "imgui_bundle", "glcontext", "pygltflib", "trimesh")


def test_core_imports_no_gl_or_ui_module():
    code = (
        "import sys, blendatten_core, blendatten_core.cli, blendatten_core.io, "
        "blendatten_core.resources\n"
        "blendatten_core.resources.default_model()\n"
        f"print([m for m in sys.modules if m.split('.')[0] in {GL_AND_UI!r}])"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "[]"


def _files_below(folder: Path) -> set[str]:
    ignored = {"__pycache__"}
    return {
        path.relative_to(folder).as_posix()
        for path in folder.rglob("*")
        if path.is_file() and not ignored & set(path.parts)
    }


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "build",
            "--wheel",
            "--no-isolation",
            "--outdir",
            str(out),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("blendatten-*.whl")
    return path


def test_wheel_ships_shaders_and_assets(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for kind in ("shaders", "assets"):
        shipped = {
            n.split(f"_resources/{kind}/", 1)[1] for n in names if f"_resources/{kind}/" in n
        }
        assert shipped == _files_below(ROOT / kind), kind
    assert "blendatten_core/solver.py" in names


def test_installed_wheel_runs_outside_the_checkout(wheel, tmp_path):
    environment = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(environment)
    python = environment / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check", f"{wheel}[gui]"],
        check=True,
    )
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    blendatten = str(environment / "bin" / "blendatten")
    example = subprocess.run(
        [blendatten, "example", "--out", "."], cwd=work, env=env, capture_output=True, text=True
    )
    assert example.returncode == 0, example.stderr
    result = subprocess.run(
        [blendatten, "attenuate", "--select", "sel.json", "--weights", "w.json", "--ref", "ref.json", "--out", "out.json"],
        cwd=work, env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    out = json.loads((work / "out.json").read_text())
    assert len(out["weights"]) == 52
    assert out["metrics"]["selected_motion_after_mm"] < out["metrics"]["selected_motion_before_mm"]
    # The offscreen demo, from the installed shaders and assets.
    demo = subprocess.run(
        [blendatten, "demo", "--out", "demo", "--size", "64x64"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
    )
    assert demo.returncode == 0, demo.stderr
    assert (work / "demo" / "figure_freeze.png").stat().st_size > 1000
    where = "import blendatten_core.resources as r; print(r.resource_dir('assets'), r.resource_dir('shaders'))"
    located = subprocess.run(
        [str(python), "-c", where], cwd=work, env=env, capture_output=True, text=True, check=True
    )
    assets, shaders = located.stdout.split()
    assert assets.startswith(str(environment)) and shaders.startswith(str(environment))


def test_lazy_exports_resolve():
    import blendatten_core

    for name in blendatten_core.__all__:
        assert getattr(blendatten_core, name) is not None
    with pytest.raises(AttributeError):
        _ = blendatten_core.nothing_here
