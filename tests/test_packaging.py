"""Packaging: the core stands alone (no GL, no UI, no app), the wheel ships each package's files
under its own import name, and an installed wheel works on its own, outside the checkout."""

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
        f"print([m for m in sys.modules if m.split('.')[0] in {(*GL_AND_UI, 'blendatten_app')!r}])"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "[]"


def test_the_core_names_no_app_module():
    import re

    for path in (ROOT / "blendatten_core").rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        imports = re.findall(r"^\s*(?:from|import)\s+(blendatten_app|app)\b", text, re.M)
        assert not imports, path


def test_the_core_command_runs_with_the_app_and_the_gui_extras_blocked():
    code = (
        "import sys\n"
        "for name in ('blendatten_app', 'app', 'moderngl', 'glfw', 'imgui_bundle', 'PIL'):\n"
        "    sys.modules[name] = None\n"
        "from blendatten_core.cli import main\n"
        "sys.exit(main(['info']) + main(['example']))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "vertices   4842" in result.stdout and "held points" in result.stdout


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


def _environment_with(wheel: Path, environment: Path) -> Path:
    """A fresh virtual environment holding ``wheel`` alone (no dependencies, no index); its
    Python."""
    venv.EnvBuilder(with_pip=True).create(environment)
    python = environment / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-deps",
         "--no-index", str(wheel)],
        check=True,
    )  # fmt: skip
    return python


def test_wheel_ships_each_package_under_its_own_name(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    packages = {name.split("/")[0] for name in names if not name.startswith("blendatten-")}
    assert packages == {"blendatten_core", "blendatten_app"}  # no top-level "app"
    assert "blendatten_core/solver.py" in names and "blendatten_app/gui/app.py" in names
    # The shaders ship with the app, the face and its licence (only) with the core.
    shaders = {n.split("blendatten_app/glsl/", 1)[1] for n in names if "/glsl/" in n}
    assert shaders == _files_below(ROOT / "shaders")
    resources = {n.split("_resources/", 1)[1] for n in names if "_resources/" in n}
    assert resources == {"default_face.glb", "README.md"}
    assert not any(name.endswith("build_default_face.py") for name in names)


def test_installed_wheel_runs_outside_the_checkout(wheel, tmp_path):
    import site

    environment = tmp_path / "venv"
    # The wheel itself, without its dependencies: those come from this environment's packages
    # (a path file; the checkout's own editable entries there are path files too, and path
    # files are not read from a folder a path file adds), so the test needs no package index.
    python = _environment_with(wheel, environment)
    packages = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    (Path(packages) / "dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    work = tmp_path / "elsewhere"
    work.mkdir()
    # A module named "app" where the command runs must not shadow anything of blendatten's.
    (work / "app.py").write_text("raise ImportError('a user module named app')\n")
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
    where = (
        "import blendatten_core.resources as r, blendatten_app.shaders as s; "
        "print(r.assets_dir(), s.shaders_dir())"
    )
    located = subprocess.run(
        [str(python), "-c", where], cwd=work, env=env, capture_output=True, text=True, check=True
    )
    assets, shaders = located.stdout.split()
    assert assets.startswith(str(environment)) and shaders.startswith(str(environment))
    core = subprocess.run(
        [str(python), "-m", "blendatten_core.cli", "info"], cwd=work, env=env,
        capture_output=True, text=True,
    )  # fmt: skip
    assert core.returncode == 0 and "vertices   4842" in core.stdout, core.stderr


def test_lazy_exports_resolve():
    import blendatten_core

    for name in blendatten_core.__all__:
        assert getattr(blendatten_core, name) is not None
    with pytest.raises(AttributeError):
        _ = blendatten_core.nothing_here


def test_an_editable_install_exposes_the_two_packages_from_the_checkout_and_nothing_else(
    tmp_path,
):
    """Built as pip builds it (PEP 660) and installed in an environment of its own: from another
    folder, blendatten_core and blendatten_app import, live from the checkout; the checkout's
    other top-level names (app, make, tests, benchmarks) do not; the build leaves nothing in the
    temporary folder."""
    import tempfile

    temporary = Path(tempfile.gettempdir())
    before = set(temporary.glob("blendatten-editable-*"))
    out = tmp_path / "dist"
    out.mkdir()
    build = (
        "import os, sys; os.chdir(sys.argv[1]); from hatchling.build import build_editable; "
        "print(build_editable(sys.argv[2]))"
    )
    subprocess.run([sys.executable, "-c", build, str(ROOT), str(out)], check=True,
                   capture_output=True)  # fmt: skip
    assert set(temporary.glob("blendatten-editable-*")) == before
    (wheel,) = out.glob("*.whl")
    python = _environment_with(wheel, tmp_path / "venv")
    work = tmp_path / "elsewhere"
    work.mkdir()
    probe = (
        "import importlib, json, sys\n"
        "found = {}\n"
        "for name in ('blendatten_core', 'blendatten_app', 'blendatten_app.gui', 'app', 'make',\n"
        "             'tests', 'benchmarks', 'hatch_build'):\n"
        "    try:\n"
        "        found[name] = importlib.util.find_spec(name).origin\n"
        "    except (ImportError, AttributeError):\n"
        "        found[name] = None\n"
        "print(json.dumps({'found': found, 'path': sys.path}))\n"
    )
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    result = subprocess.run([str(python), "-c", probe], cwd=work, env=env, capture_output=True,
                            text=True, check=True)  # fmt: skip
    report = json.loads(result.stdout)
    found = report["found"]
    assert found["blendatten_core"] == str(ROOT / "blendatten_core" / "__init__.py")
    assert found["blendatten_app"] == str(ROOT / "app" / "__init__.py")
    assert found["blendatten_app.gui"] == str(ROOT / "app" / "gui" / "__init__.py")
    assert [found[name] for name in ("app", "make", "tests", "benchmarks", "hatch_build")] == [
        None
    ] * 5
    assert not any(Path(entry).resolve() == ROOT for entry in report["path"] if entry)


def _import_graph() -> dict[str, set[str]]:
    """Module -> the project's modules it imports (at the top or inside a function: a circle
    through a deferred import is a circle all the same), from the sources."""
    import ast

    folders = {"blendatten_core": ROOT / "blendatten_core", "blendatten_app": ROOT / "app"}
    modules = {}
    for package, folder in folders.items():
        for path in folder.rglob("*.py"):
            parts = [package, *path.relative_to(folder).with_suffix("").parts]
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path

    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph = {name: set() for name in modules}
    for name, path in modules.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [known(alias.name) for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = package[: len(package) - node.level + 1] if node.level else []
                prefix = ".".join([*base, *([node.module] if node.module else [])])
                targets = [known(f"{prefix}.{alias.name}") for alias in node.names]
            else:
                continue
            graph[name] |= {target for target in targets if target and target != name}
    return graph


def test_the_import_graph_has_no_circle():
    """Every module can be read knowing only what it imports: no two import each other, directly
    or around a circle (Tarjan's strongly connected components)."""
    graph = _import_graph()
    assert sum(map(len, graph.values())) > 200  # the graph is the project's, not empty
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for target in graph[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while not component or component[-1] != node:
                component.append(stack.pop())
            if len(component) > 1:
                circles.append(sorted(component))

    for node in graph:
        if node not in index:
            visit(node)
    assert circles == []


def test_the_architecture_page_names_every_module_and_folder():
    """docs/architecture.md's layout is the tree: every module of both packages, every top-level
    folder and file, and the test helpers are named there."""
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    layout = page.split("## Layout", 1)[1].split("## Where a change goes", 1)[0]
    missing = []
    for folder in ("blendatten_core", "app"):
        for path in (ROOT / folder).rglob("*.py"):
            if path.name not in layout:
                missing.append(str(path.relative_to(ROOT)))
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if tracked.returncode == 0:
        top = {line.split("/")[0] for line in tracked.stdout.split() if line}
        missing += [name for name in top - {".gitignore", "LICENSE", "README.md"}
                    if name not in layout]  # fmt: skip
    helpers = [path.name for path in (ROOT / "tests").glob("*.py")
               if not path.name.startswith(("test_", "conftest"))]  # fmt: skip
    missing += [name for name in helpers if name not in layout]
    assert missing == []


def test_the_blender_extension_imports_only_the_core_and_bpy():
    """``blendatten_app.blender`` runs in Blender's Python: the core's modules and its own, never
    the posing tool's GL or GUI modules (whose packages Blender does not have)."""
    graph = _import_graph()
    extension = [name for name in graph if name.startswith("blendatten_app.blender")]
    assert len(extension) == 4
    reached = set()
    for name in extension:
        reached |= graph[name]
    outside = {name for name in reached if not name.startswith(
        ("blendatten_core", "blendatten_app.blender"))}  # fmt: skip
    assert outside == set()
